"""The paper's Tables 2 and 3 in ``clickswarm experiment``: players as conditions (scripted
and recorded), the paper's figures beside ours, fidelity, and the comparison figure."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import check_golden

from deploy.conditions import Condition, default_label, paper_conditions, parse_conditions
from deploy.demo import summary_lines
from deploy.experiment import ExperimentResult, run_experiment
from deploy.players import Pairing, click_pauses
from deploy.tables import fidelity, tables_markdown, team_row
from miner import paper
from miner.game import Click
from miner.mine import write_jsonl
from swarm.features import FEATURES
from swarm.messages import Command, Event, Pose, RobotState, Tick

PNG = b"\x89PNG\r\n\x1a\n"


def run_cli(*args: str, timeout: float = 180.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "clickswarm", *args], env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)


def one_split_policy(path: Path, range_cm: float = 30.0) -> str:
    """A policy file whose tree is ``range_cm <= 30: action``, naming no operator."""
    doc = {"format": "clickswarm-policy", "version": 1,
           "features": [{"name": f} for f in FEATURES],
           "classes": ["no_action", "action"],
           "tree": {"children_left": [1, -1, -1], "children_right": [2, -1, -1],
                    "feature": [0, -2, -2], "threshold": [range_cm, -2.0, -2.0],
                    "value": [[10, 5], [0, 5], [10, 0]], "class": [0, 1, 0]}}
    path.write_text(json.dumps(doc))
    return str(path)


def summary(config: str, seed: int, sim_s: float, collisions: int,
            robots: dict[str, tuple[str, int, float]], complete: bool = True) -> dict:
    """A world summary: robots as {id: (policy, pauses, pause time s)}."""
    return {"config": config, "seed": seed, "mode": "lockstep", "mission_complete": complete,
            "sim_time_s": sim_s, "wall_time_s": 1.0, "collisions": collisions,
            "min_pair_distance_m": 0.2,
            "robots": {r: {"policy": p, "visited": ["p1"], "pauses": n, "pause_time_s": t,
                           "pauses_by": {}, "path_length_m": 1.0, "lost": False}
                       for r, (p, n, t) in robots.items()}}


def test_player_specs_parse_label_and_fail_clearly():
    c = parse_conditions("player:scripted:ranger; me:=player:a.rrd,b.jsonl")
    assert [(x.label, x.persona, x.recordings) for x in c] == [
        ("player-ranger", "ranger", ()), ("me", None, (Path("a.rrd"), Path("b.jsonl")))]
    assert c[0].team(["r1", "r2"]) == c[1].team(["r1"]) == "none"
    assert default_label("player:x.rrd") == "player-recorded"
    with pytest.raises(ValueError, match="persona 'nobody'"):
        parse_conditions("player:scripted:nobody")
    with pytest.raises(ValueError, match="'notes.txt' is not a recording"):
        parse_conditions("player:notes.txt")


def test_paper_conditions_added_once_where_the_tables_need_them():
    fixed, mined, player = parse_conditions("fixed;mined:p.json;player:scripted:ranger")
    added = paper_conditions([fixed, mined, player], ["A", "intersect", "close"],
                             [(player, mined, None)])
    assert added == [Condition("r1-mined", "r1=mined:p.json", None),
                     Condition("one-of-each", "r1=mined:p.json,*=fixed", ("intersect", "close"))]
    assert paper_conditions([fixed, mined, player, *added], ["A", "intersect"],
                            [(player, mined, None)]) == []
    assert paper_conditions([mined], ["A", "C"], []) == []  # no test case, no Table 3


def test_click_pauses_follow_pause_resume_and_toggle():
    clicks = [Click(0, 0, "pause", "p", 1.0), Click(0, 0, "pause", "p", 1.5),  # already paused
              Click(0, 0, "resume", "p", 3.0), Click(0, 1, "toggle", "p", 2.0),
              Click(0, 1, "toggle", "p", 2.5), Click(0, 1, "toggle", "p", 9.0),
              Click(0, 0, "resume", "p", 4.0)]  # not paused: nothing
    assert click_pauses(clicks, 3, end_t_s=10.0) == [(1, 2.0), (2, 1.5), (0, 0.0)]


def golden_rows() -> tuple[list[dict], list[Condition], list[Pairing]]:
    fixed, mined, player = parse_conditions("fixed;mined:p.json;player:scripted:ranger")
    conditions = [fixed, mined, player, *paper_conditions(
        [fixed, mined, player], ["A", "intersect"], [(player, mined, None)])]
    figures = {  # (condition, config): [(sim s, collisions, pauses, pause s), ...] per seed
        ("all-fixed", "A"): [(40.0, 0, 2, 3.0), (44.0, 0, 4, 5.0)],
        ("all-fixed", "intersect"): [(15.0, 0, 2, 4.0), (15.5, 0, 2, 4.5)],
        ("all-mined", "A"): [(42.0, 0, 10, 12.0), (48.0, 1, 14, 20.0)],
        ("all-mined", "intersect"): [(16.0, 0, 1, 5.0), (17.0, 0, 3, 7.0)],
        ("player-ranger", "A"): [(41.0, 0, 1, 0.5), (43.0, 1, 3, 2.5)],
        ("player-ranger", "intersect"): [(13.0, 0, 1, 2.0), (14.0, 0, 1, 3.0)],
        ("r1-mined", "A"): [(40.0, 1, 1, 2.0), (41.0, 0, 2, 3.0)],
        ("r1-mined", "intersect"): [(16.0, 0, 1, 5.5), (16.5, 0, 1, 6.5)],
        ("one-of-each", "intersect"): [(14.5, 0, 1, 4.0), (15.0, 0, 2, 4.0)],
    }
    by_label = {c.label: c for c in conditions}
    rows = []
    for (label, config), games in figures.items():
        for seed, (sim_s, coll, pauses, pause_s) in enumerate(games, 101):
            robots = {"r1": ("p", pauses, pause_s), "r2": ("p", 0, 0.0)}
            rows.append(team_row(by_label[label], config, seed,
                                 summary(config, seed, sim_s, coll, robots), "x.rrd"))
    return rows, conditions, [Pairing(player, mined, "`p.json` was mined from scripted:ranger")]


def test_tables_layout_golden():
    rows, conditions, pairings = golden_rows()
    tables = tables_markdown(rows, conditions, ["A", "intersect"], 2, pairings)
    check_golden("tables.md", tables)
    for cell in (paper.TABLE2_PLAYER, paper.TABLE2_MINED, *paper.TABLE3["intersect"].values()):
        assert cell.pauses in tables and cell.total_s in tables and cell.average_s in tables


def test_fidelity_compares_the_player_and_its_mined_policy():
    rows, _, pairings = golden_rows()
    a, intersect, pooled = fidelity(rows, pairings[0], ["A", "intersect"])
    assert (a.config, a.games, a.collisions, a.mission_time_s) == ("A", (2, 2), (1, 1),
                                                                   (42.0, 45.0))
    assert a.time_ratio == pytest.approx(45.0 / 42.0) and a.within
    assert intersect.time_ratio == pytest.approx(16.5 / 13.5) and not intersect.within
    assert pooled.config == "all" and pooled.games == (4, 4) and not pooled.within


def recorded_game(path: Path) -> Path:
    """A short console game of two robots on intersect, as a .jsonl recording: r1 paused at
    0.3 s and resumed at 0.8 s; r2 toggled at 0.5 s and left paused to the end (1.0 s)."""
    items: list = []
    for seq in range(11):
        t = round(seq * 0.1, 3)
        items.append(("clock", Tick(seq=seq, t_s=t, dt_s=0.1, mode="realtime")))
        for i, r in enumerate(("r1", "r2")):
            items.append((f"robot/{r}/pose", Pose(robot=r, seq=seq, t_s=t, x_m=1.0 + t,
                                                  y_m=0.5 + i, yaw_rad=0.0, vx_mps=0.1,
                                                  vy_mps=0.0, source="sim")))
            items.append((f"robot/{r}/state", RobotState(
                robot=r, seq=seq, t_s=t, mode="moving", paused_by="", policy="none",
                goal="p1", remaining_m=1.0, wp_x_m=3.0, wp_y_m=0.5 + i)))
        for when, robot, op in ((0.3, "r1", "pause"), (0.5, "r2", "toggle"),
                                (0.8, "r1", "resume")):
            if abs(t - when) < 1e-9:
                items.append((f"robot/{robot}/cmd", Command(op=op, issued_by="operator:web",
                                                            t_s=t, robot=robot)))
    s = summary("intersect", 7, 1.0, 0, {"r1": ("none", 0, 0.0), "r2": ("none", 0, 0.0)})
    items.append(("event", Event(kind="game_end", t_s=1.0, detail=s)))
    write_jsonl(items, path)
    return path


def test_recorded_player_figures_come_from_the_clicks(tmp_path):
    game = recorded_game(tmp_path / "console.jsonl")
    condition = parse_conditions(f"player:{game}")[0]
    result = run_experiment([condition], ["intersect"], 1, tmp_path / "out")
    [row] = result.rows
    assert (row["condition"], row["config"], row["seed"], row["rrd"]) == (
        "player-recorded", "intersect", 7, str(game))
    assert (row["pauses"], row["pause_time_s"], row["r1_pause_time_s"],
            row["r2_pause_time_s"]) == (2, 1.0, 0.5, 0.5)
    tables = (tmp_path / "out" / "tables.md").read_text()
    assert "## Table 2: player-recorded against the policy mined from that player" in tables
    assert "| number of pauses | 5.00 (1.22) | 2.00 (0.00) |" in tables
    assert "| games | 5 | 1 |" in tables
    assert "No mined policy from this player among the conditions." in tables
    assert (tmp_path / "out" / "comparison.png").read_bytes()[:8] == PNG


@pytest.mark.parametrize("spec, configs, says", [
    ("player:{game}", "A", "recording {game} is a game of intersect, which --configs leaves out"),
    ("player:/no/such.rrd", "A", "recording /no/such.rrd: no such file"),
    ("player:scripted:bob", "A", "persona 'bob': expected one of scripted:ranger"),
])
def test_bad_players_are_one_line_and_exit_2(tmp_path, spec, configs, says):
    game = recorded_game(tmp_path / "console.jsonl")
    done = run_cli("experiment", "--policies", spec.format(game=game), "--configs", configs,
                   "--out", str(tmp_path / "x"), timeout=60.0)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and says.format(game=game) in lines[0], done.stderr
    assert not (tmp_path / "x" / "games.csv").exists()


@pytest.fixture(scope="module")
def scripted(tmp_path_factory) -> Path:
    """The scripted player and its (stand-in) mined policy on intersect, one game each, with
    the conditions the paper's tables add: r1 alone mined, one of each."""
    out = tmp_path_factory.mktemp("paper")
    policy = one_split_policy(out / "policy.json")
    done = run_cli("experiment", "--policies", f"fixed;player:scripted:ranger;mined:{policy}",
                   "--configs", "intersect", "--games", "1", "--seed-base", "101",
                   "--no-record", "--out", str(out / "run"))
    assert done.returncode == 0, done.stderr
    return out / "run"


