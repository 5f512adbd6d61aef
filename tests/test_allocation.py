"""The auction shares out the points as it did before it was made fast (issue 25): the
same robot gets the same points in the same order, for A, C and D, grown teams and
generated games, as the golden taken with the code before; the agents' Bidder bids as
:func:`swarm.auction.best_bid` does, the planner's lower bounds are lower bounds, and the
auctioneer that keeps the bids that cannot change awards what asking everyone does. And the
planner's shortcuts find what it found without them: A*'s heuristic read off a table is the
one it worked out at each step, its arrays kept a thread are a thread's, and the waypoints'
coarse look at a line misses no line of sight."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from concurrent.futures import ThreadPoolExecutor
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from conftest import GOLDEN

from swarm.arena import GameConfig, InterestPoint, load_game
from swarm.auction import Auctioneer, Bidder, best_bid, winner
from swarm.makegame import make_game, parse_rooms
from swarm.messages import Announce, Award, Point
from swarm.planner import (
    SQRT2,
    NoPath,
    _farthest_in_sight,
    _scratch,
    astar,
    line_of_sight,
    lower_bounds,
    plan,
)

BENCH = Path(__file__).resolve().parents[1] / "bench" / "auction_speed.py"
CASES = json.loads((GOLDEN / "allocations.json").read_text())["cases"]


@cache
def bench():
    spec = importlib.util.spec_from_file_location("auction_speed", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def allocation(game: GameConfig, seed: int) -> dict[str, list[str]]:
    """bench/auction_speed.py's: the world's auctioneer and the game's agents, no bus."""
    return bench().allocation(game, seed)


def case_game(case: dict) -> GameConfig:
    if "make_game" in case:
        m = case["make_game"]
        return make_game("made", m["robots"], *parse_rooms(m["rooms"]), m["points_per_robot"],
                         m["seed"])
    return load_game(case["config"], case["robots"])


def case_name(case: dict) -> str:
    what = case.get("config") or "make-game {robots} {rooms} {points_per_robot} {seed}".format(
        **case["make_game"])
    return f"{what}-{case.get('robots') or ''}-seed{case['seed']}"


@pytest.mark.parametrize("case", CASES, ids=case_name)
def test_the_auction_shares_the_points_out_as_before(case: dict) -> None:
    assert allocation(case_game(case), case["seed"]) == case["allocation"]


def priced(game: GameConfig):
    @cache
    def cost(a: tuple[float, float], b: tuple[float, float]) -> float:
        try:
            return plan(game.grid, a, b).length_m
        except NoPath:
            return math.inf
    return cost


@pytest.mark.parametrize("config", ["D", "made"])
def test_a_bidder_bids_what_best_bid_bids(config: str) -> None:
    """Random tours over random rounds of points, one Bidder throughout (its kept orders
    reused, and rebuilt when a round brings back points it had not seen)."""
    game = load_game("D") if config == "D" else make_game("made", 8, 3, 2, 2, 3)
    cost = priced(game)
    bidder = Bidder("r1", cost, lambda a, bs: lower_bounds(game.arena, game.grid, a, bs))
    rng = np.random.default_rng(4)
    everything = [Point(id=p.id, x_m=p.x_m, y_m=p.y_m) for p in game.points]
    places = [(p.x_m, p.y_m) for p in everything]
    for round_ in range(60):
        here = (round(float(rng.uniform(0.1, game.arena.width_m - 0.1)), 3),
                round(float(rng.uniform(0.1, game.arena.height_m - 0.1)), 3))
        tour = [here] + [places[k] for k in rng.permutation(len(places))[:round_ % 3]]
        left = [p for p in everything if rng.random() < 0.6] or everything[:1]
        want = best_bid("r1", round_, tour, left, cost)
        assert bidder.bid(round_, tour, {p.id: p for p in left}) == want, (tour, left)


def test_lower_bounds_are_never_longer_than_the_plan() -> None:
    game = make_game("made", 6, 3, 3, 2, 5)
    grid = game.grid
    rng = np.random.default_rng(2)
    free = np.argwhere(grid.free)
    tight = 0
    for k in range(30):
        j, i = free[rng.integers(len(free))]
        a = grid.centre(int(i), int(j)) if k % 3 else (  # and some off the free cells
            float(rng.uniform(0, 4.8)), float(rng.uniform(0, 4.8)))
        bs = [grid.centre(int(i), int(j)) for j, i in free[rng.integers(len(free), size=4)]]
        for b, bound in zip(bs, lower_bounds(game.arena, grid, a, bs)):
            length = plan(grid, a, b).length_m
            assert bound <= length + 1e-9, (a, b, bound, length)
            tight += bound > math.dist(a, b) + 1e-6
    assert tight, "across walls the bound is more than the straight line"


