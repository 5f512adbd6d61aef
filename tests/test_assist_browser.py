"""``clickswarm study --assist`` played by a "person" in Chromium: the correction loop.

Game 1 is free play (policy ``none``): when the two robots close in the player pauses
one, then the other, lets the second go and the first once they are apart (two pauses:
the least a tree is mined from), every pause a correction of ``none``. The study mines
the player's tree from it into ``OUT/NAME/round-1/``, and game 2 runs that tree: the
robots report ``mined:.../round-1/policy.json``, the banner says so, and the player's
click on a robot the tree lets go is recorded as a correction (``Command.intervention``,
with ``policy_said``). The rounds' report (rounds.json) holds both rounds and the page
shows them. Without a browser: the console's clicks as corrections, the series'
policies, the admin page's rounds, and a bad ``--assist`` in one line with exit status 2.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import click_robot, free_port, needs_chromium, pid_alive
from test_study_browser import (
    APART_M,
    HOLD_MAX_S,
    NEAR_M,
    SNAPSHOT,
    closest_pair,
    study_in_chromium,
)

from miner.mine import load_game
from swarm import bus
from swarm.arena import load_game as load_config
from swarm.messages import Command, RobotState, encode
from swarm.recording import reader
from swarm_launch.serve import admin_page
from swarm_launch.study import Study

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "operator"))

from swarm_operator.web import Console  # noqa: E402

PLAYER = "alice"
CONFIGS = ("intersect", "close")
STARTED = (  # this game's robots, every one with a state, the clock running
    "(config) => clickswarm.game.hello.config === config && !clickswarm.game.over && "
    "clickswarm.ready() && clickswarm.game.tick && clickswarm.game.hello.robots.every("
    "id => clickswarm.game.states[id])")
SUMMARY = {"mission_complete": True, "sim_time_s": 20.0, "collisions": 0}
MODE = "([id, mode]) => clickswarm.game.states[id] && clickswarm.game.states[id].mode === mode"


# ---- without a browser --------------------------------------------------------------

def state(robot: str, t_s: float, mode: str = "moving", paused_by: str = "",
          policy: str = "mined:p.json") -> RobotState:
    return RobotState(robot=robot, seq=round(t_s * 10), t_s=t_s, mode=mode,  # type: ignore[arg-type]
                      paused_by=paused_by, policy=policy, goal="p1",  # type: ignore[arg-type]
                      remaining_m=1.0, wp_x_m=1.0, wp_y_m=1.0)


def test_a_click_corrects_what_the_robots_state_shows_the_policy_decided() -> None:
    keys = bus.Keys("t")
    console = Console(load_config("intersect"), keys, issued_by=PLAYER, corrections=True)

    def show(s: RobotState) -> None:
        console.absorb(keys.robot(s.robot, "state"), encode(s))

    def click(robot: str) -> tuple[str, bool, str]:
        _, cmd = console.command({"type": "click", "robot": robot, "view_t_s": 1.0})
        return cmd.op, cmd.intervention, cmd.policy_said

    show(state("r1", 1.0))
    show(state("r2", 1.0, "paused", "policy"))
    assert click("r1") == ("pause", True, "go")  # the policy let it go
    show(state("r1", 1.5, "paused", "operator"))
    assert click("r1") == ("resume", False, "")  # the player's own pause ends
    # its resume not in its state yet: a second click pauses it again, as a toggle would
    assert click("r1") == ("pause", True, "go")
    assert click("r2") == ("resume", True, "pause")  # the policy held it: a release
    show(state("r2", 2.5, "paused", "failsafe"))
    assert click("r2") == ("resume", False, "")  # the fail-safe, not the policy
    show(state("r1", 3.0, "done"))
    assert click("r1") == ("toggle", False, "")  # neither moving nor paused: no correction
    plain = Console(load_config("intersect"), keys, issued_by=PLAYER)
    assert plain.command({"type": "click", "robot": "r1"})[1].op == "toggle"


def test_an_assisted_series_runs_the_latest_tree_else_the_first_policy(tmp_path: Path) -> None:
    study = Study(PLAYER, CONFIGS, 3, tmp_path, assist="")
    assert study.policy() == "none" and "free play" in study.status()["assist"]["text"]
    study.start()
    study.finish(2, SUMMARY, 1.0)
    assert study.state == "training"
    study.trained(None, "", "no tree mined (nothing)")  # no click: the next game as this one
    assert study.state == "ready" and study.policy() == "none"
    tree = str(tmp_path / PLAYER / "round-2" / "policy.json")
    study.start()
    study.finish(3, SUMMARY, 1.0)
    study.trained({"round": 2}, tree, "round 2: ...")
    assert study.policy() == f"mined:{tree}" and study.policy(1) == "none"
    assert study.status()["assist"]["round"] == 2 and study.rounds == [{"round": 2}]
    assert "tree of round 2" in study.status()["assist"]["text"]
    fixed = Study(PLAYER, CONFIGS, 2, tmp_path, assist="fixed")
    assert fixed.policy() == "fixed"
    assert Study(PLAYER, CONFIGS, 2, tmp_path).policy() == "none"
    assert "assist" not in Study(PLAYER, CONFIGS, 2, tmp_path).status()


def test_the_admin_page_shows_an_assisted_players_rounds(tmp_path: Path) -> None:
    study = Study(PLAYER, CONFIGS, 2, tmp_path, assist="")
    record = {"round": 1, "config": "intersect", "policy": "none", "interventions": 2,
              "interventions_per_min": 7.5, "mission_time_s": 15.8, "pause_time_s": 5.7,
              "collisions": 0, "agreement_pct": 66.67, "mined_agreement_pct": None}
    study.start()
    study.finish(4, SUMMARY, 1.0)
    study.trained(record, str(tmp_path / PLAYER / "round-1" / "policy.json"), "round 1")
    page = admin_page({"max_games": 1, "queue": [], "running": [], "players": [
        {"rounds": [], **study.status(), "played": 1, "report_text": None}]})
    assert "tree of round 1" in page
    row = re.search(r"<tr><td>1</td>.*?</tr>", page)
    assert row and re.findall(r"<td>(.*?)</td>", row.group(0)) == [
        "1", "intersect", "<code>none</code>", "2", "7.50", "15.8", "5.7", "0", "66.7", "-"]


@pytest.mark.parametrize("policy, message", [
    ("mined:/no/such/policy.json", "policy file /no/such/policy.json: no such file"),
    ("bogus", "policy 'bogus': unknown"),
])
def test_assist_with_a_policy_that_does_not_exist_is_one_line_and_exit_2(
        tmp_path: Path, policy: str, message: str) -> None:
    run = subprocess.run([sys.executable, "-m", "clickswarm", "study", "--player", PLAYER,
                          "--assist", policy, "--out", str(tmp_path / "study"), "--port",
                          str(free_port())], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f"clickswarm study: error: --assist {policy}: {message}"), run.stderr
    assert not (tmp_path / "study").exists()


# ---- in Chromium ----------------------------------------------------------------------

def play_free(page, config: str, timeout_s: float = 60.0) -> int:
    """When the pair closes in, pause one robot of it, then (its pause shown) the other;
    let the second go at once and the first once the pair is apart. The clicks made."""
    page.wait_for_function(STARTED, arg=config, timeout=60_000)
    clicks, first, second, since, last_d = 0, None, None, 0.0, float("inf")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        snap = page.evaluate(SNAPSHOT)
        if snap["over"]:
            return clicks
        d, a, b = closest_pair(snap["poses"])
        modes = snap["modes"]
        if first is None and d < NEAR_M and d < last_d and modes.get(a) == "moving":
            click_robot(page, a)
            clicks, first, since = clicks + 1, a, time.monotonic()
        elif first is not None and second is None and modes.get(first) == "paused":
            second = b if first == a else a
            if modes.get(second) == "moving":
                click_robot(page, second)
                clicks += 1
        elif second is not None and modes.get(second) == "paused" and clicks == 2:
            click_robot(page, second)
            clicks += 1
        elif clicks == 3 and (d > APART_M and d > last_d
                              or time.monotonic() - since > HOLD_MAX_S):
            click_robot(page, first)
            clicks += 1
        last_d = d
        page.wait_for_timeout(40)
    raise AssertionError(f"the game did not end within {timeout_s} s")


def correct_one_game(page, config: str) -> str:
    """Pause a robot the tree lets go (a correction), let it go once its pause shows,
    and watch the game to its end; the robot clicked."""
    page.wait_for_function(STARTED, arg=config, timeout=60_000)
    # a robot's first state may still be idle (its agent has not had a tick yet)
    robot = page.wait_for_function(
        "clickswarm.game.hello.robots.find(id => clickswarm.game.states[id].mode === "
        "'moving') || (clickswarm.game.over && 'none moved')", timeout=20_000).json_value()
    assert robot != "none moved", "the game ended before a robot moved"
    click_robot(page, robot)
    page.wait_for_function(MODE, arg=[robot, "paused"], timeout=20_000)
    click_robot(page, robot)
    page.wait_for_function("clickswarm.game.over", timeout=60_000)
    return robot


def commands_of(path: Path) -> list[Command]:
    return [msg for _, msg in reader.read_messages(path) if isinstance(msg, Command)]


@needs_chromium
def test_a_two_game_assisted_series_runs_the_first_games_tree_and_records_corrections(
        tmp_path: Path) -> None:
    out = tmp_path / "study"
    folder = out / PLAYER
    tree = folder / "round-1" / "policy.json"
    with study_in_chromium(out, 4, "--assist") as (said, err, page):
        # the page draws the study's status once it comes over the socket
        page.wait_for_function("document.getElementById('assist').innerText"
                               ".includes('free play')", timeout=30_000)
        page.click("#start")
        free_clicks = play_free(page, CONFIGS[0])
        said.wait_for(r"^game 1 of 2 \(intersect\): .* -> \S+ \(policy none\)$")
        said.wait_for(r"^round 1: none: \d+ interventions", timeout=60)
        page.wait_for_function("clickswarm.study().game === 2 && "
                               "clickswarm.study().state === 'ready'", timeout=30_000)
        banner = page.inner_text("#study")
        assert "tree of round 1" in banner and "round-1/policy.json" in banner, banner
        before = page.evaluate("clickswarm.game.sent.length")  # game 1's
        page.click("#start")
        robot = correct_one_game(page, CONFIGS[1])
        policies = page.evaluate("Object.values(clickswarm.game.states)"
                                 ".map(s => s.policy)")
        corrections = page.evaluate(
            "(n) => clickswarm.game.sent.slice(n).map(m => m.command)"
            ".filter(c => c.intervention)", before)
        said.wait_for(rf"^game 2 of 2 \(close\): .* -> \S+ \(policy mined:{tree}\)$")
        report = Path(said.wait_for(r"^report: (\S+)$", timeout=60).group(1))
        page.wait_for_function("clickswarm.study().state === 'done'", timeout=10_000)
        rows = page.locator("#rounds tbody tr").all_inner_texts()
    # game 2 ran game 1's tree, as its robots reported it to the page and the recording
    assert set(policies) == {f"mined:{tree}"}
    second = folder / f"{CONFIGS[1]}-2.rrd"
    ran = {m.policy for _, m in reader.read_messages(second) if isinstance(m, RobotState)}
    assert ran == {f"mined:{tree}"}
    # the click on a robot the tree let go: a correction, in the recording and to the miner
    commands = commands_of(second)
    assert [(c.op, c.robot, c.intervention, c.policy_said, c.issued_by)
            for c in commands][:1] == [("pause", robot, True, "go", PLAYER)]
    assert len(corrections) == sum(c.intervention for c in commands) >= 1
    game, _ = load_game(second)
    assert any(c.intervention and c.policy_said == "go" and c.op == "pause"
               for c in game.clicks)
    # free play: every pause corrected none
    free = commands_of(folder / f"{CONFIGS[0]}-1.rrd")
    assert free_clicks == 4 and len(free) == free_clicks
    assert all(c.intervention and c.policy_said == "go" for c in free if c.op == "pause")
    # the rounds' report: both rounds, on the page and beside the recordings
    rounds = json.loads((folder / "rounds.json").read_text())
    assert [r["round"] for r in rounds] == [1, 2]
    assert [r["policy"] for r in rounds] == ["none", "mined:round-1/policy.json"]
    assert rounds[1]["interventions"] == sum(c.intervention for c in commands)
    for r in rounds:
        assert {"interventions_per_min", "mission_time_s", "pause_time_s", "collisions",
                "agreement_pct"} <= set(r)
    assert [row.split()[:2] for row in rows] == [["1", "none"], ["2", "tree"]], rows
    assert rows[1].split()[2] == "1", rows  # game 2 ran the tree of round 1
    assert report == folder / "round-2" / "report.md" and report.exists()
    assert (folder / "round-2" / "policy.json").exists()
    err.rest()
    started = [int(pid) for pid in re.findall(r"started \S+ \S+ pid (\d+)", "\n".join(err.seen))]
    assert started and not [pid for pid in started if pid_alive(pid)]