def test_scripted_player_plays_with_robots_on_none(scripted):
    with (scripted / "games.csv").open(newline="") as f:
        rows = {r["condition"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"all-fixed", "player-ranger", "all-mined", "r1-mined", "one-of-each"}
    assert all(r["status"] == "ok" and r["seed"] == "101" for r in rows.values())
    assert (rows["player-ranger"]["r1_policy"], rows["player-ranger"]["r2_policy"]) == (
        "none", "none")
    assert rows["r1-mined"]["r2_policy"] == "none" and rows["one-of-each"]["r2_policy"] == "fixed"
    [doc] = [d for d in json.loads((scripted / "games.json").read_text())
             if d["condition"] == "player-ranger"]
    clicks = sum(r["pauses_by"].get("operator", 0) for r in doc["summary"]["robots"].values())
    assert clicks == int(rows["player-ranger"]["pauses"]) > 0  # ranger paused someone


def test_tables_hold_table_2_table_3_and_fidelity(scripted):
    tables = (scripted / "tables.md").read_text()
    assert "## Table 2: player-ranger against the policy mined from that player" in tables
    assert ("| metric | human player #1 (paper) | player-ranger (ours) | 95 % CI | mined "
            "policy, one robot (paper) | r1-mined (ours) | 95 % CI | all-mined, every robot "
            "(ours) | 95 % CI |") in tables
    assert "| games | 5 | 1 |  | 15 | 1 |  | 1 |  |" in tables
    assert "does not name its player; taken as mined from scripted:ranger" in tables
    assert "## Table 3: the test cases, all-mined and one of each" in tables
    assert "| | (a) both mined | 13.00 (10.40) |" in tables
    assert "| | (b) one of each | not stated | 1 |" in tables
    assert "| player-ranger | all-mined | intersect | 1 / 1 |" in tables
    assert (scripted / "comparison.png").read_bytes()[:8] == PNG


def test_demo_summary_is_short_and_says_everything(tmp_path):
    rows, conditions, pairings = golden_rows()
    result = ExperimentResult(rows, "", [], 1.0, conditions, pairings)
    found = fidelity(rows, pairings[0], ["A", "intersect"])
    policy = Path(one_split_policy(tmp_path / "policy.json"))
    lines = summary_lines(result, found, {"scripted:ranger": policy}, "scripted:ranger",
                          tmp_path / "index.md")
    text = "\n".join(lines)
    assert len(lines) < 25
    assert any(ln.split()[:3] == ["all-mined", "1", "in"] and "45.0 / 16.5" in ln
               for ln in lines), text
    assert any(ln.startswith("one-of-each") and " - / 14.8 " in ln for ln in lines), text
    assert ("player-ranger: collisions 1 / 1, mission time 27.8 / 30.8 s (x1.108) over 4 / 4 "
            "games: NOT within") in text
    assert "demo: tree mined from scripted:ranger (deployed):" in text
    assert "  range_cm <= 30: action (5)" in text and "  range_cm > 30: no_action (10)" in text
    assert f"demo: report in {tmp_path / 'index.md'}" in text
