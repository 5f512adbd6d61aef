"""Shared fixtures: free loopback ports, a router process per test, and a check that the
suite leaves no process behind."""

from __future__ import annotations

import contextlib
import ctypes
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from multiprocessing import forkserver
from pathlib import Path

import psutil
import pytest

from swarm.localhost import free_port, stop_process, wait_for, wait_port  # noqa: F401 - shared

# Ctrl-C tests send SIGINT to the processes they start. A test run started in the
# background by a shell without job control ignores SIGINT, and so would every process
# it starts (an ignored signal stays ignored across exec): take Python's own handler back.
signal.signal(signal.SIGINT, signal.default_int_handler)


def exit_status_on(proc: subprocess.Popen, sig: int, timeout: float,
                   err: Lines | None = None) -> int:
    """Send ``sig`` to ``proc`` and return its exit status. If it is still running after
    ``timeout`` s, fail with what it was doing: the stacks its threads write on SIGUSR1
    (every clickswarm process does, see ``swarm.commandline``) as read by ``err``, the reader of
    its stderr, and the state of each of its descendants."""
    proc.send_signal(sig)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        pass
    family = [f"pid {pid} {status(pid)}: {command_line(pid)[:120]}"
              for pid in [proc.pid, *descendants(proc.pid)]]
    proc.send_signal(signal.SIGUSR1)
    stacks = [] if err is None else list(err._lines(2.0))
    raise AssertionError(f"{proc.args[:6]} still running {timeout} s after signal {sig}; "
                         "processes:\n  " + "\n  ".join(family) +
                         "\nits stderr since then (stacks on SIGUSR1):\n" + "\n".join(stacks))


def wait_matched(publisher, timeout_s: float = 10.0) -> None:
    """Until a subscriber matches ``publisher`` (a zenoh Publisher; its matching status):
    the subscriber's declaration has reached the publisher's side, so a put now is heard."""
    wait_for(lambda: publisher.matching_status.matching, timeout_s,
             f"no subscriber matched {publisher.key_expr}")


