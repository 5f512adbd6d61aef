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
from conftest import Listener, pid_alive

from swarm import bus, messages


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_lost_robot_points_are_reauctioned(router, sig):
    keys = bus.Keys()
    with bus.open_session(bus.BusOptions(connect=(router,))) as session:
        listen = Listener(session, keys, ["event", "robot/r2/state"])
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
            while time.monotonic() < deadline and not (
                    (states := listen.of(messages.RobotState)) and states[-1].seq >= 60):
                time.sleep(0.002)
            assert states[-1].visited == [], "r2 must be lost with points to visit"
            os.kill(pid, sig)
            killed = time.monotonic()
            out, _ = proc.communicate(timeout=120)
        finally:
            if pid and pid_alive(pid):
                os.kill(pid, signal.SIGKILL)
            if proc.poll() is None:
                proc.kill()
            listen.close()
    summary = json.loads(out.strip().splitlines()[-1])
    lost = [(t, e) for t, e in listen.timed(messages.Event) if e.kind == "robot_lost"]
    assert lost and lost[0][1].robots == ["r2"], lost
    after = lost[0][0] - killed
    print(f"{sig.name}: lost after {after:.3f} s")
    # SIGKILL closes the link at once; a hung process is seen after the 1 s lease
    limit = 1.0 if sig == signal.SIGKILL else 1.5
    assert after < limit, f"lost after {after:.2f} s"
    assert summary["robots"]["r2"]["lost"] is True
    assert summary["mission_complete"] is True
    visited = [p for r in summary["robots"].values() for p in r["visited"]]
    assert sorted(visited) == [f"p{i}" for i in range(1, 9)]
    assert summary["robots"]["r2"]["visited"] == []
    assert summary["collisions"] == 0
