"""``clickswarm make-game``: the paper's rooms in a grid, a team spread over them, the
same files for the same seed, any command reads them, a team too big is refused in one
line, and a small generated game is one in which every robot works."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from collections import Counter

import pytest
from conftest import game

from clickswarm import cli
from swarm.arena import CLEARANCE_M, load_arena, load_game
from swarm.makegame import SPACING_M, make_arena, make_game, most_robots
from swarm_launch.launch import comparable


def make(capsys, tmp_path, *flags: str, name: str = "g.toml") -> tuple[int, str]:
    """``clickswarm make-game FLAGS --out TMP/NAME``: its exit status and its stderr."""
    capsys.readouterr()
    status = cli.main(["make-game", *flags, "--out", str(tmp_path / name)])
    return status, capsys.readouterr().err


def test_three_by_two_rooms_are_the_papers_arena():
    made, paper = make_arena(3, 2), load_arena()
    assert (made.width_m, made.height_m, made.walls, made.rooms) == \
        (paper.width_m, paper.height_m, paper.walls, paper.rooms)


def test_places_are_spread_over_the_rooms_clear_of_walls_and_of_each_other():
    g = make_game("g", 30, 4, 3, 3, seed=5)
    assert [r.id for r in g.robots] == [f"r{k}" for k in range(1, 31)]
    assert len(g.points) == 90 and all(p.robot is None for p in g.points)
    places = [(t.x_m, t.y_m) for t in (*g.robots, *g.points)]
    assert min(math.dist(a, b) for a, b in itertools.combinations(places, 2)) >= SPACING_M - 1e-9
    assert min(g.arena.wall_distance(x, y) for x, y in places) >= CLEARANCE_M
    def room(x: float, y: float) -> int:
        return next(k for k, (x0, y0, x1, y1) in enumerate(g.arena.rooms)
                    if x0 < x < x1 and y0 < y < y1)
    for things in (g.robots, (*g.robots, *g.points)):
        per_room = Counter(room(t.x_m, t.y_m) for t in things)
        assert len(per_room) == 12 and max(per_room.values()) - min(per_room.values()) <= 1


def test_the_same_seed_writes_the_same_files_and_any_command_reads_them(capsys, tmp_path):
    for name, seed in (("a", "3"), ("b", "3"), ("c", "4")):
        status, err = make(capsys, tmp_path, "--robots", "10", "--rooms", "3x2",
                           "--points-per-robot", "2", "--seed", seed, name=f"{name}.toml")
        assert status == 0, err
    a, b, c = ((tmp_path / f"{n}.toml").read_text().partition("robots = [")[2] for n in "abc")
    assert a == b and a != c
    assert (tmp_path / "a-arena.toml").read_text() == (tmp_path / "c-arena.toml").read_text()
    elsewhere = subprocess.run(  # the arena is found next to the game, wherever one runs
        [sys.executable, "-c", f"from swarm.arena import load_game; g = load_game("
         f"{str(tmp_path / 'a.toml')!r}); print(len(g.robots), len(g.points), g.arena.name)"],
        capture_output=True, text=True, cwd="/", timeout=60)
    assert elsewhere.stdout.split() == ["10", "20", "rooms3x2"], elsewhere.stderr
    assert load_game(str(tmp_path / "a.toml")).robots == make_game("a", 10, 3, 2, 2, 3).robots


@pytest.mark.parametrize("flags, says", [
    (["--robots", "200", "--rooms", "8x5", "--points-per-robot", "3"],
     f"--robots 200: 8x5 rooms hold at most {most_robots(8, 5, 3)} robots"),
    (["--rooms", "8by5"], "--rooms 8by5: expected COLSxROWS"),
    (["--robots", "many"], "--robots many: expected a whole number"),
    (["--points-per-robot", "0"], "--points-per-robot 0: expected at least 1"),
    (["--seed", "-2"], "--seed -2: expected 0 or more"),
])
def test_a_bad_size_is_one_line_and_exit_status_2(capsys, tmp_path, flags, says):
    status, err = make(capsys, tmp_path, *flags)
    assert status == 2 and err.count("\n") == 1, err
    assert err.startswith(f"clickswarm make-game: error: {says}")
    assert not list(tmp_path.iterdir())


def test_in_a_small_generated_game_every_robot_works(capsys, tmp_path):
    assert make(capsys, tmp_path, "--robots", "6", "--rooms", "2x2", "--points-per-robot",
                "2", "--seed", "1")[0] == 0
    summary = game(config=str(tmp_path / "g.toml"), policy="fixed", seed=1)
    assert summary["mission_complete"] and summary["collisions"] == 0
    assert summary["sim_time_s"] < 60.0  # 2 points each, rooms of 1.6 m, at 0.12 m/s
    robots = summary["robots"]
    assert len(robots) == 6 and all(r["path_length_m"] > 0 and r["visited"]
                                    for r in robots.values())
    assert sum(len(r["visited"]) for r in robots.values()) == 12
    assert all(r["late_inputs"] == 0 for r in robots.values())
    again = game(config=str(tmp_path / "g.toml"), policy="fixed", seed=1)
    assert comparable(again) == comparable(summary)
