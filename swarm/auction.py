"""Sequential single-item auction of interest points (Koenig et al., "The power
of sequential single-item auctions for agent coordination", AAAI 2006).

The paper's team "uses a simple auction-based mechanism to distribute the
interest points" (section 3.1). Each round the auctioneer (the world) announces
the points still unallocated; every robot bids once: its cheapest point, priced
by the marginal A* path cost of appending it to its tour, plus the tour's cost
so far (the MiniMax bidding rule of Lagoudakis et al., RSS 2005). Pure marginal
bids (MiniSum) hand most points to one robot and leave the others idle; the
paper's robots all explore, so the team's longest tour is what is kept short.
The lowest bid wins that point; ties go to the lower robot id. Rounds repeat
until every point is allocated. A lost robot's unvisited points are auctioned
again the same way.

Here are both sides: a robot's bid (:func:`best_bid`, what an agent sends), the
round's winner (:func:`winner`) and the rounds the world runs (:class:`Auctioneer`:
announce, wait for the bids, award), so the mechanism reads in one place. The
auctioneer is free of the bus: it announces, awards and waits through functions
it is given.

A team of a hundred with three hundred points makes :func:`best_bid` price every
point from every robot, an A* search each, in each of three hundred rounds. An agent
bids through a :class:`Bidder` instead, which makes the same bid with a few: it tries
the points nearest first by a lower bound of the path cost (the straight line: no path
is shorter), and stops at the first whose bound alone makes a dearer bid than the best
so far; the points sorted by bound from each place a tour ends are kept, so a round
walks down a list. ``bench/auction_speed.py`` times it; ``tests/test_allocation.py``
holds it to the allocations :func:`best_bid` gave.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import lru_cache

import msgspec

from swarm.arena import InterestPoint
from swarm.messages import Announce, Award, Bid, Point

log = logging.getLogger(__name__)

BID_TIMEOUT_S = 10.0  # a round waits at most this long for the bids
BOUND_SLACK_M = 1e-9  # a path's length, summed in floats, may undercut the straight line

Place = tuple[float, float]


@lru_cache(maxsize=1024)  # the world sorts its live robots by it while it waits for bids
def robot_order(robot: str) -> tuple[str, int, str]:
    """Natural order of robot ids: r2 before r10."""
    m = re.fullmatch(r"([A-Za-z_-]*)(\d*)(.*)", robot)
    assert m is not None
    return (m.group(1), int(m.group(2) or 0), m.group(3))


def best_bid(robot: str, round_: int, tour: Sequence[tuple[float, float]],
             points: Sequence[Point],
             cost: Callable[[tuple[float, float], tuple[float, float]], float]) -> Bid | None:
    """The robot's bid for the point it can add most cheaply to ``tour``.

    ``tour`` is where the robot is now followed by its unvisited points; the bid
    is the cost of the tour with the point appended."""
    so_far = sum(cost(a, b) for a, b in zip(tour, tour[1:]))
    best: tuple[float, str] | None = None
    for p in points:
        c = so_far + cost(tour[-1], (p.x_m, p.y_m))
        if math.isfinite(c) and (best is None or (c, p.id) < best):
            best = (c, p.id)
    if best is None:
        return None
    return Bid(robot=robot, round=round_, point=best[1], cost_m=round(best[0], 6))


def straight_lines(a: Place, bs: list[Place]) -> list[float]:
    """The straight-line distance from ``a`` to each of ``bs``: no path is shorter."""
    return [math.dist(a, b) for b in bs]


class Bidder:
    """A robot's bids, as :func:`best_bid` makes them, priced nearest first.

    ``cost`` is the path cost (the agent's A*, cached), ``bounds`` lower bounds of it
    from one place to many (:func:`straight_lines`, or
    :func:`swarm.planner.lower_bounds`, which knows the walls). From where its tour
    ends, the points are tried in order of their bound; once the tour
    so far plus a point's bound exceeds the best bid priced, no point after it can bid
    lower, so none is priced. Ties on cost go to the lower point id, as in
    :func:`best_bid`: every point whose bound does not exceed the best is priced."""

    def __init__(self, robot: str, cost: Callable[[Place, Place], float],
                 bounds: Callable[[Place, list[Place]], list[float]] = straight_lines) -> None:
        self.robot = robot
        self.cost = cost
        self.bounds = bounds
        self._nearest: dict[Place, tuple[frozenset[str], list[tuple[float, str]]]] = {}

    def bid(self, round_: int, tour: Sequence[Place], points: Mapping[str, Point]) -> Bid | None:
        """The bid for the point of ``points`` (those announced, by id) it can add most
        cheaply to ``tour`` (where the robot is, then its unvisited points): the tour's
        cost with the point appended."""
        so_far = sum(self.cost(a, b) for a, b in zip(tour, tour[1:]))
        end = tour[-1]
        best: tuple[float, str] | None = None
        for bound, pid in self._by_bound(end, points):
            p = points.get(pid)
            if p is None:
                continue
            if best is not None and so_far + bound > best[0] + BOUND_SLACK_M:
                break
            c = so_far + self.cost(end, (p.x_m, p.y_m))
            if math.isfinite(c) and (best is None or (c, p.id) < best):
                best = (c, p.id)
        if best is None:
            return None
        return Bid(robot=self.robot, round=round_, point=best[1], cost_m=round(best[0], 6))

    def _by_bound(self, end: Place, points: Mapping[str, Point]) -> list[tuple[float, str]]:
        """The points by their bound from ``end``: kept from an earlier round, unless
        this one announces a point that was not among them (a re-auction's)."""
        kept = self._nearest.get(end)
        if kept is None or not points.keys() <= kept[0]:
            bounds = self.bounds(end, [(p.x_m, p.y_m) for p in points.values()])
            ranked = sorted(zip(bounds, points))
            kept = (frozenset(points), ranked)
            self._nearest[end] = kept
        return kept[1]


def winner(round_: int, bids: Iterable[Bid]) -> Award | None:
    """Lowest bid wins; ties to the lower robot id."""
    ranked = sorted((b for b in bids if b.round == round_),
                    key=lambda b: (b.cost_m, robot_order(b.robot)))
    if not ranked:
        return None
    b = ranked[0]
    return Award(round=round_, point=b.point, robot=b.robot, cost_m=b.cost_m)


class Auctioneer:
    """The world's side of the auction. Each round it announces the points left to the
    live robots (``bidders()``), waits (``wait(until, timeout_s)``) until each has bid
    or is no longer live, and awards the point of the lowest bid; ``award`` gives it to
    the robot (and says so) before the next round, so a robot lost meanwhile gives its
    points back. Round numbers go on through the game's re-auctions.

    A robot whose tour did not grow and whose point was not awarded would bid the same
    again (its cheapest point is still there, and fewer points cannot make another
    cheaper): its bid is kept into the next round, whose announce asks only the others
    (``Announce.robots``: the winner, and those that bid for the point it won). The
    rounds and awards are those of asking everyone each round; a hundred robots answer
    three hundred rounds with a few bids each instead of a hundred."""

    def __init__(self, announce: Callable[[Announce], None], award: Callable[[Award], None],
                 wait: Callable[[Callable[[], bool], float], bool],
                 bidders: Callable[[], list[str]]) -> None:
        self.announce = announce
        self.award = award
        self.wait = wait
        self.bidders = bidders
        self.bids: dict[str, Bid] = {}  # by robot; those of other rounds are ignored
        self.round = 0

    def take(self, bid: Bid) -> None:
        self.bids[bid.robot] = bid

    def allocate(self, points: Sequence[InterestPoint]) -> None:
        """Round 0: every point announced, the pre-assigned ones (test cases) awarded to
        their robots; then the others auctioned."""
        self.announce(Announce(round=0, points=[announced(p) for p in points], robots=[]))
        for p in points:
            if p.robot is not None:
                self.award(Award(round=0, point=p.id, robot=p.robot, cost_m=0.0))
        self.auction([p for p in points if p.robot is None])

    def auction(self, points: Sequence[InterestPoint]) -> None:
        """Rounds until every point is awarded, no robot is live or a round has no bids."""
        left = [announced(p) for p in points]
        kept: dict[str, Bid] = {}  # bids that stand for the next round, by robot
        while left:
            robots = self.bidders()
            if not robots:
                break
            bids = self._round(left, robots, kept)
            award = winner(self.round, bids)
            if award is None:
                log.warning("auction round %d: no bids for %s", self.round,
                            [p.id for p in left])
                break
            self.award(award)
            left = [p for p in left if p.id != award.point]
            kept = {b.robot: b for b in bids if b.robot != award.robot and b.point != award.point}

    def _round(self, points: list[Point], robots: list[str], kept: dict[str, Bid]) -> list[Bid]:
        """One round among ``robots``: those without a bid ``kept`` are asked; the bids
        of the round, theirs and the kept ones (of robots still live)."""
        self.round += 1
        self.bids.clear()
        ask = [r for r in robots if r not in kept]
        self.announce(Announce(round=self.round, points=points, robots=ask))
        self.wait(lambda: self._all_bid(ask), BID_TIMEOUT_S)
        asked = [b for b in self.bids.values() if b.round == self.round and b.robot in ask]
        return asked + [msgspec.structs.replace(kept[r], round=self.round)
                        for r in robots if r in kept]

    def _all_bid(self, robots: list[str]) -> bool:
        """Every robot asked bid, or is no longer live (lost: not waited for)."""
        live = set(self.bidders())
        return all(r in self.bids or r not in live for r in robots)


def announced(p: InterestPoint) -> Point:
    """An interest point as an announce lists it (and an agent knows it)."""
    return Point(id=p.id, x_m=p.x_m, y_m=p.y_m)