def clickswarm(*args: str, **kwargs) -> subprocess.Popen:
    """Start ``clickswarm ARGS`` as a child process (python -m clickswarm)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "clickswarm", *args], env=env, **kwargs)


PR_SET_CHILD_SUBREAPER = 36
# the stdlib's helper of multiprocessing's spawn start method: it lives as long as pytest
KEPT_HELPERS = ("multiprocessing.resource_tracker",)


def processes() -> set[int]:
    """Every process on the host, by pid."""
    return set(psutil.pids())


def command_line(pid: int) -> str:
    try:
        return " ".join(psutil.Process(pid).cmdline())
    except psutil.Error:
        return "?"


def status(pid: int) -> str:
    """``running``, ``sleeping``, ``zombie``... (psutil's), ``gone`` when there is none."""
    try:
        return str(psutil.Process(pid).status())
    except psutil.NoSuchProcess:
        return "gone"


def descendants(root: int) -> list[int]:
    """The children of ``root``, theirs, and so on."""
    try:
        return [p.pid for p in psutil.Process(root).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _group(pid: int) -> int | None:
    try:
        return os.getpgid(pid)
    except ProcessLookupError:
        return None


def leftovers(root: int, before: set[int]) -> dict[int, str]:
    """Live processes the suite started and did not stop: descendants of ``root`` (orphans
    stay its descendants, as it is a child subreaper) and new members of their process
    groups (not ``root``'s own when it leads none: the other workers of ``pytest -n``
    share it); not zombies, not what was there at the start. pid -> command line."""
    found = set(descendants(root))
    groups = {_group(pid) for pid in found | {root}} - {None}
    if _group(root) != root:  # a pytest-xdist worker: its group is the other workers' too
        groups.discard(_group(root))
    found |= {pid for pid in psutil.pids() if _group(pid) in groups}
    alive = {pid: command_line(pid) for pid in found - before - {root} if pid_alive(pid)}
    return {pid: cmd for pid, cmd in alive.items() if not any(h in cmd for h in KEPT_HELPERS)}


def running(pids: Iterable[int]) -> list[psutil.Process]:
    """The processes of ``pids`` that are still there."""
    procs = []
    for pid in pids:
        with contextlib.suppress(psutil.NoSuchProcess):
            procs.append(psutil.Process(pid))
    return procs


@pytest.fixture(scope="session", autouse=True)
def no_process_left_behind() -> Iterator[None]:
    """Fails the run, naming them, if processes the suite started outlive it (e.g. a
    ``rerun`` binary whose wrapper script was stopped); then kills them."""
    try:  # orphans of the suite's processes are reparented to pytest, not to init
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_CHILD_SUBREAPER, 1)
    except OSError:
        pass
    root = os.getpid()
    before = processes()
    yield
    # the fork server a test's in-process launcher started (it lives as long as its
    # process does, here the suite's, so the suite stops it)
    forkserver._forkserver._stop()  # type: ignore[attr-defined]
    psutil.wait_procs(running(leftovers(root, before)), timeout=5.0)  # those still exiting
    left = leftovers(root, before)
    for p in running(left):
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()
    assert not left, "processes started by the suite are still alive: " + "; ".join(
        f"pid {pid}: {cmd}" for pid, cmd in sorted(left.items()))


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
    from swarm_launch.launch import PlayOptions, play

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


class Lines:
    """The lines a child writes to one of its pipes, read on a thread, so that a test
    can wait for one with a time limit."""

    def __init__(self, pipe) -> None:
        self.seen: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._thread = threading.Thread(target=self._read, args=(pipe,), daemon=True)
        self._thread.start()

    def _read(self, pipe) -> None:
        for line in pipe:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def _lines(self, timeout: float) -> Iterator[str]:
        """Lines as they come, until the pipe closes or ``timeout`` passes."""
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self._queue.get(timeout=left)
            except queue.Empty:
                return
            if line is None:
                self._queue.put(None)  # closed stays closed for the next reader
                return
            yield line

    def wait_for(self, pattern: str, timeout: float = 30.0, again: bool = False) -> re.Match:
        """The first line (from the last one matched on, or with ``again`` from the first
        line read) that matches ``pattern``."""
        for line in self.seen if again else ():
            if found := re.search(pattern, line):
                return found
        for line in self._lines(timeout):
            self.seen.append(line)
            if found := re.search(pattern, line):
                return found
        raise AssertionError(f"no line matching {pattern!r} within {timeout} s; "
                             f"got: {self.seen[-10:]}")

    def rest(self, timeout: float = 10.0) -> list[str]:
        """The lines still to come, until the pipe closes (or ``timeout``)."""
        lines = list(self._lines(timeout))
        self.seen += lines
        return lines


CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
WEBGL_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"]  # for rerun's viewer
needs_chromium = pytest.mark.skipif(not os.path.exists(CHROMIUM),
                                    reason=f"{CHROMIUM} missing: apt-get install chromium")


def launch_chromium(playwright, *extra_args: str):
    """Debian's Chromium, headless, as docs/index.md says (``playwright install`` not needed)."""
    return playwright.chromium.launch(executable_path=CHROMIUM, headless=True,
                                      args=[*CHROMIUM_ARGS, *extra_args])


def click_robot(page, robot: str, attempts: int = 5) -> None:
    """Click where the console draws ``robot`` until the page's own hit test picks it.

    The robot moves between reading where it is and the click landing; on a loaded host
    that can be past its reach, and the click hits nothing (nothing is sent). A click that
    picks another robot has sent that robot a command: that fails at once."""
    for _ in range(attempts):
        page.evaluate("clickswarm.game.selected = null")
        xy = page.evaluate(f"clickswarm.robotClientXY('{robot}')")
        page.mouse.click(xy["x"], xy["y"])
        picked = page.evaluate("clickswarm.game.selected")
        if picked == robot:
            return
        assert picked is None, f"a click at {robot} picked {picked}"
    raise AssertionError(f"{attempts} clicks at {robot} all missed it")


def pid_alive(pid: int) -> bool:
    """The process runs (a zombie is gone for our purposes)."""
    return status(pid) not in ("gone", psutil.STATUS_ZOMBIE)


class Listener:
    """Collects the decoded messages of a session, with their arrival times, on a
    thread of the test process; ``close()`` stops it. A robot's truth and pose, which
    its state carries, come as if on their own keys (``robot/*/truth``)."""

    def __init__(self, session, keys, suffixes: list[str]) -> None:
        import zenoh

        from swarm import bus

        self.items: list[tuple[float, str, object]] = []
        self.lock = threading.Lock()
        self.inbox = bus.Inbox(session)
        self.wanted = [zenoh.KeyExpr(keys(s)) for s in suffixes]
        self.subscribed = [keys(s) for s in suffixes]
        if any(s.endswith(("/pose", "/truth")) for s in suffixes):
            self.subscribed.append(keys.robot("*", "state"))
        for key in self.subscribed:
            self.inbox.subscribe(key)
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
            t = time.monotonic()
            with self.lock:
                for key, m in [(rel, msg), *messages.poses_of(rel, msg)]:
                    if any(w.intersects(self.keys(key)) for w in self.wanted):
                        self.items.append((t, key, m))

    def wait_subscribed(self, router: str, timeout_s: float = 10.0) -> None:
        """Until each of its subscriptions has reached ``router``: a publisher of another
        session there, on a key each covers, matches it; what the router's clients put
        from now on, it hears."""
        from swarm import bus

        with bus.open_session(bus.BusOptions(connect=(router,))) as probe:
            for key in self.subscribed:
                concrete = "/".join("probe" if c in ("*", "**") else c
                                    for c in key.split("/"))
                publisher = probe.declare_publisher(concrete)
                wait_matched(publisher, timeout_s)
                publisher.undeclare()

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


class Relay:
    """The world's relay in the test process: what agents (and operators, the tracker)
    send goes in through ``World.handle``; ``tick(k)`` gives each robot's
    ``robot/<id>/@tick`` payload from ``World.relay``, as the world process sends them."""

    def __init__(self, config: str, robots: int | None = None, keys=None) -> None:
        from swarm import bus
        from swarm.arena import load_game
        from swarm.world import World, WorldOptions

        self.keys = keys or bus.Keys()
        self.sent: list[tuple[str, object]] = []
        self.world = World(WorldOptions(config, robots), load_game(config, robots), self.keys,
                           lambda k, m: self.sent.append((k, m)), inbox=None)

    def assign(self, *agents) -> Relay:
        """The points each agent was awarded (fed to it directly), as the world's auction
        would have them."""
        for agent in agents:
            self.world.robots[agent.id].assigned = list(agent.tour)
        return self

    def take(self, key: str, msg) -> None:
        from swarm import messages

        self.world.handle("data", key, messages.encode(msg))

    def tick(self, k: int, mode: str = "lockstep", dt_s: float = 0.1) -> dict[str, bytes]:
        from swarm import bus, messages

        self.sent.clear()
        self.world.relay(messages.Tick.nth(k, dt_s, mode))
        return {self.keys.relative(key).split("/")[1]: payload for key, payload in self.sent
                if key.endswith(bus.RELAY)}

    def step(self, agent, k: int, mode: str = "lockstep") -> None:
        """Tick k for ``agent``: its relayed tick in, its messages back to the relay."""
        agent.handle("data", self.keys.relay(agent.id), self.tick(k, mode)[agent.id])
        for key, msg in agent.out:
            self.take(key, msg)
