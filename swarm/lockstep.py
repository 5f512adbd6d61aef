"""The lockstep clock of the world: a barrier and a lookahead window.

Barrier (the lockstep protocol of :mod:`swarm.agent`): tick k goes out only after
every live robot has reported tick k - 1, and every process the world waits for
(``--wait-for``: the tracker, scripted operators, while they are up) has too; the
recorder may lag ``RECORDER_SLACK_S`` of sim time behind. So a game runs as fast as
its processes allow and is the same game for a seed.

Lookahead window (:func:`window`): the world sends several ticks at once (one
``RobotTick`` with ``steps``) when no robot could hear anything new before the last
of them: the conservative synchronisation of parallel discrete-event simulation,
where a process may run ahead as far as its lookahead guarantees no message can
reach it (Chandy and Misra, "Distributed simulation: a case study in design and
verification of distributed programs", IEEE TSE 5(5), 1979; Fujimoto, "Parallel
discrete event simulation", CACM 33(10), 1990). Here the lookahead is the time two
robots take to come within reach of each other, both driving straight at each other
at top speed, or a robot to reach its last point (it would then be parked: one more
robot for the others to plan around).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Protocol

import numpy as np

from swarm.arena import REACHED_M, TOP_SPEED_MPS
from swarm.messages import RobotState, Tick
from swarm.relay import RELAY_MARGIN_M, pair_distances

BARRIER_TIMEOUT_S = 5.0  # a robot that does not report a tick in this long is lost
RECORDER_SLACK_S = 0.9  # never more than this sim time ahead of the recorder
# at most this many ticks go out at once to robots that cannot meet before their end
# (window); 1 steps the game one tick at a time
LOOKAHEAD_TICKS = 10


class Member(Protocol):
    """What the barrier and the window read of a robot (the world's record of it)."""

    @property
    def alive(self) -> bool: ...
    @property
    def lost(self) -> bool: ...
    @property
    def joined_at(self) -> int: ...  # the tick it (re)joined at
    @property
    def state(self) -> RobotState | None: ...  # its latest report
    @property
    def commands(self) -> Sequence[object]: ...  # to relay with its next tick
    @property
    def assigned(self) -> list[str]: ...


def answered(robot: Member, seq: int) -> bool:
    """The robot's part of tick ``seq`` is done: reported, lost, or joined since."""
    return robot.lost or robot.joined_at >= seq or (
        robot.state is not None and robot.state.seq >= seq)


class Barrier:
    """Who has reported which tick: the robots (their states) and the other processes
    the world waits for (their status messages, ``ack``), of which those ``up``."""

    def __init__(self, robots: Mapping[str, Member], wait_for: Sequence[str],
                 dt_s: float) -> None:
        self.robots = robots
        self.wait_for = wait_for
        self.slack = int(RECORDER_SLACK_S / dt_s)  # ticks ahead of the recorder's report
        self.acks: dict[str, int] = {}  # "tracker" / "recorder" / "operator:ID" -> last seq
        self.up: set[str] = set()  # the processes of those roles alive (liveliness)

    def ack(self, name: str, seq: int) -> None:
        self.acks[name] = seq

    def absent(self) -> list[str]:
        """The processes waited for that are not up."""
        return [w for w in self.wait_for if w not in self.up]

    def reported(self, seq: int) -> bool:
        """Every robot answered tick ``seq``, every process waited for (and up)
        reported it, the recorder within its slack."""
        return all(answered(r, seq) for r in self.robots.values()) and all(
            self.acks.get(w, -1) >= seq - (self.slack if w == "recorder" else 0)
            for w in self.wait_for if w in self.up)

    def unanswered(self, seq: int) -> list[str]:
        return [name for name, r in self.robots.items() if not answered(r, seq)]

    def clock_on(self, later: list[Tick], last: int, send: Callable[[Tick], None]) -> bool:
        """In a window: ``send`` each later tick of the clock once the one before is
        reported (so the recorder's report of a tick means what it says), taking it
        from ``later``; True once the last is."""
        while later and self.reported(later[0].seq - 1):
            send(later.pop(0))
        return not later and self.reported(last)

    def recorder_ticks(self, seq: int) -> int | None:
        """How many ticks from ``seq`` on the world may send before it is more than the
        slack ahead of what the recorder reported on disk; None: it does not wait for
        a recorder (or none is up)."""
        if "recorder" not in self.wait_for or "recorder" not in self.up:
            return None
        return self.acks.get("recorder", -1) + self.slack - seq + 1


def window(robots: Sequence[Member], seq: int, most: int, dt_s: float) -> int:
    """How many ticks from ``seq`` (at most ``most``) every robot can step at once,
    because none of them would hear anything in between: no robot within another's
    reach (plus ``RELAY_MARGIN_M``) before the last of them, even both driving
    straight at each other at top speed; none can become parked (done: it would be
    one more robot to plan around). What each would have heard tick by tick is then
    only the parked robots, which stand still: the game is the one it steps tick by
    tick (``--lookahead 1``), faster. 1 when a robot cannot step ahead
    (:func:`_stepping`)."""
    states = _stepping(robots, seq)
    if states is None:
        return 1
    step_m = TOP_SPEED_MPS * dt_s
    for robot, state in states:
        park = _ticks_to_park(robot, state, step_m)
        if park is not None:
            most = min(most, park)
    if len(states) > 1 and most > 1:
        most = min(most, _ticks_to_reach([state for _, state in states], step_m))
    return max(1, most)


def _stepping(robots: Sequence[Member], seq: int) -> list[tuple[Member, RobotState]] | None:
    """Each robot with its report of the tick before ``seq``; None when one cannot step
    ahead: lost or not up, late, with commands to hear, without a pose or a known
    reach, or tracked (the tracker's poses of it come tick by tick)."""
    states = []
    for robot in robots:
        st = robot.state
        if robot.lost or not robot.alive or st is None or st.seq != seq - 1 \
                or robot.commands or st.pose is None or st.reach_m is None or st.tracked:
            return None
        states.append((robot, st))
    return states


def _ticks_to_park(robot: Member, state: RobotState, step_m: float) -> int | None:
    """Ticks the robot surely steps before it is at its last point (parked from then
    on); None when there is no such bound: more than one point to go, or none left."""
    todo = [p for p in robot.assigned if p not in state.visited]
    if todo != [state.goal]:
        return None
    if not state.goal:
        return 1  # its last point is still to take up
    return int((state.remaining_m - REACHED_M) / step_m)


def _ticks_to_reach(states: list[RobotState], step_m: float) -> int:
    """Ticks before two robots could come within reach of each other (two parked
    robots have nothing to hear from each other)."""
    reach = np.array([st.reach_m or 0.0 for st in states]) + RELAY_MARGIN_M
    done = np.array([st.mode == "done" for st in states])
    gap = pair_distances([st.pose for st in states]) \
        - np.maximum(reach[:, None], reach[None, :])
    gap[done[:, None] & done[None, :]] = np.inf
    np.fill_diagonal(gap, np.inf)
    # tick k + n hears the states of k + n - 1: closer by 2 steps a tick since k - 1
    return int(gap.min() / (2 * step_m)) + 1 if gap.min() > 0 else 1
