"""Across hosts: router and world on one host, agents on two others, built from
network namespaces joined by veth pairs (swarm/netns.py), with a router on every
host as the guide recommends (docs/hosts.md). Cutting one host's link freezes its robots at once
(no tick reaches them); the world sees them lost within 1.5 s while the rest of
the team goes on; restoring the link lets them rejoin and the game finish with no
collision.

Needs root and iproute2 (``ip netns``); skipped with the reason elsewhere. All
addresses live inside namespaces this test creates and deletes.
"""

from __future__ import annotations

import json
import math
import subprocess
import time

import pytest
from conftest import Listener, wait_for

from swarm import bus, messages
from swarm.netns import PORT, Hosts, netns_available

AFTER_LOSS_TICKS = 40  # the clock goes on this long (1 s at --speed 4) before the link returns


@pytest.fixture
def hosts():
    why = netns_available()
    if why:
        pytest.skip(why)
    h = Hosts(("a", "b"), per_host=True)
    try:
        h.build()
        yield h
    finally:
        h.destroy()


def test_game_across_hosts_survives_a_cut_link(hosts, tmp_path):
    summary_file = tmp_path / "summary.json"
    hosts.start_routers(tmp_path)  # once each router says it listens
    world = hosts.run("r", "world", "--config", "A", "--mode", "realtime", "--speed", "4",
                      "--summary", str(summary_file), "--connect", hosts.endpoint("r"),
                      log=tmp_path / "world.log")
    for host, robot in (("a", "r1"), ("b", "r2"), ("b", "r3")):
        hosts.run(host, "agent", "--id", robot, "--config", "A", "--policy", "fixed",
                  "--seed", "1", "--connect", hosts.endpoint(host),
                  log=tmp_path / f"{robot}.log")
    keys = bus.Keys()
    with bus.open_session(bus.BusOptions(
            connect=(f"tcp/{hosts.addr('t', 1)}:{PORT}",))) as session:
        listen = Listener(session, keys, ["event", "robot/*/truth", "clock"])

        def ticks_from(seq: int) -> bool:
            return any(t.seq >= seq for t in listen.of(messages.Tick))

        def seen_lost(robots: set[str]) -> bool:
            return robots <= {e.robots[0] for e in listen.of(messages.Event)
                              if e.kind == "robot_lost"}

        wait_for(lambda: ticks_from(60), 60, "the game across hosts did not reach tick 60")
        hosts.set_link("b", up=False)
        cut = time.monotonic()
        wait_for(lambda: seen_lost({"r2", "r3"}), 10, "the world did not see r2 and r3 lost")
        last = max(t.seq for t in listen.of(messages.Tick))
        wait_for(lambda: ticks_from(last + AFTER_LOSS_TICKS), 10,
                 f"the clock stopped after the loss (last tick {last})")
        hosts.set_link("b", up=True)
        restored = time.monotonic()
        try:
            world.wait(90)
        except subprocess.TimeoutExpired:
            logs = {p.name: p.read_text()[-600:] for p in tmp_path.glob("*.log")}
            pytest.fail(f"the game did not end; events {listen.of(messages.Event)[-6:]}, "
                        f"logs {logs}")
        wait_for(lambda: any(e.kind == "game_end" for e in listen.of(messages.Event)), 10,
                 "the world's game_end did not reach the test")  # its last message
        listen.close()
    hosts.stop()
    events = listen.timed(messages.Event)
    truths: dict[str, list[tuple[float, messages.Pose]]] = {}
    for t, p in listen.timed(messages.Pose):
        truths.setdefault(p.robot, []).append((t, p))
    lost = {e.robots[0]: t for t, e in events if e.kind == "robot_lost"}
    found = {e.robots[0]: t for t, e in events if e.kind == "robot_found"}
    assert set(lost) == {"r2", "r3"}, [e for _, e in events]
    print(f"lost after {', '.join(f'{r} {lost[r] - cut:.2f} s' for r in sorted(lost))}")
    for robot in ("r2", "r3"):
        assert lost[robot] - cut < 1.5, f"{robot} seen lost {lost[robot] - cut:.2f} s after the cut"
        assert robot in found and found[robot] > restored
        before = [p for t, p in truths[robot] if t < cut][-1]
        after = [p for t, p in truths[robot] if t > restored][0]
        assert math.hypot(after.x_m - before.x_m, after.y_m - before.y_m) < 0.02, \
            f"{robot} moved while cut off"
    # the rest of the team went on: the clock kept its pace (a router stall, zenoh#1876,
    # held it about 5 s; seeing them lost, the world re-auctions their points between two
    # ticks and waits for the bids: 0.53 s once on a loaded machine) and r1 kept moving
    during = [t for t, _ in listen.timed(messages.Tick) if cut < t < restored]
    gaps = [b - a for a, b in zip([cut, *during], [*during, restored])]
    print(f"longest tick gap while cut {max(gaps):.2f} s")
    assert max(gaps) < 1.0, f"the clock stalled {max(gaps):.2f} s while host b was cut"
    r1 = [p for t, p in truths["r1"] if cut < t < restored]
    assert len(r1) > 0.5 * len(during), f"r1 sent {len(r1)} poses in {len(during)} ticks"
    summary = json.loads(summary_file.read_text())
    assert summary["mission_complete"] is True
    assert summary["collisions"] == 0
    visited = sorted(p for r in summary["robots"].values() for p in r["visited"])
    assert visited == [f"p{i}" for i in range(1, 9)]
