"""This host's loopback ports and child processes: what the launcher, the web viewer and
the tests share (a module of its own, below all three, so none imports another for it)."""

from __future__ import annotations

import _thread
import ctypes
import errno
import multiprocessing
import signal
import socket
import subprocess
import threading
import time
import urllib.request
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

PR_SET_PDEATHSIG = 1
PR_SET_NAME = 15
T = TypeVar("T")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def port_problem(port: int) -> str | None:
    """Why a server could not listen on 127.0.0.1:``port`` (None: it could).

    Bound as the server binds it, with ``SO_REUSEADDR`` (aiohttp sets it): a port whose
    last connections are only closing (TIME-WAIT, for a minute after a game's browser
    went away) is free, as it is to the server; one with a listener is not."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except PermissionError:
            return f"127.0.0.1:{port} needs root (ports below 1024 do); take one above 1023"
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return f"127.0.0.1:{port} is in use (another program listens there)"
            return f"127.0.0.1:{port}: {exc.strerror}"
        return None


def http_ok(url: str) -> bool:
    """A GET of ``url`` answers 200."""
    try:
        with urllib.request.urlopen(url, timeout=1.0) as reply:
            return bool(reply.status == 200)
    except OSError:
        return False


def listens(port: int) -> bool:
    """Something accepts connections on 127.0.0.1:``port``."""
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def wait_for(ready: Callable[[], T], timeout_s: float, what: str, interval_s: float = 0.02,
             check: Callable[[], None] | None = None) -> T:
    """Poll ``ready()`` every ``interval_s`` until it gives something true, and return
    that. ``check()``, called before each poll, raises to give up early (a child process
    that died); after ``timeout_s``, TimeoutError "WHAT within TIMEOUT_S s" (``what`` says
    what did not happen: "the router did not listen on 127.0.0.1:7447")."""
    deadline = time.monotonic() + timeout_s
    while True:
        if check is not None:
            check()
        if got := ready():
            return got
        if time.monotonic() >= deadline:
            raise TimeoutError(f"{what} within {timeout_s:g} s")
        time.sleep(interval_s)


def wait_port(port: int, timeout_s: float = 60.0) -> None:
    wait_for(lambda: listens(port), timeout_s, f"the router did not listen on 127.0.0.1:{port}")


def stop_process(proc: subprocess.Popen, timeout: float = 5.0) -> None:
    """End ``proc`` (a child started with Popen), by its pid: SIGTERM, then SIGKILL if it
    is still running after ``timeout`` s; it is waited for either way."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout)


def die_with_parent() -> None:
    """Have the kernel send this process SIGTERM when its parent dies (Linux)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def fork_server(preload: Iterable[str]) -> Any:
    """A multiprocessing context whose processes come from a fork server that imported
    ``preload`` once: a process then starts in milliseconds, where a ``spawn`` one
    imports it all again (half a second of CPU each, most of a short game's). The server
    is a fresh interpreter with no thread and no session, started on first use (the
    first caller's ``preload`` holds for the process), and ends with this process; its
    children, with :func:`die_with_parent`, with it."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(preload))
    return context


def name_process(name: str) -> None:
    """Name this process (Linux: what ``ps``, ``top`` and psutil show, at most 14
    characters here, so psutil does not look for a longer one in the command line)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_NAME, name[:14].encode())
    except OSError:
        pass


def set_on_signals(event: threading.Event) -> dict[int, Any]:
    """Have SIGINT and SIGTERM set ``event``; returns the handlers they had.

    Not with ``event.set()`` in the handler itself: Python runs a handler on the main
    thread between two bytecodes, which may be inside that thread's own
    ``event.wait()`` while it holds the event's lock, and ``set()`` would then wait for
    that lock forever (the process hangs on its first signal, and every later one). A
    new thread sets the event instead, once the main thread lets go of the lock."""
    def handler(*_: Any) -> None:
        try:
            _thread.start_new_thread(event.set, ())
        except RuntimeError:  # no new threads as the interpreter exits: nobody waits then
            pass

    return {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}


def stop_on_signals(stop: threading.Event | None = None) -> threading.Event:
    """An event that SIGINT and SIGTERM set (handlers go in only on the main thread,
    so a process run from a test thread keeps the test's own handlers)."""
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        set_on_signals(stop)
    return stop
