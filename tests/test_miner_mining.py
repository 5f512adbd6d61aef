"""The miner on synthetic message streams: state vectors, balance, trees, outputs, bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from miner.game import game_from_messages
from miner.mine import Source, mine_games, write_jsonl
from miner.synth import game_stream
from miner.train import fit
from miner.vectors import training_set
from swarm.features import state_vector
from swarm.messages import Command, Event, Pose, RobotState, Tick
from swarm.mined_tree import MinedTree

GOLDEN = Path(__file__).parent / "golden"


def tiny_stream(view_t_s=None, cmd_t_s=0.25, fleet=False, collide=False):
    """Three ticks, three robots; one click on r1 at t=0.25 s."""
    at = {"r1": (0.0, 0.0), "r2": (0.3, 0.4), "r3": (1.0, 0.0)}
    for k in range(3):
        t = k * 0.1
        yield "clock", Tick(seq=k, t_s=t, dt_s=0.1, mode="lockstep")
        for rid, (x, y) in at.items():
            yield f"robot/{rid}/pose", Pose(robot=rid, seq=k, t_s=t, x_m=x + k * 0.01, y_m=y,
                                            yaw_rad=0.0, vx_mps=0.1, vy_mps=0.0, source="sim")
            yield f"robot/{rid}/state", RobotState(
                robot=rid, seq=k, t_s=t, mode="moving", paused_by="", policy="none", goal="p",
                remaining_m=1.0, wp_x_m=x + 0.5, wp_y_m=y + 0.2)
        if k == 1 and collide:
            yield "event", Event(kind="collision", t_s=t, robots=["r1", "r2"])
        if k == 2:
            yield "robot/r1/cmd", Command(op="toggle", issued_by="operator:web", t_s=cmd_t_s,
                                          robot="r1", view_t_s=view_t_s)
            if fleet:
                yield "fleet/cmd", Command(op="pause", issued_by="operator:web", t_s=0.2)


def test_click_goes_to_the_viewed_tick_else_the_latest_before():
    assert game_from_messages(tiny_stream()).clicks[0].tick == 2           # t=0.25 -> tick 2
    assert game_from_messages(tiny_stream(view_t_s=0.1)).clicks[0].tick == 1
    assert game_from_messages(tiny_stream(cmd_t_s=0.15)).clicks[0].tick == 1
    game = game_from_messages(tiny_stream(fleet=True))
    assert len(game.clicks) == 1 and game.fleet_commands == 1


def test_the_action_vector_is_the_clicked_robot_against_its_nearest_robot():
    ds = training_set([game_from_messages(tiny_stream(view_t_s=0.1))])
    act = ds.y == 1
    assert act.sum() == 1 and (~act).sum() == 2          # r2 (50 cm), not r3 (99 cm); two no-click
    assert [o for o, a in zip(ds.other, act, strict=True) if a] == ["r2"]
    row = ds.X[np.flatnonzero(act)[0]]
    want = state_vector(0.01, 0.0, 0.1, 0.0, (0.5, 0.2), 0.31, 0.4)
    assert row.tolist() == pytest.approx(want)
    assert row[0] == pytest.approx(50.0) and row[1] == pytest.approx(math.atan2(0.4, 0.3))
    # no-click vectors never come from the clicked robot at the clicked tick
    assert not any(s == 1 and r == "r1" for s, r, a in zip(ds.seq, ds.robot, act, strict=True)
                   if not a)


def pass_stream():
    """r1 heads +x; r2 beside it, 30 cm up, keeps pace; r3 comes head on from 80 cm. The
    player pauses r1 at t=0.1 s and lets it go at t=0.2 s."""
    at = {"r1": (0.0, 0.0, 0.12, 0.8), "r2": (0.0, 0.3, 0.12, 0.8), "r3": (0.8, 0.0, -0.12, -0.4)}
    for k in range(4):
        t = k * 0.1
        yield "clock", Tick(seq=k, t_s=t, dt_s=0.1, mode="lockstep")
        for rid, (x, y, vx, wx) in at.items():
            yield f"robot/{rid}/pose", Pose(robot=rid, seq=k, t_s=t, x_m=x + vx * t, y_m=y,
                                            yaw_rad=0.0, vx_mps=vx, vy_mps=0.0, source="sim")
            yield f"robot/{rid}/state", RobotState(
                robot=rid, seq=k, t_s=t, mode="moving", paused_by="", policy="none", goal="p",
                remaining_m=1.0, wp_x_m=wx, wp_y_m=y)
        if k in (1, 2):
            yield "robot/r1/cmd", Command(op="pause" if k == 1 else "resume",
                                          issued_by="p", t_s=t, robot="r1", view_t_s=t)


def test_relative_set_labels_a_release_no_action_about_the_closest_approach():
    """paper: every click an action, about the nearest robot (r2, keeping pace 30 cm away);
    relative: the pause an action and the release not, both about r3, the one closing in."""
    game = game_from_messages(pass_stream())
    clicked = lambda ds: [(int(s), o, int(y)) for s, o, y, r in  # noqa: E731
                          zip(ds.seq, ds.other, ds.y, ds.robot, strict=True)
                          if r == "r1" and s in (1, 2)]
    paper = training_set([game])
    assert clicked(paper) == [(1, "r2", 1), (2, "r2", 1)] and paper.releases == 0
    rel = training_set([game], features="relative")
    assert clicked(rel) == [(1, "r3", 1), (2, "r3", 0)] and rel.releases == 1
    assert (rel.y == 1).sum() == 1 and len(rel) == 2 + 2 * rel.clicks


def test_collision_states_give_no_vectors():
    ds = training_set([game_from_messages(tiny_stream(view_t_s=0.1, collide=True))])
    pairs = {(int(s), r, o) for s, r, o in zip(ds.seq, ds.robot, ds.other, strict=True)}
    assert (1, "r1", "r2") not in pairs and (1, "r2", "r1") not in pairs
    assert ds.y.sum() == 1                                  # only r1 vs r3 is left


def test_balance_is_two_no_click_vectors_per_click_spread_through_the_game():
    game = game_from_messages(game_stream("ranger", ticks=2000, seed=5))
    ds = training_set([game])
    assert (ds.y == 0).sum() == 2 * ds.clicks
    assert (ds.y == 1).sum() == ds.clicks
    quiet = np.sort(ds.seq[ds.y == 0])
    gaps = np.diff(quiet)
    assert quiet[0] < 2000 / len(quiet) * 2 and quiet[-1] > 2000 * 0.9
    assert gaps.max() < 4 * 2000 / len(quiet)             # regular, not clustered
    assert (ds.X[:, 0] >= 12.0).all()                       # never a collision state
    again = training_set([game_from_messages(game_stream("ranger", ticks=2000, seed=5))])
    assert np.array_equal(ds.X, again.X) and np.array_equal(ds.y, again.y)


@pytest.fixture(scope="module")
def persona_trees():
    out = {}
    for persona in ("ranger", "header"):
        games = [game_from_messages(game_stream(persona, ticks=2000, seed=s), source=f"{s}")
                 for s in (11, 12)]
        ds = training_set(games)
        out[persona] = (ds, fit(ds.X, ds.y))
    return out


def test_players_with_different_rules_get_different_trees(persona_trees):
    (_, ranger), (_, header) = persona_trees["ranger"], persona_trees["header"]
    names = ("range_cm", "theta_rad", "vx_cmps", "vy_cmps", "hx_cm", "hy_cm")
    assert names[ranger.tree.tree_.feature[0]] == "range_cm"
    assert names[header.tree.tree_.feature[0]] in ("hy_cm", "vy_cmps")
    for result in (ranger, header):
        assert result.cross_validation.correct_pct >= 65
        assert result.cross_validation.kappa >= 0.3
        assert result.training.correct_pct >= result.cross_validation.correct_pct - 1


def test_outputs_and_report_golden(persona_trees, tmp_path):
    ds, result = persona_trees["ranger"]
    games = [game_from_messages(game_stream("ranger", ticks=2000, seed=s), source=f"g{s}.rrd")
             for s in (11, 12)]
    sources = [Source(f"g{s}.rrd", sha256=f"{s:064x}", ticks=2000) for s in (11, 12)]
    (mined,) = mine_games(games, sources, tmp_path)
    report = (tmp_path / "report.md").read_text()
    golden = GOLDEN / "report_ranger.md"
    import os
    if os.environ.get("CLICKSWARM_REGEN_GOLDEN"):
        golden.write_text(report)
    assert report == golden.read_text()
    doc = json.loads((tmp_path / "policy.json").read_text())
    assert doc["metrics"]["min_action_range_cm"] == pytest.approx(ds.X[ds.y == 1, 0].min())
    assert [s["sha256"] for s in doc["sources"]] == [f"{s:064x}" for s in (11, 12)]
    assert set(doc["libraries"]) >= {"numpy", "scikit-learn", "python"}
    tree = MinedTree.load(tmp_path / "policy.json")
    assert [tree.predict(r) for r in ds.X.tolist()] == (result.tree.predict(ds.X) == 1).tolist()
    arff = (tmp_path / "train.arff").read_text().split("@data\n")[1].splitlines()
    assert len(arff) == len(ds)
    assert [float(v) for v in arff[0].split(",")[:6]] == ds.X[0].tolist()
    assert (tmp_path / "range.png").read_bytes()[:4] == b"\x89PNG"


def run_mine(*args):
    return subprocess.run([sys.executable, "-m", "clickswarm", "mine", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def test_cli_mines_one_policy_per_operator(tmp_path):
    write_jsonl(game_stream("ranger", ticks=1500, seed=1), tmp_path / "a.jsonl")
    write_jsonl(game_stream("header", ticks=1500, seed=2, operator="operator:web"),
                tmp_path / "b.jsonl")
    proc = run_mine(tmp_path / "a.jsonl", tmp_path / "b.jsonl", "--out", tmp_path / "out",
                    "--by-operator")
    assert proc.returncode == 0, proc.stderr
    assert "[2/2]" in proc.stderr
    for name in ("scripted_ranger", "operator_web"):
        doc = json.loads((tmp_path / "out" / name / "policy.json").read_text())
        assert len(doc["sources"]) == 1
    assert "minimum action range" in proc.stdout


def write_rrd(stream, path: Path) -> Path:
    """A message stream recorded to ``path`` by the recorder, without the bus."""
    from swarm import bus, messages
    from swarm.recording import recorder, rerun_log

    keys = bus.Keys()
    rec = rerun_log.open_stream(str(path), None)
    r = recorder.Recorder(rec, keys, None)
    for key, msg in stream:
        r.handle("put", keys(key), messages.encode(msg))
    r.flush()
    rec.disconnect()
    return path


def test_cli_reads_rrd_recordings(tmp_path):
    path = write_rrd(game_stream("ranger", ticks=800, seed=1), tmp_path / "g.rrd")
    proc = run_mine(path, "--out", tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "out" / "policy.json").read_text())
    assert doc["sources"][0]["ticks"] == 800 and len(doc["sources"][0]["sha256"]) == 64


def test_cli_skips_a_recording_without_clicks(tmp_path):
    write_jsonl(game_stream("ranger", ticks=600, seed=1), tmp_path / "a.jsonl")
    write_jsonl(game_stream("ranger", ticks=600, seed=2), tmp_path / "b.jsonl")
    quiet = write_rrd(game_stream(None, ticks=300, seed=3), tmp_path / "C2.rrd")
    proc = run_mine(tmp_path / "a.jsonl", quiet, tmp_path / "b.jsonl", "--out", tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    warnings = [ln for ln in proc.stderr.splitlines() if "warning" in ln]
    assert warnings == [f"clickswarm mine: warning: recording {quiet}: no operator clicks "
                        "(per-robot "
                        "pause/resume/toggle commands); skipped"]
    assert "mined 2 recording(s), skipped 1 without operator clicks" in proc.stderr
    doc = json.loads((tmp_path / "out" / "policy.json").read_text())
    assert [Path(s["path"]).name for s in doc["sources"]] == ["a.jsonl", "b.jsonl"]
    assert [(s["path"], s["ticks"], s["clicks"]) for s in doc["skipped"]] == [(str(quiet), 300, 0)]
    report = (tmp_path / "out" / "report.md").read_text()
    assert "in 2 recording(s)" in report
    assert "Skipped, no operator clicks: C2.rrd (300 ticks)." in report


def test_nothing_to_mine_when_no_recording_has_a_click(tmp_path):
    from miner.mine import mine_files

    paths = [tmp_path / f"{name}.jsonl" for name in ("a", "b")]
    for path in paths:
        write_jsonl(game_stream(None, ticks=100, seed=1), path)
    with pytest.raises(ValueError) as err:
        mine_files(paths, tmp_path / "out")
    assert str(err.value) == (f"none of the 2 recordings holds an operator click ({paths[0]}, "
                              f"{paths[1]}); nothing to mine")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("case", ["no_clicks", "corrupt", "truncated", "garbage_rrd", "missing",
                                  "empty"])
def test_cli_bad_input_is_one_line_naming_the_file(tmp_path, case):
    good = tmp_path / "good.jsonl"
    write_jsonl(game_stream("ranger", ticks=300, seed=1), good)
    path = tmp_path / f"{case}.jsonl"
    if case == "no_clicks":
        write_jsonl(game_stream(None, ticks=300, seed=1), path)
    elif case == "corrupt":
        path.write_text(good.read_text().replace('"seq"', '"sqe"', 1))
    elif case == "truncated":
        path.write_bytes(good.read_bytes()[:5000])
    elif case == "garbage_rrd":
        path = tmp_path / "garbage.rrd"
        path.write_bytes(b"RRF2" + bytes(range(256)) * 4)
    elif case == "missing":
        path = tmp_path / "missing.rrd"
    args = [] if case == "empty" else [path]
    proc = run_mine(*args, "--out", tmp_path / "out")
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.strip().splitlines() if "error" in ln]
    assert len(lines) == 1, proc.stderr  # (swarm.recording.reader may log a warning too)
    assert proc.stderr.strip().splitlines()[-1] == lines[0]
    assert "Traceback" not in proc.stderr
    if case == "empty":
        assert "no recordings" in lines[0]
    else:
        assert str(path) in lines[0]
    if case == "no_clicks":
        assert "no operator clicks" in lines[0]
