"""The simulated team plays the paper's game over zenoh, one process per robot."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import psutil
import pytest
from conftest import Lines, game, pid_alive, running

from swarm import bus, messages
from swarm_launch.launch import comparable


def test_config_a_visits_all_points_one_process_per_robot():
    # how fast (sim s per wall s, >= 20 on an idle machine) is bench/sim_speed.py's
    # "game xRT" of this very game (A, none, seed 1, 3 robots), beside its baselines
    s = game(config="A", policy="none", seed=1)
    assert s["mission_complete"] is True
    visited = [p for r in s["robots"].values() for p in r["visited"]]
    assert sorted(visited) == [f"p{i}" for i in range(1, 9)]
    pids = [r["pid"] for r in s["robots"].values()]
    assert len(set(pids)) == 3
    assert not any(pid_alive(p) for p in pids), "play left an agent running"


def test_same_seed_same_game():
    first = game(config="C", policy="none", seed=4)
    second = game(config="C", policy="none", seed=4)
    assert comparable(first) == comparable(second)
    third = game(config="C", policy="none", seed=5)
    assert comparable(third) != comparable(first), "the seed must matter"


@pytest.mark.parametrize("config, policy, seed", [("D", "none", 4), ("C", "fixed", 2),
                                                  ("intersect", "ttc", 3)])
def test_stepping_robots_that_cannot_meet_several_ticks_at_once_is_the_same_game(
        config, policy, seed):
    windowed = game(config=config, policy=policy, seed=seed)  # up to 10 ticks at once
    stepped = game(config=config, policy=policy, seed=seed, lookahead=1)
    assert comparable(windowed) == comparable(stepped)  # min pair distance and pauses too


def test_referee_counts_the_collision_on_intersect():
    s = game(config="intersect", policy="none", seed=1)
    assert s["collisions"] >= 1
    assert s["min_pair_distance_m"] < 0.12


SPRAYERS = 3


def _spray(endpoint: str, stop: threading.Event, counts: dict) -> None:
    """Once the game ticks, spray malformed payloads on every key until it ends."""
    keys = bus.Keys()
    suffixes = ["clock", "event", "fleet/cmd", "auction/announce", "auction/award",
                "auction/bid/r1", "tracker/status", "operator/scripted-ranger/status"] + [
        f"robot/{r}/{t}" for r in ("r1", "r2", "r3") for t in
        ("pose", "state", "path", "cmd", "row")]
    bad = [b"\x00\xff\xfe garbage", b"{}", b"[1, 2, 3]", b'{"seq": "one"}', b"not json at all",
           b'{"robot": "r1", "seq": 1, "t_s": NaN, "x_m": 0, "y_m": 0, "yaw_rad": 0, '
           b'"vx_mps": 0, "vy_mps": 0, "source": "sim"}',
           b'{"seq": 1, "t_s": 1e999, "dt_s": 0.1, "mode": "lockstep"}',
           b'{"op": "pause"}', b'{"robot": "r1", "seq": 1}']
    ticking = threading.Event()
    with bus.open_session(bus.BusOptions(connect=(endpoint,))) as session:
        sub = session.declare_subscriber(keys.clock, lambda _s: ticking.set())
        ticking.wait(60)
        n = 0
        deadline = time.monotonic() + 60
        while not stop.is_set() and time.monotonic() < deadline and n < 50000:
            for suffix in suffixes:
                session.put(keys(suffix), bad[n % len(bad)])
                n += 1
        counts["sent"] = n
        del sub


def test_malformed_payloads_are_dropped_and_counted(router):
    options = dict(config="A", policy="fixed", seed=2, operator="scripted:ranger")
    clean = game(connect=router, session="clean", **options)
    # three sprayers, each on its own session at zenoh's default priority: with the
    # game at that priority and zenoh's default queues, half of such games changed
    stop, counts = threading.Event(), [{} for _ in range(SPRAYERS)]
    sprayers = [threading.Thread(target=_spray, args=(router, stop, c)) for c in counts]
    for t in sprayers:
        t.start()
    try:
        dirty = game(connect=router, **options)
    finally:
        stop.set()
        for t in sprayers:
            t.join(10)
    assert all(c.get("sent", 0) >= 10000 for c in counts), counts
    assert _same_but_drops(dirty, clean), _diff(dirty, clean)
    assert dirty["dropped"]["world"] > 0
    assert all(r["late_inputs"] == 0 for r in dirty["robots"].values()), dirty["robots"]
    for robot, r in dirty["robots"].items():
        assert r["dropped"] > 0, f"agent {robot} counted no dropped message"
    assert dirty["operators"]["scripted-ranger"]["dropped"] > 0


def _diff(dirty, clean, path="") -> str:
    """The first places where two summaries differ, for the failure message."""
    if isinstance(dirty, dict) and isinstance(clean, dict):
        skip = ("dropped", "wall_time_s", "realtime_factor", "pid")
        out = [_diff(dirty.get(k), clean.get(k), f"{path}/{k}")
               for k in sorted(set(dirty) | set(clean)) if k not in skip]
        return "; ".join(o for o in out if o)
    return "" if dirty == clean else f"{path}: {dirty!r} != {clean!r}"


def _same_but_drops(dirty, clean):
    a, b = comparable(dirty), comparable(clean)
    for s in (a, b):
        s.pop("dropped")
        for r in s["robots"].values():
            r.pop("dropped")
        for o in s.get("operators", {}).values():
            o.pop("dropped")
    return a == b


STARTED = r"clickswarm: started (\w+) (\S+) pid (\d+)"


def _realtime_play(act) -> tuple[subprocess.Popen, dict[str, int], str]:
    """Start a realtime ``clickswarm play``, read its four 'started' lines (the world, which
    is the game's router, and three agents) and its bus line, wait for the game's first
    tick on that bus (every agent has joined), then ``act(proc, pids)``; returns the
    process, the pids (once every one of them has exited, or 10 s) and its stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "clickswarm", "play", "--config", "A",
                             "--mode", "realtime", "--max-sim-time", "60"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    err = Lines(proc.stderr)
    try:
        endpoint = err.wait_for(r"^clickswarm: bus (\S+) session default ", 60)[1]
        with bus.open_session(bus.BusOptions(connect=(endpoint,))) as session:
            clock = bus.Inbox(session)
            clock.subscribe(bus.Keys().clock)
            for _ in range(3):
                err.wait_for(r"clickswarm: started agent ", 30)
            assert clock.get(timeout=60) is not None, "the game did not start"
            clock.close()
        pids = {f"{m[1]} {m[2]}": int(m[3]) for m in
                (re.search(STARTED, line) for line in err.seen) if m}
        act(proc, pids)
        proc.wait(20)
    finally:
        if proc.poll() is None:
            proc.kill()
    psutil.wait_procs(running(pids.values()), timeout=10)  # those still exiting
    return proc, pids, "\n".join([*err.seen, *err.rest()])


def test_ctrl_c_leaves_no_process():
    proc, pids, _ = _realtime_play(lambda proc, pids: proc.send_signal(signal.SIGINT))
    assert set(pids) == {"world world", "agent r1", "agent r2", "agent r3"}
    assert proc.returncode == 130
    assert [p for p in pids.values() if pid_alive(p)] == []


def test_world_crash_stops_every_process():
    proc, pids, err = _realtime_play(
        lambda proc, pids: os.kill(pids["world world"], signal.SIGKILL))
    assert proc.returncode == 1
    assert "world" in err and "every process stopped" in err
    assert [p for p in pids.values() if pid_alive(p)] == []


@pytest.mark.parametrize("argv, message", [
    (["--config", "nowhere"], "game config 'nowhere': no such built-in one (A, C, D, close, "
                              "intersect) and no such file"),
    (["--policy", "bogus"], "unknown"),
    (["--policy", "r9=fixed"], "not ROBOT=POLICY"),
    (["--robots", "0"], "expected at least 1"),
    (["--dt", "-1"], "--dt -1.0: expected 0 < dt <= 1 s"),               # checked by play,
    (["--operator", "scripted:nobody"], "--operator scripted:nobody"),  # before any process
])
def test_bad_arguments_one_line_exit_2(argv, message):
    r = subprocess.run([sys.executable, "-m", "clickswarm", "play", *argv],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr


def test_agents_started_by_hand_join_a_world(router, tmp_path):
    """The guide's by-hand recipe (docs/hosts.md): a world and agents in their own processes."""
    from conftest import clickswarm, stop_process

    summary = tmp_path / "summary.json"
    procs = [clickswarm("world", "--config", "close", "--connect", router,
                        "--summary", str(summary))]
    procs += [clickswarm("agent", "--id", r, "--config", "close", "--policy", "fixed",
                         "--connect", router) for r in ("r1", "r2")]
    try:
        procs[0].wait(60)
        for p in procs[1:]:
            p.wait(10)
    finally:
        for p in procs:
            stop_process(p)
    s = json.loads(summary.read_text())
    assert s["mission_complete"] and s["collisions"] == 0
    assert [p.returncode for p in procs] == [0, 0, 0]


def test_messages_reject_what_is_not_a_message():
    for payload in (b"\x00", b"{}", b'{"seq": 1, "t_s": NaN, "dt_s": 0.1, "mode": "lockstep"}',
                    b'{"seq": 1, "t_s": 0.1, "dt_s": 0.1, "mode": "warp"}'):
        with pytest.raises(messages.MessageError):
            messages.decode(messages.Tick, payload)
    tick = messages.Tick(seq=3, t_s=0.3, dt_s=0.1, mode="lockstep")
    assert messages.decode(messages.Tick, messages.encode(tick)) == tick
