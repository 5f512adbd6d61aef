"""A* on the occupancy grid: paths stay clear of walls and go through doorways."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.arena import CLEARANCE_M, ConfigError, load_arena, load_game
from swarm.planner import NoPath, line_of_sight, plan


@pytest.fixture(scope="module")
def grid():
    return load_game("A").grid


def samples(start, waypoints, step=0.005):
    pts = [start, *waypoints]
    for a, b in zip(pts, pts[1:]):
        n = max(2, int(math.dist(a, b) / step))
        for t in np.linspace(0, 1, n):
            yield a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])


def test_paths_stay_clear_of_walls(grid):
    arena = load_arena()
    rng = np.random.default_rng(7)
    free = np.argwhere(grid.free)
    checked = 0
    for _ in range(40):
        (j0, i0), (j1, i1) = free[rng.integers(len(free), size=2)]
        start, goal = grid.centre(i0, j0), grid.centre(i1, j1)
        route = plan(grid, start, goal)
        worst = min(arena.wall_distance(x, y) for x, y in samples(start, route.waypoints))
        # the grid keeps centres CLEARANCE_M from walls, to within one cell diagonal
        assert worst >= CLEARANCE_M - grid.resolution_m * 0.71, (start, goal, worst)
        assert route.waypoints[-1] == goal
        length = sum(math.dist(a, b) for a, b in zip([start, *route.waypoints], route.waypoints))
        assert route.length_m == pytest.approx(length)
        assert route.length_m >= math.dist(start, goal) - 1e-9
        checked += 1
    assert checked == 40


def test_path_between_rooms_goes_through_doorways(grid):
    start, goal = (0.3, 0.3), (4.2, 2.9)  # room 1 to room 6, corners apart
    route = plan(grid, start, goal)
    crossings = []
    for (x0, y0), (x1, y1) in zip([start, *route.waypoints], route.waypoints):
        for wall_x in (1.6, 3.2):
            if (x0 - wall_x) * (x1 - wall_x) < 0:
                crossings.append(("x", y0 + (wall_x - x0) * (y1 - y0) / (x1 - x0)))
        if (y0 - 1.6) * (y1 - 1.6) < 0:
            crossings.append(("y", x0 + (1.6 - y0) * (x1 - x0) / (y1 - y0)))
    assert crossings, "a path from room 1 to room 6 must cross inner walls"
    doors = {"x": (0.8, 2.4), "y": (0.8, 2.4, 4.0)}
    for axis, at in crossings:
        assert min(abs(at - d) for d in doors[axis]) <= 0.25 - CLEARANCE_M + 0.02, (axis, at)
    assert route.length_m < 6.5


def test_straight_line_when_in_sight(grid):
    route = plan(grid, (0.3, 0.3), (1.2, 1.2))
    assert route.waypoints == ((1.2, 1.2),)
    assert route.length_m == pytest.approx(math.dist((0.3, 0.3), (1.2, 1.2)))
    assert not line_of_sight(grid, (0.8, 0.3), (2.4, 0.3))  # through the wall at x = 1.6


def test_no_path_into_a_closed_room():
    import dataclasses

    arena = load_arena()
    sealed = dataclasses.replace(arena, walls=arena.walls + (
        type(arena.walls[0])(1.6, 0.5, 1.6, 1.1), type(arena.walls[0])(0.5, 1.6, 1.1, 1.6)))
    grid = sealed.grid()
    with pytest.raises(NoPath):
        plan(grid, (0.3, 0.3), (2.4, 0.4))


def test_bad_config_files_name_the_problem(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nrobots = [{ id = "r1", x_m = 1.6, y_m = 0.3 }]\n'
                   'points = [{ id = "p1", x_m = 0.5, y_m = 0.5 }]\n')
    with pytest.raises(ConfigError, match="r1 at .* inside a wall"):
        load_game(str(bad))
    with pytest.raises(ConfigError, match="no such file"):
        load_game(str(tmp_path / "missing.toml"))
    bad.write_text("robots = [")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_game(str(bad))
    bad.write_text('robots = [{ id = "r1", x_m = "0.3", y_m = 0.3 }]\npoints = []\n')
    with pytest.raises(ConfigError) as err:
        load_game(str(bad))
    assert str(err.value) == f"game config {bad}: $.robots[0].x_m: expected a number, got a string"
    bad.write_text('robots = "r1"\npoints = []\n')
    with pytest.raises(ConfigError, match=r"\$\.robots: expected an array, got a string"):
        load_game(str(bad))
    arena = tmp_path / "arena.toml"
    arena.write_text("width_m = 4.8\nheight_m = 0\nwall_thickness_m = 0.04\nwalls = []\n")
    bad.write_text(f'arena = "{arena}"\nrobots = []\npoints = []\n')
    with pytest.raises(ConfigError, match=rf"arena {arena}: \$\.height_m: expected a number > 0"):
        load_game(str(bad))
