"""The sequential single-item auction: lowest bid wins, ties to the lower id,
every point awarded exactly once."""

from __future__ import annotations

import math

from swarm.auction import best_bid, robot_order, winner
from swarm.messages import Bid, Point


def euclid(a, b):
    return math.dist(a, b)


def test_lowest_bid_wins_ties_to_lower_id():
    bids = [Bid(robot="r10", round=3, point="p1", cost_m=1.0),
            Bid(robot="r2", round=3, point="p2", cost_m=1.0),
            Bid(robot="r3", round=3, point="p3", cost_m=2.0),
            Bid(robot="r1", round=2, point="p9", cost_m=0.1)]  # another round: ignored
    award = winner(3, bids)
    assert (award.robot, award.point, award.cost_m) == ("r2", "p2", 1.0)
    assert winner(4, bids) is None
    assert sorted(["r10", "r2", "r1"], key=robot_order) == ["r1", "r2", "r10"]


def test_bid_is_tour_cost_plus_marginal_for_cheapest_point():
    points = [Point(id="a", x_m=3.0, y_m=0.0), Point(id="b", x_m=1.0, y_m=0.0)]
    bid = best_bid("r1", 1, [(0.0, 0.0), (0.0, 2.0)], points, euclid)
    # tour so far 2.0; from (0, 2): b costs sqrt(5), a costs sqrt(13)
    assert bid.point == "b" and math.isclose(bid.cost_m, 2.0 + math.sqrt(5), abs_tol=1e-6)
    assert best_bid("r1", 1, [(0.0, 0.0)], points, lambda a, b: math.inf) is None


def test_every_point_awarded_exactly_once():
    """Run the auction loop as the world does, with three bidders."""
    robots = {"r1": [(0.0, 0.0)], "r2": [(4.0, 0.0)], "r3": [(0.0, 3.0)]}
    points = [Point(id=f"p{i}", x_m=float(i % 4), y_m=float(i // 4)) for i in range(8)]
    left, awarded = list(points), []
    for round_ in range(1, 20):
        if not left:
            break
        bids = [best_bid(r, round_, tour, left, euclid) for r, tour in robots.items()]
        award = winner(round_, [b for b in bids if b])
        lowest = min(b.cost_m for b in bids)
        assert award.cost_m == lowest
        awarded.append(award.point)
        p = next(p for p in left if p.id == award.point)
        robots[award.robot].append((p.x_m, p.y_m))
        left.remove(p)
    assert sorted(awarded) == sorted(p.id for p in points)
    assert len(set(awarded)) == len(points)
    assert all(len(t) > 1 for t in robots.values()), "MiniMax bids spread the work"
