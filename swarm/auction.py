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
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Sequence

from swarm.messages import Award, Bid, Point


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
