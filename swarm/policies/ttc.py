"""``ttc``: a predictive baseline from closest approach under constant velocity.

The comparison the paper names as future work (section 5): instead of a fixed
range, each robot predicts, for every active neighbour, the closest approach
of the two robots if both go on toward their next waypoints at top speed
(velocity-obstacle style, cf. van den Berg et al., ORCA, 2011). If they would
come closer than ``KEEP_OUT_M`` within the horizon (parameter ``horizon_s``, 4 s by
default: ``ttc:horizon_s=2``), the robot that would reach
the crossing of the two paths second pauses; on a head-on or follow-on course
the one behind (or, head on, the higher id) pauses and the other plans around
it. A neighbour standing still in the way is waited for.
"""

from __future__ import annotations

import math

from swarm.approach import closest_approach
from swarm.arena import TOP_SPEED_MPS
from swarm.auction import robot_order
from swarm.neighbour import Neighbour
from swarm.policies import GO, Decision, Entry, Observation, Param
from swarm.policies.geometry import KEEP_OUT_M

HORIZON_S = 4.0
LOOK_M = 1.0


def _crossing(p1: tuple[float, float], v1: tuple[float, float], p2: tuple[float, float],
              v2: tuple[float, float]) -> tuple[float, float] | None:
    """Times (t1, t2) at which the two rays p + v t meet, or None if parallel."""
    det = v1[0] * (-v2[1]) - v1[1] * (-v2[0])
    if abs(det) < 1e-9:
        return None
    dx, dy = p2[0] - p1[0], p2[1] - p1[1]
    t1 = (dx * (-v2[1]) - dy * (-v2[0])) / det
    t2 = (v1[0] * dy - v1[1] * dx) / det
    return t1, t2


class TimeToCollision:
    name = "ttc"
    reach_m = LOOK_M

    def __init__(self, horizon_s: float = HORIZON_S) -> None:
        self.horizon_s = horizon_s

    def reset(self, *, seed: int | None = None) -> None:
        pass

    def _neighbour_velocity(self, n: Neighbour) -> tuple[float, float]:
        if not n.active or n.wp is None:
            return 0.0, 0.0
        dx, dy = n.wp[0] - n.x_m, n.wp[1] - n.y_m
        d = math.hypot(dx, dy)
        return (0.0, 0.0) if d < 1e-9 else (TOP_SPEED_MPS * dx / d, TOP_SPEED_MPS * dy / d)

    def _i_yield(self, obs: Observation, n: Neighbour, vi: tuple[float, float],
                 vj: tuple[float, float]) -> bool | None:
        """True: I pause; False: I go (around it); None: no conflict."""
        p = (n.x_m - obs.x_m, n.y_m - obs.y_m)
        v = (vj[0] - vi[0], vj[1] - vi[1])
        if p[0] * v[0] + p[1] * v[1] >= 0 and math.hypot(*p) >= KEEP_OUT_M:
            return None  # not closing in
        near = closest_approach(p[0], p[1], v[0], v[1], self.horizon_s)
        if near.d_m >= KEEP_OUT_M or near.t_s >= self.horizon_s:
            return None
        if vj == (0.0, 0.0):
            return True
        lower = robot_order(obs.robot) < robot_order(n.robot)
        times = _crossing((obs.x_m, obs.y_m), vi, (n.x_m, n.y_m), vj)
        if times is not None and times[0] >= 0 and times[1] >= 0:
            if abs(times[0] - times[1]) > 0.25:
                return times[0] > times[1]
            return not lower
        ahead = p[0] * vi[0] + p[1] * vi[1] > 0  # the other is in front of me
        same_way = vi[0] * vj[0] + vi[1] * vj[1] > 0
        if same_way:
            return ahead
        return not lower

    def decide(self, obs: Observation) -> Decision:
        if obs.waypoint is None:
            return GO
        vi = obs.intended_velocity(TOP_SPEED_MPS)
        avoid = []
        for n in obs.others.values():
            if obs.range_to(n) > LOOK_M or n.mode in ("done", "lost"):
                continue
            verdict = self._i_yield(obs, n, vi, self._neighbour_velocity(n))
            if verdict is True:
                return Decision(False, "policy")
            if verdict is False and obs.range_to(n) < 2 * KEEP_OUT_M:
                avoid.append((n.x_m, n.y_m))
        return Decision(True, avoid=tuple(avoid))


def factory(_argument: str, *, horizon_s: float = HORIZON_S) -> TimeToCollision:
    return TimeToCollision(horizon_s)


POLICY = Entry("ttc", factory, key="t",
               help="pause the robot that would reach a predicted closest approach second",
               params={"horizon_s": Param(HORIZON_S, "s", 0.5, 30.0)})
