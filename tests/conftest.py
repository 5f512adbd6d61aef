"""Shared fixtures: free loopback ports and a router process per test."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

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


def drive_straight(pos: dict, goals: dict, paused: dict, dt_s: float) -> None:
    """Move each robot of ``pos`` one tick straight toward its goal at top speed,
    unless paused (the toy kinematics of the operator tests)."""
    import math

    from swarm.arena import TOP_SPEED_MPS

    for rid, (x, y) in pos.items():
        gx, gy = goals[rid]
        d = math.hypot(gx - x, gy - y)
        step = 0.0 if paused[rid] else min(TOP_SPEED_MPS * dt_s, d)
        if d > 0:
            pos[rid] = (x + step * (gx - x) / d, y + step * (gy - y) / d)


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


class Listener:
    """Collects the decoded messages of a session, with their arrival times, on a
    thread of the test process; ``close()`` stops it."""

    def __init__(self, session, keys, suffixes: list[str]) -> None:
        from swarm import bus

        self.items: list[tuple[float, str, object]] = []
        self.lock = threading.Lock()
        self.inbox = bus.Inbox(session)
        for s in suffixes:
            self.inbox.subscribe(keys(s))
        self.keys = keys
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        from swarm import bus, messages

        while not self.stop.is_set():
            item = self.inbox.get(timeout=0.05)
            if item is None:
                continue
            rel = self.keys.relative(item[1])
            msg = messages.decode(bus.message_type(rel), item[2])
            with self.lock:
                self.items.append((time.monotonic(), rel, msg))

    def timed(self, cls) -> list[tuple[float, object]]:
        with self.lock:
            return [(t, m) for t, _, m in self.items if isinstance(m, cls)]

    def of(self, cls) -> list:
        return [m for _, m in self.timed(cls)]

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)


GOLDEN = Path(__file__).parent / "golden"


def check_golden(name: str, text: str) -> None:
    """``text`` equals tests/golden/NAME (CLICKSWARM_REGEN_GOLDEN=1 rewrites it)."""
    path = GOLDEN / name
    if os.environ.get("CLICKSWARM_REGEN_GOLDEN"):
        path.parent.mkdir(exist_ok=True)
        path.write_text(text)
    assert path.exists(), f"golden file {path} missing; run with CLICKSWARM_REGEN_GOLDEN=1"
    assert text == path.read_text()
