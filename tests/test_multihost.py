"""Across hosts: router and world on one host, agents on two others, built from
network namespaces joined by veth pairs. Cutting one host's link freezes its
robots at once (no tick reaches them); restoring it lets them rejoin and the
game finish with no collision.

The world sees the cut robots lost after the 1 s lease, or, when the router is
caught forwarding to the dead link (eclipse-zenoh/zenoh#1876: a push to a
transport being closed can stall the router's receive side), only once the
link is back; the rest of the team then waits with it, which is safe but slow.

Needs root and iproute2 (``ip netns``); skipped with the reason elsewhere. All
addresses live inside namespaces this test creates and deletes.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import Listener, stop_process

from swarm import bus, messages

REPO = Path(__file__).resolve().parents[1]
PORT = 17447


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


def _netns_available() -> str | None:
    if os.geteuid() != 0:
        return "needs root to create network namespaces"
    if shutil.which("ip") is None:
        return "needs iproute2 (apt-get install iproute2)"
    probe = f"csprobe{os.getpid() % 100000}"
    try:
        _ip("netns", "add", probe)
        _ip("netns", "del", probe)
    except (subprocess.CalledProcessError, OSError) as exc:
        return f"ip netns does not work here: {exc}"
    return None


class Hosts:
    """Namespaces r (router, world), a (agent r1), b (agents r2, r3), plus a veth from
    the test's own namespace to r, each link its own /24 inside 10.<n>.0.0/16."""

    def __init__(self) -> None:
        tag = os.getpid() % 100000
        self.net = 64 + os.getpid() % 128
        self.ns = {h: f"cs{tag}{h}" for h in "rab"}
        self.cable = {"a": (f"cs{tag}ra", f"cs{tag}ar"), "b": (f"cs{tag}rb", f"cs{tag}br"),
                      "t": (f"cs{tag}rt", f"cs{tag}tr")}
        self.created: list[str] = []

    def addr(self, link: str, side: int) -> str:
        return f"10.{self.net}.{'abt'.index(link) + 1}.{side}"

    def build(self) -> None:
        for ns in self.ns.values():
            _ip("netns", "add", ns)
            self.created.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        for link, (r_end, far_end) in self.cable.items():
            _ip("link", "add", r_end, "type", "veth", "peer", "name", far_end)
            _ip("link", "set", r_end, "netns", self.ns["r"])
            _ip("-n", self.ns["r"], "addr", "add", f"{self.addr(link, 1)}/24", "dev", r_end)
            _ip("-n", self.ns["r"], "link", "set", r_end, "up")
            if link != "t":
                _ip("link", "set", far_end, "netns", self.ns[link])
                _ip("-n", self.ns[link], "addr", "add", f"{self.addr(link, 2)}/24",
                    "dev", far_end)
                _ip("-n", self.ns[link], "link", "set", far_end, "up")
            else:
                _ip("addr", "add", f"{self.addr(link, 2)}/24", "dev", far_end)
                _ip("link", "set", far_end, "up")

    def set_link(self, link: str, up: bool) -> None:
        _ip("-n", self.ns["r"], "link", "set", self.cable[link][0], "up" if up else "down")

    def run(self, host: str, *argv: str, log: Path) -> subprocess.Popen:
        with open(log, "w") as err:
            return subprocess.Popen(["ip", "netns", "exec", self.ns[host], sys.executable,
                                     "-m", "swarm.cli", "-v", *argv], cwd=REPO,
                                    stdout=subprocess.DEVNULL, stderr=err, text=True)

    def destroy(self) -> None:
        for ns in self.created:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
        subprocess.run(["ip", "link", "del", self.cable["t"][1]], capture_output=True,
                       timeout=10)


@pytest.fixture
def hosts():
    why = _netns_available()
    if why:
        pytest.skip(why)
    h = Hosts()
    try:
        h.build()
        yield h
    finally:
        h.destroy()


def test_game_across_hosts_survives_a_cut_link(hosts, tmp_path):
    summary_file = tmp_path / "summary.json"
    endpoint = f"tcp/127.0.0.1:{PORT}"
    procs = [hosts.run("r", "router", "--listen", f"tcp/0.0.0.0:{PORT}",
                       log=tmp_path / "router.log")]
    try:
        time.sleep(1.5)
        procs.append(hosts.run("r", "world", "--config", "A", "--mode", "realtime", "--speed",
                               "4", "--summary", str(summary_file), "--connect", endpoint,
                               log=tmp_path / "world.log"))
        for host, robot in (("a", "r1"), ("b", "r2"), ("b", "r3")):
            procs.append(hosts.run(host, "agent", "--id", robot, "--config", "A", "--policy",
                                   "fixed", "--seed", "1", "--connect",
                                   f"tcp/{hosts.addr(host, 1)}:{PORT}",
                                   log=tmp_path / f"{robot}.log"))
        keys = bus.Keys()
        with bus.open_session(bus.BusOptions(
                connect=(f"tcp/{hosts.addr('t', 1)}:{PORT}",))) as session:
            listen = Listener(session, keys, ["event", "robot/*/truth", "clock"])
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not (
                    (ticks := listen.of(messages.Tick)) and ticks[-1].seq >= 60):
                time.sleep(0.02)
            assert ticks and ticks[-1].seq >= 60, "the game across hosts did not start"
            hosts.set_link("b", up=False)
            cut = time.monotonic()
            time.sleep(3.0)
            hosts.set_link("b", up=True)
            restored = time.monotonic()
            try:
                procs[1].wait(90)
            except subprocess.TimeoutExpired:
                logs = {p.name: p.read_text()[-600:] for p in tmp_path.glob("*.log")}
                pytest.fail(f"the game did not end; events {listen.of(messages.Event)[-6:]}, "
                            f"logs {logs}")
            time.sleep(0.5)
            listen.close()
    finally:
        for p in reversed(procs):
            stop_process(p)
    events = listen.timed(messages.Event)
    truths: dict[str, list[tuple[float, messages.Pose]]] = {}
    for t, p in listen.timed(messages.Pose):
        truths.setdefault(p.robot, []).append((t, p))
    lost = {e.robots[0]: t for t, e in events if e.kind == "robot_lost"}
    found = {e.robots[0]: t for t, e in events if e.kind == "robot_found"}
    assert set(lost) == {"r2", "r3"}, [e for _, e in events]
    print(f"lost after {', '.join(f'{r} {lost[r] - cut:.2f} s' for r in sorted(lost))}")
    for robot in ("r2", "r3"):
        late = lost[robot] - cut
        assert late < 1.5 or 0 <= lost[robot] - restored < 1.0, \
            f"{robot} seen lost {late:.2f} s after the cut"
        assert robot in found and found[robot] > restored
        before = [p for t, p in truths[robot] if t < cut][-1]
        after = [p for t, p in truths[robot] if t > restored][0]
        assert math.hypot(after.x_m - before.x_m, after.y_m - before.y_m) < 0.02, \
            f"{robot} moved while cut off"
    summary = json.loads(summary_file.read_text())
    assert summary["mission_complete"] is True
    assert summary["collisions"] == 0
    visited = sorted(p for r in summary["robots"].values() for p in r["visited"])
    assert visited == [f"p{i}" for i in range(1, 9)]
