"""rerun's own web viewer, for hosts without a screen (``play --viewer web``, ``replay --web``),
and the rerun binary that every viewer of clickswarm's runs (:func:`rerun_command`).

The rerun binary (rerun 0.41) with ``--serve-web`` runs two servers: a gRPC
server that buffers everything logged to it (so a browser that comes late still
gets the whole recording) and an HTTP server with the viewer itself (wasm). Both
are bound to 127.0.0.1 here, on free ports; a browser elsewhere reaches them
through a tunnel (``ssh -L``). The page's URL names the gRPC server
(``http://127.0.0.1:W/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3AG%2Fproxy``), and a
recorder streams to ``rerun+http://127.0.0.1:G/proxy``.

The ``rerun`` console script is a Python wrapper that starts the real binary
as its child, and stopping the wrapper orphans the binary. So the real binary
(``rerun_cli/rerun``) is started directly, in a process group of its own, dies
with its parent (``PR_SET_PDEATHSIG``), and is stopped by its pid's group.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import urllib.parse
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from swarm.localhost import die_with_parent, free_port, http_ok, listens, set_on_signals, wait_for

log = logging.getLogger(__name__)

HOST = "127.0.0.1"
START_TIMEOUT_S = 30.0


def rerun_command() -> list[str]:
    """The rerun binary itself. The ``rerun`` console script is a Python wrapper that runs
    the binary as its child, so stopping the wrapper by its pid orphans the viewer."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        binary = Path(spec.origin).parent / "rerun"
        if binary.is_file():
            return [str(binary)]
    exe = shutil.which("rerun")
    return [exe] if exe else [sys.executable, "-m", "rerun"]


def command(grpc_port: int, web_port: int, files: Sequence[str] = ()) -> list[str]:
    """The rerun command line that serves ``files`` (or what is logged to it) on the web."""
    return [*rerun_command(), "--serve-web", "--bind", HOST, "--port", str(grpc_port),
            "--web-viewer-port", str(web_port), *files]


def page_url(web_port: int, grpc_url: str) -> str:
    return f"http://{HOST}:{web_port}/?url={urllib.parse.quote(grpc_url, safe='')}"


@dataclass(frozen=True)
class WebViewer:
    """A running web viewer: its process, where to stream to and what to open."""

    proc: subprocess.Popen
    grpc_url: str  # rerun+http://127.0.0.1:G/proxy: a recorder's --viewer
    url: str  # the page a browser opens


@contextmanager
def serve(files: Sequence[str] = (), timeout_s: float = START_TIMEOUT_S) -> Iterator[WebViewer]:
    """Start the web viewer, wait until both servers answer, yield it; stop it at the end."""
    grpc_port, web_port = free_port(), free_port()
    grpc_url = f"rerun+http://{HOST}:{grpc_port}/proxy"
    with tempfile.TemporaryFile(mode="w+") as errors:
        proc = subprocess.Popen(command(grpc_port, web_port, files), stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=errors,
                                start_new_session=True, preexec_fn=die_with_parent)
        print(f"clickswarm: started web-viewer rerun pid {proc.pid}", file=sys.stderr,
              flush=True)
        try:
            _wait_ready(proc, grpc_port, web_port, timeout_s, errors)
            yield WebViewer(proc, grpc_url, page_url(web_port, grpc_url))
        finally:
            stop(proc)


def _wait_ready(proc: subprocess.Popen, grpc_port: int, web_port: int, timeout_s: float,
                errors: IO[str]) -> None:
    def alive() -> None:
        if proc.poll() is not None:
            errors.seek(0)
            lines = [ln for ln in errors.read().splitlines() if ln.strip()]
            raise RuntimeError(f"the rerun web viewer exited with status {proc.returncode}"
                               + (f": {lines[-1].strip()}" if lines else ""))

    wait_for(lambda: listens(grpc_port) and http_ok(f"http://{HOST}:{web_port}/"), timeout_s,
             f"the rerun web viewer did not answer on {HOST}:{web_port}", 0.1, alive)


def stop(proc: subprocess.Popen, timeout_s: float = 5.0) -> None:
    """Stop the viewer's process group (SIGTERM, then SIGKILL) and reap it."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            continue
    try:  # anything left in its group (the wrapper's child, when there was no real binary)
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def hold(viewer: WebViewer) -> None:
    """Block until SIGINT or SIGTERM (or until the viewer exits)."""
    done = threading.Event()
    previous = set_on_signals(done)
    try:
        while not done.is_set() and viewer.proc.poll() is None:
            done.wait(0.2)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
