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
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Callable, Iterable, Sequence

from swarm.arena import InterestPoint
from swarm.messages import Announce, Award, Bid, Point

log = logging.getLogger(__name__)

BID_TIMEOUT_S = 10.0  # a round waits at most this long for the bids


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
    points back. Round numbers go on through the game's re-auctions."""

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
        self.announce(Announce(round=0, points=[_point(p) for p in points], robots=[]))
        for p in points:
            if p.robot is not None:
                self.award(Award(round=0, point=p.id, robot=p.robot, cost_m=0.0))
        self.auction([p for p in points if p.robot is None])

    def auction(self, points: Sequence[InterestPoint]) -> None:
        """Rounds until every point is awarded, no robot is live or a round has no bids."""
        left = [_point(p) for p in points]
        while left:
            robots = self.bidders()
            if not robots:
                break
            award = self._round(left, robots)
            if award is None:
                break
            self.award(award)
            left = [p for p in left if p.id != award.point]

    def _round(self, points: list[Point], robots: list[str]) -> Award | None:
        """One round among ``robots``: its award, or None when nobody bid."""
        self.round += 1
        self.bids.clear()
        self.announce(Announce(round=self.round, points=points, robots=robots))
        self.wait(lambda: self._all_bid(robots), BID_TIMEOUT_S)
        award = winner(self.round, self.bids.values())
        if award is None:
            log.warning("auction round %d: no bids for %s", self.round, [p.id for p in points])
        return award

    def _all_bid(self, robots: list[str]) -> bool:
        """Every robot of the round bid, or is no longer live (lost: not waited for)."""
        live = self.bidders()
        return all(r in self.bids or r not in live for r in robots)


def _point(p: InterestPoint) -> Point:
    return Point(id=p.id, x_m=p.x_m, y_m=p.y_m)