@pytest.mark.parametrize("seed", range(4))
def test_kept_bids_award_what_asking_every_robot_awards(seed: int) -> None:
    """The auctioneer asks only the robots whose bid may have changed; a reference that
    asks every live robot every round awards the same, also when a robot drops out."""
    rng = np.random.default_rng(seed)
    starts = {f"r{k}": [(float(x), float(y))] for k, (x, y) in
              enumerate(rng.uniform(0, 5, (6, 2)).round(2), 1)}
    points = [InterestPoint(f"p{k}", float(x), float(y))
              for k, (x, y) in enumerate(rng.uniform(0, 5, (30, 2)).round(1), 1)]
    gone_at = int(rng.integers(5, 25))  # r3 is lost after this many awards

    def live(awarded: int) -> list[str]:
        return [r for r in starts if r != "r3" or awarded < gone_at]

    tours = {r: list(t) for r, t in starts.items()}
    awards: list[Award] = []

    def announce(msg: Announce) -> None:
        for robot in msg.robots:
            bid = best_bid(robot, msg.round, tours[robot], msg.points, math.dist)
            if bid is not None:
                auctioneer.take(bid)

    def award(msg: Award) -> None:
        awards.append(msg)
        p = next(p for p in points if p.id == msg.point)
        tours[msg.robot].append((p.x_m, p.y_m))

    auctioneer = Auctioneer(announce, award, lambda until, timeout_s: until(),
                            lambda: live(len(awards)))
    auctioneer.auction(points)
    reference, left = [], [Point(id=p.id, x_m=p.x_m, y_m=p.y_m) for p in points]
    tours = {r: list(t) for r, t in starts.items()}
    for round_ in range(1, len(points) + 1):
        bids = [best_bid(r, round_, tours[r], left, math.dist) for r in live(round_ - 1)]
        won = winner(round_, [b for b in bids if b is not None])
        assert won is not None
        reference.append(won)
        p = next(p for p in left if p.id == won.point)
        tours[won.robot].append((p.x_m, p.y_m))
        left.remove(p)
    assert awards == reference
    assert len({a.robot for a in awards}) > 3


def test_a_stars_heuristic_is_the_octile_distance_it_worked_out_at_each_step() -> None:
    """The same floats as ``dx + (SQRT2 - 1) * dy`` (dx >= dy) in Python: the heap's order,
    and so the path, stays the one of the golden allocations."""
    grid = make_game("made", 4, 2, 2, 2, 1).grid
    height = grid.free.shape[0] + 2
    width = len(grid.padded) // height
    for goal in [(0, 0), (grid.free.shape[1] - 1, grid.free.shape[0] - 1), (17, 5), (3, 40)]:
        h, parent = _scratch(grid.padded, height, goal)
        want = []
        for i in range(width):
            for j in range(height):
                dx, dy = abs(i - goal[0] - 1), abs(j - goal[1] - 1)
                want.append(dx + (SQRT2 - 1.0) * dy if dx > dy else dy + (SQRT2 - 1.0) * dx)
        assert h.tolist() == want
        assert set(parent) == {-1}


def test_a_star_on_many_threads_at_once_finds_what_it_finds_alone() -> None:
    """Each thread has its own heuristic and parents (agents may be threads of one
    process); the threads switched as often as can be."""
    grid = make_game("made", 6, 3, 2, 2, 2).grid
    rng = np.random.default_rng(6)
    free = np.argwhere(grid.free)
    pairs = [tuple((int(i), int(j)) for j, i in free[rng.integers(len(free), size=2)])
             for _ in range(8)]
    alone = [astar(grid, a, b) for a, b in pairs]
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        with ThreadPoolExecutor(4) as pool:
            together = list(pool.map(lambda ab: astar(grid, *ab), pairs * 3))
    finally:
        sys.setswitchinterval(switch)
    assert together == alone * 3


def test_the_farthest_point_in_sight_is_the_last_line_of_sight_finds() -> None:
    """Trying every later point with :func:`line_of_sight`, from the last: what the
    waypoints' search finds with a coarse look at each chunk first."""
    game = make_game("made", 6, 3, 3, 2, 5)
    grid = game.grid
    rng = np.random.default_rng(8)
    free = np.argwhere(grid.free)
    for n in range(12):
        cells = free[rng.integers(len(free), size=int(rng.integers(3, 70)))]
        points = [grid.centre(int(i), int(j)) for j, i in cells]
        for k in rng.choice(len(points) - 1, size=min(6, len(points) - 1), replace=False):
            want = next((f for f in range(len(points) - 1, k + 1, -1)
                         if line_of_sight(grid, points[k], points[f])), k + 1)
            assert _farthest_in_sight(grid, points, int(k)) == want, (n, k)
