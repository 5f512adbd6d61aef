"""Record a real lockstep game (world + agents as processes) and read it back."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from conftest import clickswarm, stop_process
from test_recorder import wait_alive

from swarm import bus, rrd
from swarm import messages as m

SESSION = "recgame"


def test_record_a_lockstep_game(router: str, tmp_path: Path) -> None:
    out = tmp_path / "intersect.rrd"
    summary_file = tmp_path / "summary.json"
    connect = ["--connect", router, "--session", SESSION]
    game = ["--config", "intersect"]
    procs = [clickswarm("record", "--out", str(out), *game, *connect, stderr=subprocess.PIPE,
                        text=True)]
    recorder = procs[0]
    try:
        with bus.open_session(bus.BusOptions(connect=(router,), session=SESSION)) as session:
            wait_alive(session, bus.Keys(SESSION), "recorder")
        procs.append(clickswarm("world", *game, "--mode", "lockstep", "--max-sim-time", "30",
                                "--summary", str(summary_file), *connect))
        for robot in ("r1", "r2"):
            procs.append(clickswarm("agent", "--id", robot, *game, "--policy", "fixed",
                                    *connect))
        assert procs[1].wait(timeout=90) == 0
        assert recorder.wait(timeout=20) == 0, recorder.stderr.read()
    finally:
        for proc in reversed(procs):
            stop_process(proc)
    summary = json.loads(summary_file.read_text())
    got = list(rrd.read_messages(out))
    ticks = [msg for _, msg in got if isinstance(msg, m.Tick)]
    assert [t.seq for t in ticks] == list(range(ticks[0].seq, ticks[0].seq + len(ticks)))
    assert abs(ticks[-1].t_s - summary["sim_time_s"]) < 1e-6 + ticks[-1].dt_s
    key, last = got[-1]
    assert key == "event" and isinstance(last, m.Event) and last.kind == "game_end"
    assert last.detail["collisions"] == summary["collisions"]
    for robot in ("r1", "r2"):
        states = [msg for k, msg in got if k == f"robot/{robot}/state"]
        assert len(states) >= len(ticks) - 1
        assert states[-1].visited == summary["robots"][robot]["visited"]
        assert states[-1].pauses == summary["robots"][robot]["pauses"]
    collisions = [msg for _, msg in got if isinstance(msg, m.Event) and msg.kind == "collision"]
    assert len(collisions) == (summary["collisions"] if isinstance(summary["collisions"], int)
                               else len(summary["collisions"]))
