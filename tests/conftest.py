"""Shared fixtures: free loopback ports and a router process per test."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator

import pytest

from swarm.launch import free_port, wait_port  # noqa: F401 - shared with the tests


def stop_process(proc: subprocess.Popen, timeout: float = 5.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout)


def clickswarm(*args: str, **kwargs) -> subprocess.Popen:
    """Start ``clickswarm ARGS`` as a child process (python -m swarm.cli)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "swarm.cli", *args], env=env, **kwargs)


@pytest.fixture
def router() -> Iterator[str]:
    """A clickswarm router on a free loopback port; yields its endpoint."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = clickswarm("router", "--listen", endpoint)
    try:
        wait_port(port)
        yield endpoint
    finally:
        stop_process(proc)


def game(**kwargs):
    """Play one game through ``clickswarm play``'s launcher; returns its summary."""
    from swarm.launch import PlayOptions, play

    return play(PlayOptions(**kwargs))


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is gone for our purposes
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False
