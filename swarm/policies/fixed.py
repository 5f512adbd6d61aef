"""``fixed``: the paper's fixed-range right-of-way policy (section 5).

"If, whilst moving, two robots detect that they are within a fixed range of
each other, then both robots stop. They exchange messages indicating the
distance that each has remaining to travel [...] The robot with the least path
alteration cost is given right-of-way and resumes its motion. The other robot
waits until the first robot has moved beyond the fixed threshold distance."

Each meeting is a pair. On entering 35 cm (parameter ``range_cm``, the paper's 35 by
default: ``fixed:range_cm=25``) of an active robot, a robot stops and
sends a ``claim`` RightOfWay with its remaining distance and its alteration cost
(footnote 3: the extra distance to go around the other robot). Once both claims
are known, the lower key ``(alteration cost, remaining distance, robot id)``
goes, planning around the other (the alteration), and the other sends
``yield`` and waits until they are 35 cm apart, then sends ``clear``. A robot in
several meetings goes only if it wins all of them; keys are fixed per meeting,
so they order every pair the same way and one robot of any group always goes.
A partner that never answers (a robot with another policy) is yielded to, unless
it stands still for ``STILL_S``, so mixed teams cannot deadlock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarm.auction import robot_order
from swarm.messages import RightOfWay
from swarm.policies import Decision, Entry, Observation, Param
from swarm.policies.geometry import alteration_cost

RANGE_M = 0.35
RANGE_CM = 35.0  # RANGE_M in the spec's unit; 35 / 100 is the double 0.35
HYSTERESIS_M = 0.02  # a meeting ends beyond RANGE_M + this, so pose noise cannot flicker it
REPLY_TIMEOUT_S = 0.5
STILL_S = 3.0


@dataclass
class _Meeting:
    started_s: float
    my_key: tuple[float, float, tuple[str, int, str]]
    their_key: tuple[float, float, tuple[str, int, str]] | None = None
    yielded: bool = False
    still_since_s: float | None = None


class FixedRange:
    name = "fixed"

    def __init__(self, range_m: float = RANGE_M) -> None:
        self.range_m = range_m
        self.reach_m = range_m + HYSTERESIS_M  # a meeting, and its end
        self.meetings: dict[str, _Meeting] = {}

    def reset(self, *, seed: int | None = None) -> None:
        self.meetings.clear()

    def _message(self, obs: Observation, other: str, kind: str, key: tuple) -> RightOfWay:
        return RightOfWay(robot=obs.robot, other=other, kind=kind,  # type: ignore[arg-type]
                          remaining_m=round(key[1], 4),
                          alteration_cost_m=round(min(key[0], 1e6), 4), t_s=obs.t_s)

    def decide(self, obs: Observation) -> Decision:
        send: list[RightOfWay] = []
        if obs.waypoint is None or obs.goal is None:
            for other, meeting in self.meetings.items():
                if meeting.yielded:
                    send.append(self._message(obs, other, "clear", meeting.my_key))
            self.meetings.clear()
            return Decision(True, send=tuple(send))
        near = {r: n for r, n in obs.others.items() if n.active and obs.range_to(n) < (
            self.range_m + HYSTERESIS_M if r in self.meetings else self.range_m)}
        for other in [r for r in self.meetings if r not in near]:
            meeting = self.meetings.pop(other)
            if meeting.yielded:
                send.append(self._message(obs, other, "clear", meeting.my_key))
        claims = {m.robot: m for m in obs.right_of_way if m.kind == "claim"}
        for other, n in near.items():
            if other not in self.meetings:
                cost = alteration_cost(obs.grid, (obs.x_m, obs.y_m), obs.goal, (n.x_m, n.y_m)) \
                    if obs.grid is not None else 0.0
                key = (round(cost, 3), round(obs.remaining_m, 3), robot_order(obs.robot))
                self.meetings[other] = _Meeting(obs.t_s, key)
                send.append(self._message(obs, other, "claim", key))
            meeting = self.meetings[other]
            if other in claims:
                c = claims[other]
                cost = math.inf if c.alteration_cost_m >= 1e6 else c.alteration_cost_m
                meeting.their_key = (round(cost, 3), round(c.remaining_m, 3), robot_order(other))
        go = True
        avoid = []
        for other, meeting in self.meetings.items():
            n = near[other]
            still = math.hypot(n.vx_mps, n.vy_mps) < 1e-3
            meeting.still_since_s = (meeting.still_since_s if still and meeting.still_since_s
                                     is not None else obs.t_s if still else None)
            if meeting.their_key is None:
                stuck = (meeting.still_since_s is not None
                         and obs.t_s - meeting.still_since_s >= STILL_S)
                if obs.t_s - meeting.started_s < REPLY_TIMEOUT_S or not stuck:
                    go = False
                else:
                    avoid.append((n.x_m, n.y_m))
            elif meeting.my_key < meeting.their_key:
                avoid.append((n.x_m, n.y_m))
            else:
                go = False
                if not meeting.yielded:
                    meeting.yielded = True
                    send.append(self._message(obs, other, "yield", meeting.my_key))
        return Decision(go, "right_of_way", tuple(send), tuple(avoid) if go else ())


def factory(_argument: str, *, range_cm: float = RANGE_CM) -> FixedRange:
    return FixedRange(range_cm / 100)


# from bodies touching (12 cm between centres, 2 * ROBOT_RADIUS_M) to 1.5 m
POLICY = Entry("fixed", factory, key="f",
               help="the paper's fixed-range right-of-way policy (35 cm)",
               params={"range_cm": Param(RANGE_CM, "cm", 12.0, 150.0)})
