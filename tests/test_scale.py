"""What lets a team grow: a process loads only its own modules, the inbox hands
samples over without a Python callback and still honours timeouts, liveliness and
order, nothing a process publishes comes back to it, and a large message maps no shared
memory."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from swarm import bus, messages
from swarm.localhost import wait_for

HEAVY = ("cv2", "matplotlib", "sklearn", "rerun", "aiohttp")


def heavy_modules_after(code: str, *argv: str) -> list[str]:
    """The heavy modules a fresh interpreter has loaded once it ran ``code``."""
    code += f"; print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))"
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    return json.loads(out.replace("'", '"'))


@pytest.mark.parametrize("command", ["agent", "world", "router"])
def test_a_game_process_loads_no_heavy_module(command):
    assert heavy_modules_after("import sys; from clickswarm import cli; "
                               "cli.build_parser(sys.argv[1])", command) == []


def test_the_fork_server_loads_no_heavy_module():
    """Every child of a game is forked from a process that imported PRELOAD."""
    assert heavy_modules_after("import importlib, sys; from swarm_launch.launch import "
                               "PRELOAD; [importlib.import_module(m) for m in PRELOAD]") == []


def test_every_command_is_still_there_without_a_known_one():
    from clickswarm import cli

    names = set(cli.build_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    assert set(cli.COMMANDS) <= names and {"mine", "inspect", "echo", "demo"} <= names


def test_non_finite_numbers_are_refused_when_sent_and_when_decoded():
    with pytest.raises(ValueError, match="x_m"):
        messages.encode(messages.Pose(robot="r1", seq=1, t_s=0.0, x_m=float("nan"), y_m=0.0,
                                      yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, source="sim"))
    with pytest.raises(ValueError, match="rms_error_m"):
        messages.encode(messages.TrackerStatus(seq=1, t_s=0.0, frames=1,
                                               rms_error_m=float("inf")))
    assert b'"rms_error_m":null' in messages.encode(
        messages.TrackerStatus(seq=1, t_s=0.0, frames=1))
    for cls, bad in (
            (messages.Tick, b'{"seq": 1, "t_s": 1e999, "dt_s": 0.1, "mode": "lockstep"}'),
            (messages.Tick, b'{"seq": 1, "t_s": NaN, "dt_s": 0.1, "mode": "lockstep"}'),
            (messages.Tick, b'{"seq": 1, "t_s": -Infinity, "dt_s": 0.1, "mode": "lockstep"}'),
            (messages.TrackerStatus, b'{"seq": 1, "t_s": 0.0, "frames": 1, "rms_error_m": 1e999}'),
            (messages.Path, b'{"robot": "r1", "t_s": 0.0, "goal": "p", "waypoints": [[1, 1e400]]}'),
            (messages.Announce, b'{"round": 1, "robots": [], "points": '
                                b'[{"id": "p", "x_m": -1e999, "y_m": 0}]}')):
        with pytest.raises(messages.MessageError):
            messages.decode(cls, bad)


def test_inbox_order_timeouts_liveliness_and_no_echo(router):
    keys = bus.Keys("scale")
    options = bus.BusOptions(connect=(router,), session="scale")
    with bus.open_session(options) as a, bus.open_session(options) as b:
        inbox = bus.Inbox(a)
        inbox.subscribe(keys.robot("*", "pose"))
        inbox.subscribe(keys.alive("agent"), kind="liveliness")
        own = bus.Publishers(a, [keys.robot("r1", "pose")])
        other = bus.Publishers(b, [keys.robot("r2", "pose"), keys.robot("r2", "state")])
        wait_for(lambda: other.matching(keys.robot("r2", "pose")), 10,
                 "the inbox's subscriber did not reach the other session")
        t0 = time.monotonic()
        assert inbox.get(timeout=0.1) is None
        waited = time.monotonic() - t0
        assert 0.1 <= waited < 1.0, waited
        assert inbox.get(timeout=0) is None
        own.put(keys.robot("r1", "pose"), b"mine")  # never comes back to its own session
        for i in range(200):
            other.put(keys.robot("r2", "state"), b"not wanted")
            other.put(keys.robot("r2", "pose"), str(i).encode())
        token = b.liveliness().declare_token(keys.alive("agent", "r2"))
        got = []
        deadline = time.monotonic() + 10
        while len(got) < 201 and time.monotonic() < deadline:
            item = inbox.get(timeout=1.0)
            if item is not None:
                got.append(item)
        token.undeclare()
        gone = inbox.get(timeout=5.0)
        # a change that came before a sample is taken before it, however busy the host
        token = b.liveliness().declare_token(keys.alive("agent", "r3"))
        other.put(keys.robot("r2", "pose"), b"after")
        after = [inbox.get(timeout=5.0), inbox.get(timeout=5.0)]
        token.undeclare()
        inbox.close()
    data = [p for kind, _, p in got if kind == "data"]
    assert data == [str(i).encode() for i in range(200)], "every pose, in order, and only poses"
    assert [(k, key) for k, key, _ in got if k != "data"] == [
        ("liveliness:put", keys.alive("agent", "r2"))]
    assert gone is not None and gone[:2] == ("liveliness:delete", keys.alive("agent", "r2"))
    assert [item[:2] if item else None for item in after] == [
        ("liveliness:put", keys.alive("agent", "r3")), ("data", keys.robot("r2", "pose"))]


def test_disk_flusher_reports_after_the_flush_and_folds_requests():
    import threading

    from swarm.recording.recorder import DiskFlusher

    events: list[str] = []
    gate = threading.Event()

    class Stream:
        def flush(self, timeout_sec: float) -> None:
            events.append("flush")
            gate.wait(5)

    reported: list[int] = []
    flusher = DiskFlusher(Stream(), lambda s: reported.append(s.seq))
    flusher.request(messages.RecorderStatus(seq=1, t_s=0.1))
    deadline = time.monotonic() + 5
    while not events and time.monotonic() < deadline:
        time.sleep(0.01)
    for seq in (2, 3, 4):  # while the first flush waits for the disk
        flusher.request(messages.RecorderStatus(seq=seq, t_s=seq / 10))
    assert reported == [], "nothing is reported before its flush is done"
    gate.set()
    flusher.close()
    assert reported == [1, 4] and events == ["flush", "flush"]


def test_a_large_message_goes_without_zenoh_shared_memory():
    """A relayed tick of a large team is tens of KB: with zenoh's shared memory on (its
    default), such payloads went through a 16 MB pool that every receiver maps, and a
    full pool stalled the sender (the 100-robot game's late ticks)."""
    import zenoh
    from conftest import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    got: list[int] = []
    with zenoh.open(bus.make_config(bus.BusOptions(listen=(endpoint,)), "peer")) as a, \
            zenoh.open(bus.make_config(bus.BusOptions(connect=(endpoint,)))) as b:
        sub = b.declare_subscriber("clickswarm/shm/x", lambda s: got.append(len(s.payload)))
        pub = a.declare_publisher("clickswarm/shm/x")
        deadline = time.monotonic() + 10
        while len(got) < 5 and time.monotonic() < deadline:
            pub.put(b"x" * 44_000)
            time.sleep(0.05)
        maps = [line for line in open("/proc/self/maps")  # zenoh's pools: /dev/shm/N.zenoh
                if "/dev/shm/" in line and ".zenoh" in line]
        sub.undeclare()
    assert got[:5] == [44_000] * 5
    assert maps == []
