"""Closest point of approach (CPA) of two robots that keep their velocities.

For the relative position ``p`` of one robot from the other and their relative velocity
``v`` (the same difference, other minus this or this minus other, for both), the distance
``|p + v t|`` is least at ``t* = -(p . v) / |v|^2``: the closest point of approach of
velocity-obstacle collision avoidance (Fiorini & Shiller, "Motion planning in dynamic
environments using velocity obstacles", IJRR 1998; the ``ttc`` policy, the scripted
players and the ``relative`` feature set all judge danger by it). The time is clipped to
a range, an option:

- ``signed=False``: ``[0, horizon_s]``, the closest approach still to come within the
  horizon (``t = 0``: now, the pair is opening);
- ``signed=True``: ``[-horizon_s, horizon_s]``, negative once the closest approach is
  past (the ``relative`` set's ``tca_s``); the distance is then the least from now on,
  the distance now.

Both keep the arithmetic that the games and the mined trees were made with, to the last
bit: unsigned, on floats with :mod:`math`, a relative speed under 1e-6 m/s is no relative
motion (``t = 0``); signed, elementwise with numpy (floats, or the miner's arrays of every
tick and pair at once), ``|v|^2`` is floored at 1e-12. They differ only there and in the
last bit of ``hypot``.

Here, at the bottom of ``swarm``, rather than in ``swarm.policies.geometry``: the features
(below the policies) and the operator's personas use it without loading the policy
package or the planner.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

MIN_VV = 1e-12  # (m/s)^2: slower relative motion than this is none


class Approach(NamedTuple):
    """When and how near: floats, or arrays of one shape (``signed`` on arrays)."""

    t_s: Any  # time of closest approach from now (s)
    d_m: Any  # distance then (m)


def closest_approach(px: Any, py: Any, vx: Any, vy: Any, horizon_s: float, *,
                     signed: bool = False) -> Approach:
    """The closest approach of a pair at relative position (px, py) m and relative velocity
    (vx, vy) m/s held constant, the time within [0, horizon_s], or [-horizon_s, horizon_s]
    when ``signed`` (negative: past; the distance then the distance now)."""
    vv = vx * vx + vy * vy
    if signed:
        t = np.clip(-(px * vx + py * vy) / np.maximum(vv, MIN_VV), -horizon_s, horizon_s)
        ahead = np.maximum(t, 0.0)
        return Approach(t, np.hypot(px + vx * ahead, py + vy * ahead))
    t = 0.0 if vv < MIN_VV else min(max(-(px * vx + py * vy) / vv, 0.0), horizon_s)
    return Approach(t, math.hypot(px + vx * t, py + vy * t))
