"""Through faults: a robot killed (SIGKILL) or hung (SIGSTOP) mid-game is seen
lost within about the link's lease (1 s), its points are visited by the others, no
collision."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import Lines, Listener, pid_alive, wait_for

from swarm import bus, messages
from swarm.lockstep import BARRIER_TIMEOUT_S

LEASE_S = bus.LEASE_MS / 1000
# a hung robot is seen when its link's lease runs out (LEASE_S after its last message,
# checked every quarter lease), not by the lockstep barrier's time-out (BARRIER_TIMEOUT_S):
# a second of margin beside the lease for a loaded machine, still well short of it
HUNG_SEEN_S = LEASE_S + 1.0
assert HUNG_SEEN_S < BARRIER_TIMEOUT_S


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_lost_robot_points_are_reauctioned(router, sig):
    keys = bus.Keys()
    with bus.open_session(bus.BusOptions(connect=(router,))) as session:
        listen = Listener(session, keys, ["event", "robot/r2/state"])
        proc = subprocess.Popen([sys.executable, "-m", "clickswarm", "play", "--config", "A",
                                 "--policy", "fixed", "--seed", "2", "--router", router,
                                 "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        said, err = Lines(proc.stdout), Lines(proc.stderr)
        pid = None
        try:
            pid = int(err.wait_for(r"started agent r2 pid (\d+)", 60)[1])
            states = wait_for(lambda: [st for st in listen.of(messages.RobotState)
                                       if st.seq >= 10], 60, "r2 did not report tick 10")
            # the lockstep game runs on while the test reads and signals (a fresh clone's
            # busy suite saw r2 reach p1, at tick 96, after a signal at tick 60): tick 10
            assert states[0].visited == [], "r2 must be lost with points to visit"
            os.kill(pid, sig)
            killed = time.monotonic()
            assert proc.wait(120) == 0, err.rest()
            out = said.rest()
        finally:
            if pid and pid_alive(pid):
                os.kill(pid, signal.SIGKILL)
            if proc.poll() is None:
                proc.kill()
            listen.close()
    summary = json.loads(out[-1])
    lost = [(t, e) for t, e in listen.timed(messages.Event) if e.kind == "robot_lost"]
    assert lost and lost[0][1].robots == ["r2"], lost
    after = lost[0][0] - killed
    print(f"{sig.name}: lost after {after:.3f} s")
    # SIGKILL closes the link at once: seen before any lease could run out
    limit = LEASE_S if sig == signal.SIGKILL else HUNG_SEEN_S
    assert after < limit, f"lost after {after:.2f} s"
    assert summary["robots"]["r2"]["lost"] is True
    assert summary["mission_complete"] is True
    visited = [p for r in summary["robots"].values() for p in r["visited"]]
    assert sorted(visited) == [f"p{i}" for i in range(1, 9)]
    assert summary["robots"]["r2"]["visited"] == []
    assert summary["collisions"] == 0
