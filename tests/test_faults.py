"""Through faults: a robot killed (SIGKILL) or hung (SIGSTOP) mid-game is seen
lost within a second, its points are visited by the others, no collision."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest
from conftest import pid_alive

from swarm import bus, messages


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_lost_robot_points_are_reauctioned(router, sig):
    keys = bus.Keys()
    seen: dict[str, float] = {}
    states: list[messages.RobotState] = []
    with bus.open_session(bus.BusOptions(connect=(router,))) as session:
        inbox = bus.Inbox(session)
        inbox.subscribe(keys.event)
        inbox.subscribe(keys.robot("r2", "state"))
        stop = threading.Event()

        def listen() -> None:
            while not stop.is_set():
                item = inbox.get(timeout=0.05)
                if item is None:
                    continue
                rel = keys.relative(item[1])
                msg = messages.decode(bus.message_type(rel), item[2])
                if isinstance(msg, messages.Event) and msg.kind == "robot_lost":
                    seen.setdefault("lost", time.monotonic())
                    seen["robot"] = msg.robots[0]
                elif isinstance(msg, messages.RobotState):
                    states.append(msg)

        thread = threading.Thread(target=listen, daemon=True)
        thread.start()
        proc = subprocess.Popen([sys.executable, "-m", "swarm.cli", "play", "--config", "A",
                                 "--policy", "fixed", "--seed", "2", "--router", router,
                                 "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        pid = None
        try:
            deadline = time.monotonic() + 60
            while pid is None and time.monotonic() < deadline:
                m = re.search(r"started agent r2 pid (\d+)", proc.stderr.readline())
                pid = int(m.group(1)) if m else None
            threading.Thread(target=proc.stderr.read, daemon=True).start()
            while time.monotonic() < deadline and not (states and states[-1].seq >= 60):
                time.sleep(0.002)
            assert states and states[-1].visited == [], "r2 must be lost with points to visit"
            os.kill(pid, sig)
            killed = time.monotonic()
            out, _ = proc.communicate(timeout=120)
        finally:
            if pid and pid_alive(pid):
                os.kill(pid, signal.SIGKILL)
            if proc.poll() is None:
                proc.kill()
            stop.set()
            thread.join(2)
    summary = json.loads(out.strip().splitlines()[-1])
    print(f"{sig.name}: lost after {seen['lost'] - killed:.3f} s")
    assert seen.get("robot") == "r2"
    # SIGKILL closes the link at once; a hung process is seen after the 1 s lease
    limit = 1.0 if sig == signal.SIGKILL else 1.5
    assert seen["lost"] - killed < limit, f"lost after {seen['lost'] - killed:.2f} s"
    assert summary["robots"]["r2"]["lost"] is True
    assert summary["mission_complete"] is True
    visited = [p for r in summary["robots"].values() for p in r["visited"]]
    assert sorted(visited) == [f"p{i}" for i in range(1, 9)]
    assert summary["robots"]["r2"]["visited"] == []
    assert summary["collisions"] == 0
