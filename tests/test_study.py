"""The study's core (which game is next, where it goes, what the page shows) and its edge
checks; tests/test_study_browser.py plays a whole study in a browser."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from swarm_launch.study import Study

SUMMARY = {"mission_complete": True, "sim_time_s": 10.5, "collisions": 1}


def test_a_series_takes_the_configurations_in_turn(tmp_path: Path) -> None:
    study = Study("alice", ("A", "C", "D"), 5, tmp_path)
    assert [study.config(k) for k in range(1, 6)] == ["A", "C", "D", "A", "C"]
    assert study.recording(4) == tmp_path / "alice" / "A-4.rrd"
    assert study.status() == {"player": "alice", "game": 1, "games": 5, "config": "A",
                              "state": "ready", "last": "", "report": None}


def test_the_games_go_ready_playing_ready_then_mining_and_done(tmp_path: Path) -> None:
    study = Study("bob", ("intersect", "close"), 2, tmp_path)
    assert study.start() == "game 1 of 2 is starting"
    with pytest.raises(ValueError, match="game 1 cannot start: the study is playing"):
        study.start()
    study.failed("world exited with status 1")
    assert study.status()["state"] == "ready" and study.k == 1
    assert "start it again" in study.last
    study.start()
    study.finish(0, SUMMARY)
    assert (study.k, study.state, study.config(study.k)) == (2, "ready", "close")
    assert study.last == ("game 1 of 2 (intersect): mission complete in 10.5 sim s, "
                          "1 collisions, 0 clicks")
    study.start()
    study.finish(3, SUMMARY)
    assert study.state == "mining" and study.k == 2
    assert study.to_mine() == [tmp_path / "bob" / "intersect-1.rrd",  # mine skips game 1,
                               tmp_path / "bob" / "close-2.rrd"]  # which had no click
    study.mined(tmp_path / "bob" / "report.md", "mined 1 game(s)")
    assert study.status()["state"] == "done"
    assert study.status()["report"] == str(tmp_path / "bob" / "report.md")


@pytest.mark.parametrize("args, message", [
    (["--player", "al ice"], "--player 'al ice': expected a name of letters"),
    (["--player", "alice", "--games", "0"], "--games 0: expected at least 1"),
    (["--player", "alice", "--configs", "A,nowhere"], "nowhere"),
    (["--player", "alice", "--speed", "0"], "--speed 0.0: expected a positive number"),
])
def test_bad_flags_end_in_one_line_before_anything_starts(tmp_path: Path, args: list[str],
                                                          message: str) -> None:
    run = subprocess.run([sys.executable, "-m", "clickswarm", "study", *args, "--out",
                          str(tmp_path / "s")], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("clickswarm study: error: ")
    assert message in lines[0]
    assert not (tmp_path / "s").exists()
