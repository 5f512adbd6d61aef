"""Who hears whom: the states the world relays to each robot with its tick.

A policy decides from the robots within its reach only (``Policy.reach_m``, told in
each ``RobotState.reach_m``), so the world sends each robot (:class:`RobotTick`) the
states of those within its reach, plus ``RELAY_MARGIN_M``, and, unless it is parked
itself with no point left to go to (it plans no more), of every parked robot (done
or lost: the planner routes around them wherever they are). A robot whose reach is
unbounded or not known (no pose yet; a policy swap among its commands, whose new
reach its next state tells) hears every robot. So a policy misses nobody it would
decide by, and a lockstep game (the protocol of :mod:`swarm.agent`) stays exact.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol, TypeVar

import numpy as np

from swarm.messages import Pose, RobotState

# added to a robot's reach: the distance is measured between the poses the robots
# report, which may differ from those they steer by (the tracker's) by a few cm
RELAY_MARGIN_M = 0.1


class Listener(Protocol):
    """What the relay reads of a robot (the world's record of it)."""

    @property
    def lost(self) -> bool: ...
    @property
    def swapping(self) -> bool: ...  # a set_policy among its commands: its reach not known
    @property
    def assigned(self) -> list[str]: ...
    @property
    def state(self) -> RobotState | None: ...


L = TypeVar("L", bound=Listener)


def audience(robots: Sequence[L]) -> list[list[L]]:
    """For each of ``robots``, those whose states it hears, in the order given; a robot
    that has not reported yet hears every robot that has."""
    known = [r for r in robots if r.state is not None]
    heard = dict(zip(map(id, known), _heard_by(known), strict=True)) if known else {}
    return [heard.get(id(r), known) for r in robots]


def _heard_by(known: list[L]) -> list[list[L]]:
    """For each robot of ``known`` (all with a state), those it hears but itself."""
    states = [(r, r.state) for r in known if r.state is not None]
    reach = np.array([math.inf if r.swapping or st.pose is None or st.reach_m is None
                      else st.reach_m + RELAY_MARGIN_M for r, st in states])
    parked = np.array([r.lost or st.pose is None or st.mode == "done" for r, st in states])
    plans = np.array([not (r.lost or (st.mode == "done" and set(r.assigned) <= set(st.visited)))
                      for r, st in states])
    near = pair_distances([st.pose for _, st in states]) <= reach[:, None]
    near |= (parked[None, :] & plans[:, None]) | np.isinf(reach)[:, None]
    np.fill_diagonal(near, False)
    return [[known[k] for k in np.flatnonzero(row)] for row in near]


def pair_distances(poses: Sequence[Pose | None]) -> np.ndarray:
    """Every pair's distance (m); NaN where a pose is not known."""
    xy = np.array([(p.x_m, p.y_m) if p is not None else (np.nan, np.nan) for p in poses])
    return np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
