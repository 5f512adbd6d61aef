"""Record a real lockstep game (world + agents as processes) and read it back."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import clickswarm, free_port, stop_process, wait_port
from test_recorder import wait_alive

from swarm import bus
from swarm import messages as m
from swarm.recording import reader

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
    got = list(reader.read_messages(out))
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


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the server was stopped
def test_play_streams_the_session_to_a_live_viewer(tmp_path: Path) -> None:
    """``play --record F --viewer URL``: a rerun server (headless, saving what it gets
    instead of showing it) receives every message that the file has."""
    from swarm.webviewer import rerun_command

    port = free_port()
    live, out = tmp_path / "live.rrd", tmp_path / "file.rrd"
    viewer = subprocess.Popen([*rerun_command(), "--bind", "127.0.0.1", "--port", str(port),
                               "--save", str(live)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_port(port)
        played = subprocess.run(
            [sys.executable, "-m", "clickswarm", "play", "--config", "intersect", "--policy",
             "fixed", "--record", str(out), "--viewer", f"rerun+http://127.0.0.1:{port}/proxy",
             "--json"], capture_output=True, text=True, timeout=120)
        assert played.returncode == 0, played.stderr[-2000:]
        assert json.loads(played.stdout.splitlines()[-1])["mission_complete"] is True
        want = sorted(p[1:] for p in reader.read_payloads(out))
        got: list = []
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and len(got) < len(want):
            time.sleep(0.5)
            try:
                got = sorted(p[1:] for p in reader.read_payloads(live))
            except ValueError:  # no file, or not a whole chunk in it yet
                got = []
    finally:
        stop_process(viewer)
    assert len(want) > 400
    assert got == want, f"the live viewer got {len(got)} of {len(want)} messages"
    for path in (out, live):  # the file and the viewer both get the default blueprint
        assert views(path) == sorted([("2D", "arena", "/"),
                                      ("TimeSeries", "closest pair distance", "/metrics"),
                                      ("TextLog", "events and commands", "/log")])
        for shown in ("/arena/**", "/robots/**", "/metrics/**", "/log/**"):
            assert entity_rows(path, shown) > 0, f"{path}: nothing at {shown} to show"


def views(path: Path) -> list[tuple[str, str, str]]:
    """The views of the default blueprint in a .rrd: (kind, name, origin)."""
    import rerun as rr

    reader = rr.chunk.RrdReader(path)
    (blueprint,) = reader.blueprints()
    found = []
    for chunk in reader.stream(store=blueprint):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            found.append(tuple(batch.column(f"ViewBlueprint:{c}").to_pylist()[0][0]
                               for c in ("class_identifier", "display_name", "space_origin")))
    return sorted(found)


def entity_rows(path: Path, content: str) -> int:
    import rerun as rr

    stream = rr.chunk.RrdReader(path).stream().filter(content=content)
    return sum(chunk.to_record_batch().num_rows for chunk in stream)
