"""bench/hosts100.py, small: 12 robots on 4 network-namespace hosts (a router per
host), a realtime game of A at 2x with ``fixed``: mission complete, no collision,
no robot lost, ticks on time (at most 1 in 10 over half a period late: the
machine is shared), and each agent's CPU and memory read from /proc (its
own and proportional memory bounded; resident size reported). And a Ctrl-C
mid-game leaves no namespace and no process behind. Needs root and iproute2;
skipped with the reason elsewhere."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import Lines, stop_process

from swarm.netns import netns_available

BENCH = Path(__file__).resolve().parents[1] / "bench" / "hosts100.py"

pytestmark = pytest.mark.skipif(bool(netns_available()), reason=str(netns_available()))


def _bench(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(BENCH), "--hosts", "4", "--robots", "12",
                             "--speed", "2", *args], text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"), **kwargs)


def _namespaces(pid: int) -> list[str]:
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=10)
    return [line.split()[0] for line in out.stdout.splitlines()
            if line.startswith(f"cs{pid % 100000}")]


def test_twelve_robots_on_four_hosts_in_realtime(tmp_path):
    out = tmp_path / "figures.json"
    bench = _bench("--json", str(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        stdout, stderr = bench.communicate(timeout=120)
    finally:
        stop_process(bench)
    assert bench.returncode == 0, stderr[-2000:]
    print(stdout)
    r = json.loads(out.read_text())
    assert sorted(set(r["placement"].values())) == ["a", "b", "c", "d"]
    assert list(r["placement"].values()).count("a") == 3
    g = r["game"]
    assert g["mission_complete"] is True
    assert g["collisions"] == 0
    assert r["lost"] == []
    assert g["late_ticks"] <= r["ticks"] // 10, f"{g['late_ticks']} of {r['ticks']} ticks late"
    assert g["max_tick_lateness_s"] < 1.0
    agents = {k: v for k, v in r["processes"].items() if k.startswith("agent ")}
    assert len(agents) == 12 and all(v["samples"] > 0 and v["cpu_s"] > 0
                                     for v in agents.values())
    # what an agent adds: its own pages and its share of the shared ones. Its resident
    # size also counts every shared-library page mapped in, which moves with the page
    # cache (53-56 MB in one checkout, 60-65 MB in a fresh clone of the same commit, with
    # the same anonymous memory), so it is reported, not asserted
    assert 0 < r["agents"]["anon_mb"]["max"] <= 30, r["agents"]["anon_mb"]
    assert 0 < r["agents"]["pss_mb"]["max"] <= 40, r["agents"]["pss_mb"]
    assert {k for k in r["processes"] if k.startswith("router ")} == {
        "router r", "router a", "router b", "router c", "router d"}
    assert _namespaces(bench.pid) == []


def test_ctrl_c_mid_game_cleans_up():
    bench = _bench("-v", stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        Lines(bench.stderr).wait_for("agents up in", timeout=60)
        assert len(_namespaces(bench.pid)) == 5
        bench.send_signal(signal.SIGINT)
        assert bench.wait(30) == 130
    finally:
        stop_process(bench)
    assert _namespaces(bench.pid) == []
