"""``clickswarm agent --id rN``: one robot, one process.

Each tick the world sends the agent its ``robot/<id>/@tick``: the clock, the states
of the robots it can meet and the right-of-way messages addressed to it
(:class:`swarm.messages.RobotTick`). The agent applies the operator's commands (a
pause holds the robot until a resume; a resume also overrides a pause of its policy
until the policy lets it go by itself), lets its collision-avoidance policy decide go
or pause from those robots, turns
that into a drive command for its next waypoint, steps its drive, and publishes
path (on every replan), right-of-way messages and its state, in that order; the
state carries the robot's pose (its drive's report) and its reach, and closes its
part of the lockstep barrier: one message per robot per tick, and one to it.
Between games it takes part in the auction of interest points. It steers by a
pose estimate (``--pose-source``: the drive's own report, sim truth or a ROS 2
robot's odometry, or the tracker's poses) and never asks which drive it has
(``--drive sim`` or ``ros2:NAMESPACE``, :mod:`swarm.drive`). A ROS 2 robot runs on
wall time, so it plays realtime games; the agent stops it (a zero command) on pause, at
game end and when it exits.

A ROS 2 base takes its commands on ``--cmd-topic`` and reports on ``--odom-topic``
(``cmd_vel`` and ``odom`` in its namespace by default; ``diff_drive_controller/cmd_vel``
and ``diff_drive_controller/odom`` for a ros2_control base), as Twist or TwistStamped
(``--cmd-type``). ``auto`` reads the type from the base's own subscription token on
rmw_zenoh; the bridge wire has none, so there ``auto`` sends Twist and says so: a
TwistStamped base behind zenoh-bridge-ros2dds needs ``--cmd-type twist_stamped``. The
agent waits ``ODOM_WAIT_S`` in all for the type and the odometry, and otherwise exits
(status 2) with one line naming what it looked for.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import threading
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property, lru_cache, partial
from typing import Any

import msgspec
import numpy as np

from swarm import bus, commandline, policies, ros2
from swarm.arena import REACHED_M, GameConfig, load_game
from swarm.auction import Bidder, announced
from swarm.drive import (
    Drive,
    OdomFrame,
    PoseEstimate,
    Ros2Drive,
    SimDrive,
    follow_velocity,
    turn_then_drive,
    wrap,
)
from swarm.messages import (
    Announce,
    Award,
    Command,
    DropCounter,
    Event,
    Message,
    Path,
    PausedBy,
    Point,
    Pose,
    RightOfWay,
    RobotMode,
    RobotState,
    RobotTick,
    Tick,
    encode,
)
from swarm.neighbour import Neighbour
from swarm.options import (
    CONFIG,
    REQUIRED,
    ROBOTS,
    SEED,
    add_arguments,
    from_args,
    opt,
    shared,
)
from swarm.planner import NoPath, lower_bounds, plan
from swarm.policies import Decision, Observation
from swarm.policies.geometry import with_obstacles

log = logging.getLogger(__name__)

STALE_S = 1.0
FAILSAFE_RANGE_M = 0.5
START_NOISE_M = 0.02
START_NOISE_RAD = 0.05
ODOM_WAIT_S = 5.0
KEEPALIVE_S = 0.05  # the main thread wakes at least this often for a real drive's keepalive
IDLE_S = 1.0  # ... and this often for a simulated one (nothing to keep alive; waking every
# 50 ms cost an idle agent about 4 ms of CPU a second, 0.4 of a core for a hundred)
POSE_SOURCES = ("sim", "odom", "tracker")


class _AnnounceHead(msgspec.Struct):
    """What an agent reads of an announce first: a hundred agents hear every round of
    three hundred points, and each is asked to bid in few of them."""

    round: int
    robots: list[str]


_ANNOUNCE_HEAD = msgspec.json.Decoder(_AnnounceHead)


@dataclass
class _Report:
    """What the world relayed of another robot with the latest tick: its state, the pose to
    steer by (None: not known) and whether it is lost. The policy sees it as a
    :class:`Neighbour` (``Agent._neighbours``); the fail-safe, the planner's parked robots
    and the lockstep check read the report itself."""

    pose: Pose | None = None
    state: RobotState | None = None
    lost: bool = False


@dataclass(frozen=True)
class AgentOptions:
    """An agent's flags (:mod:`swarm.options`: the parser and a launcher's argv come from
    these fields)."""

    robot: str = opt(REQUIRED, "robot id, e.g. r1", flag="--id")
    config: str = shared(CONFIG)
    robots: int | None = shared(ROBOTS)
    policy: str = opt("none", "collision-avoidance policy: none, fixed, ttc, orca, "
                      "mined:FILE[@toggle]")
    seed: int = shared(SEED)
    pose_source: str = opt("", "steer by the drive's own report (sim truth; odom: a ROS 2 "
                           "robot's odometry) or by the tracker's poses (default: sim, or odom "
                           "for ros2)", choices=POSE_SOURCES)
    drive: str = opt("sim", "the body: simulated, or the ROS 2 base in NAMESPACE (e.g. "
                     "ros2:/tb1), on its --cmd-topic and --odom-topic",
                     metavar="sim|ros2:NAMESPACE")
    ros2_wire: str = opt("rmw_zenoh", "ROS 2 on zenoh: rmw_zenoh's keys, or "
                         "zenoh-bridge-ros2dds's", choices=ros2.WIRES)
    ros2_domain: int | None = opt(None, "ROS domain id (default: ROS_DOMAIN_ID, else 0)",
                                  metavar="ID")
    odom_origin: str | None = opt(None, "arena pose (m, m, rad) of the robot's odom frame "
                                  "(default: its start place)", metavar="X,Y,YAW")
    cmd_topic: str = opt("cmd_vel", "the base's command topic, relative to its namespace or "
                         "absolute (diff_drive_controller/cmd_vel for ros2_control)",
                         metavar="TOPIC")
    odom_topic: str = opt("odom", "the base's odometry topic, as --cmd-topic "
                          "(diff_drive_controller/odom for ros2_control)", metavar="TOPIC")
    cmd_type: str = opt("auto", "the command type the base takes: Twist (Humble), "
                        "TwistStamped (ros2_control on Jazzy and later), or auto: the type of "
                        "the base's own subscription on the rmw_zenoh wire; the bridge wire "
                        "has no such token, there auto sends Twist (a TwistStamped base: "
                        "twist_stamped)", metavar="|".join(ros2.CMD_TYPES))
    cmd_frame: str = opt("base_link", "the frame_id of a TwistStamped", metavar="FRAME")

    def __post_init__(self) -> None:
        if not self.pose_source:
            object.__setattr__(self, "pose_source", "sim" if self.drive == "sim" else "odom")
        if self.pose_source not in POSE_SOURCES:
            raise ValueError(f"--pose-source {self.pose_source}: expected one of "
                             f"{', '.join(POSE_SOURCES)}")
        if self.drive != "sim" and not self.drive.startswith("ros2:"):
            raise ValueError(f"--drive {self.drive}: expected sim or ros2:NAMESPACE "
                             "(e.g. ros2:/tb1)")
        if self.drive != "sim" and self.pose_source == "sim":
            raise ValueError("--pose-source sim: a ROS 2 robot has no simulated truth; steer "
                             "by odom or tracker")
        if self.odom_origin is not None:
            OdomFrame.parse(self.odom_origin)
        topics = self.base_topics()
        if self.drive != "sim":
            topics.check_distinct(self.ros2_wire_of())

    def base_topics(self) -> ros2.BaseTopics:
        """The topics, command type and frame of a ``ros2:NAMESPACE`` drive (checked)."""
        return ros2.BaseTopics(self.cmd_topic, self.odom_topic, self.cmd_type, self.cmd_frame)

    def ros2_wire_of(self) -> ros2.Wire:
        """The ROS 2 wire of a ``ros2:NAMESPACE`` drive."""
        return ros2.Wire(self.ros2_wire, self.ros2_domain, self.drive.removeprefix("ros2:"))


@dataclass
class Metrics:
    pauses: int = 0
    pause_time_s: float = 0.0
    by: Counter[str] = field(default_factory=Counter)


class Agent:
    """The robot's logic, free of the bus: messages in, messages out (``self.out``)."""

    def __init__(self, options: AgentOptions, game: GameConfig, keys: bus.Keys,
                 drive: Drive | None = None) -> None:
        game.start(options.robot)
        self.id = options.robot
        self.options = options
        self.game = game
        self.keys = keys
        self.drive = drive or sim_drive(options, game)
        here = self.drive.state()
        if here is None:
            raise ValueError(f"agent {self.id}: the drive has not reported where it is")
        self.estimate = PoseEstimate(here.x_m, here.y_m, here.yaw_rad)
        self.tracker_pose: Pose | None = None
        self.policy = policies.make(options.policy)
        self.policy.reset(seed=options.seed)
        self.policy_spec = options.policy
        # the game's points, known before any announce: a tick's ``assigned`` names them,
        # and the announce comes on another subscription (another thread), so a tick
        # that overtook it would leave the robot a tick without its goal, by chance
        self.points: dict[str, Point] = {p.id: announced(p) for p in game.points}
        self.tour: list[str] = []
        self.visited: list[str] = []
        self.goal: str | None = None
        self.waypoints: list[tuple[float, float]] = []
        self.others: dict[str, _Report] = {}  # the robots of the latest tick (RobotTick.others)
        self.lost: set[str] = set()
        self.right_of_way: list[RightOfWay] = []
        self.commands: list[Command] = []
        self.operator_paused = False
        self.released = False  # an operator resume overrides the policy's pause (on_tick)
        self.paused = False
        self.metrics = Metrics()
        self.drops = DropCounter(f"agent {self.id}")
        self.late_inputs = 0
        self.avoid: tuple[tuple[float, float], ...] = ()
        self.parked: frozenset[tuple[float, float]] = frozenset()
        self.t_s = 0.0
        self.out: list[tuple[str, Message]] = []
        self.finished = False

    # ---- inputs -------------------------------------------------------------------------

    def handle(self, tag: str, key: str, payload: bytes) -> None:
        rel = self.keys.relative(key)
        cls = bus.message_type(rel)
        if tag != "data" or cls is None or (cls is Announce and not self._asked(payload)):
            return
        msg = self.drops.decode(cls, rel, payload)
        if msg is None:
            return
        parts = rel.split("/")
        if isinstance(msg, RobotTick) and parts[1] == self.id:
            self._on_robot_tick(msg)
        elif isinstance(msg, Announce):
            self._on_announce(msg)
        elif isinstance(msg, Award) and msg.robot == self.id and msg.point in self.points:
            if msg.point not in self.tour:
                self.tour.append(msg.point)
        elif isinstance(msg, Event) and msg.kind == "game_end":
            self.finished = True

    def _on_robot_tick(self, msg: RobotTick) -> None:
        """Step by what the world sent with this tick: the others as it had them, the
        right of way and commands for this robot, its points, who is lost."""
        tick = msg.tick
        self.lost = set(msg.lost)
        self._keep_only(msg.assigned)
        tracked = {p.robot: p for p in msg.poses if p.source == "tracker"}
        if self.options.pose_source == "tracker" and self.id in tracked:
            self.tracker_pose = tracked[self.id]
        others = {}
        for state in msg.others:
            if state.robot == self.id:
                continue
            pose = tracked.get(state.robot) if self.options.pose_source == "tracker" \
                else state.pose
            others[state.robot] = _Report(pose, state, state.robot in self.lost)
        self.others = others
        self.right_of_way.extend(r for r in msg.rows if r.other == self.id)
        self.commands.extend(msg.commands)
        if tick.mode == "lockstep" and tick.seq > 0:
            self._count_late(tick.seq - 1, sorted(
                r for r, o in others.items() if not o.lost and o.state is not None
                and o.state.seq < tick.seq - 1))
        self.on_tick(tick)
        for n in range(1, msg.steps):  # nothing reaches it meanwhile (World.window)
            self.on_tick(Tick.nth(tick.seq + n, tick.dt_s, tick.mode))

    def _asked(self, announce: bytes) -> bool:
        """Whether the announce is for this robot to read whole: it is asked to bid, or
        it is round 0, which announces every point (a point's place never changes, and
        a later round's are among them). A malformed one is read whole, to be counted."""
        try:
            head = _ANNOUNCE_HEAD.decode(announce)
        except msgspec.DecodeError:
            return True
        return head.round == 0 or self.id in head.robots

    def _on_announce(self, msg: Announce) -> None:
        announced = {p.id: p for p in msg.points}
        self.points.update(announced)
        if self.id not in msg.robots:
            return
        bid = self._bidder.bid(msg.round, self._tour(), announced)
        if bid is not None:
            self.out.append((self.keys.auction(f"bid/{self.id}"), bid))

    def _keep_only(self, assigned: list[str]) -> None:
        """The points the world has for it: once it was lost and back, the others took
        over those it no longer owns (points it visited stay in its tour)."""
        tour = [p for p in self.tour if p in self.visited or p in assigned]
        tour += [p for p in assigned if p not in tour and p in self.points]
        if tour != self.tour:
            self.tour = tour
            if self.goal is not None and self.goal not in tour:
                self.goal, self.waypoints = None, []

    def _tour(self) -> list[tuple[float, float]]:
        """Where the robot is, then its unvisited points in order."""
        here = (round(self.estimate.x_m, 3), round(self.estimate.y_m, 3))
        return [here] + [(self.points[p].x_m, self.points[p].y_m) for p in self.tour
                         if p not in self.visited]

    @cached_property
    def _bidder(self) -> Bidder:
        """Its bids, priced by A* (:meth:`_path_cost`), nearest points first."""
        return Bidder(self.id, self._path_cost,
                      partial(lower_bounds, self.game.arena, self.game.grid))

    @lru_cache(maxsize=4096)  # noqa: B019 - one agent per process, the cache lives with it
    def _path_cost(self, a: tuple[float, float], b: tuple[float, float]) -> float:
        try:
            return plan(self.game.grid, a, b).length_m
        except NoPath:
            return math.inf

    # ---- one tick -----------------------------------------------------------------------

    def on_tick(self, tick: Tick) -> None:
        dt = tick.dt_s if tick.seq > 0 else 0.0
        self.t_s = tick.t_s
        if tick.mode == "lockstep" and not self.drive.simulated:
            raise ValueError(f"agent {self.id}: a ROS 2 robot runs on wall time; play it in a "
                            "realtime game (world --mode realtime)")
        self._apply_commands()
        self._update_goal()
        decision = self._decide(dt)
        # an operator resume releases a robot its policy holds until the policy lets it
        # go by itself: the situation it held the robot for is over
        self.released = self.released and not decision.go
        go = (decision.go or self.released) and not self.operator_paused \
            and self.goal is not None
        failsafe = self.goal is not None and self._failsafe()
        go = go and not failsafe
        if go and decision.avoid and self._rounded(decision.avoid) != self._rounded(self.avoid):
            self.avoid = decision.avoid
            self._replan()
        v = w = 0.0
        if go and decision.velocity is not None:
            v, w = follow_velocity(self.estimate, decision.velocity, dt or 1.0)
        elif go and self.waypoints:
            v, w = turn_then_drive(self.estimate, self.waypoints[0], dt or 1.0)
        if dt > 0:
            self.drive.apply(v, w, dt)
            self._update_estimate(v, w, dt)
        self._advance()
        paused_now = self.goal is not None and not go
        cause: PausedBy = ("operator" if self.operator_paused else "failsafe" if failsafe
                           else decision.reason or "policy") if paused_now else ""
        if paused_now and not self.paused:
            self.metrics.pauses += 1
            self.metrics.by[cause] += 1
        if paused_now:
            self.metrics.pause_time_s += dt
        self.paused = paused_now
        self._publish(tick, cause)

    def _count_late(self, want: int, late: list[str]) -> None:
        """Lockstep: count the live robots the world sent without their state of tick
        ``want`` (it went on without it), since the game then differs from the one the
        seed gives."""
        if late and not self.late_inputs:
            log.warning("agent %s: tick %d came without the state of tick %d of %s; this "
                        "lockstep game is no longer exact", self.id, want + 1, want,
                        ", ".join(late))
        self.late_inputs += len(late)

    def _apply_commands(self) -> None:
        for cmd in self.commands:
            if cmd.op == "pause":
                self.operator_paused, self.released = True, False
            elif cmd.op == "resume":
                self.operator_paused, self.released = False, True
            elif cmd.op == "toggle":
                self.operator_paused = not self.operator_paused
                self.released = not self.operator_paused
            elif cmd.op == "set_policy" and cmd.policy != self.policy_spec:
                try:
                    policy = policies.make(cmd.policy)
                except (ValueError, OSError) as exc:
                    self.drops.drop("cmd", f"set_policy {cmd.policy!r}: {exc}")
                    continue
                policy.reset(seed=self.options.seed)
                old, self.policy, self.policy_spec = self.policy_spec, policy, cmd.policy
                self.out.append((self.keys.event, Event(
                    kind="policy_changed", t_s=self.t_s, robots=[self.id],
                    detail={"from": old, "to": cmd.policy, "issued_by": cmd.issued_by})))
        self.commands.clear()

    def _update_goal(self) -> None:
        parked = frozenset((round(o.pose.x_m, 2), round(o.pose.y_m, 2))
                           for o in self.others.values() if o.pose is not None
                           and (o.lost or (o.state is not None and o.state.mode == "done")))
        if self.goal is None:
            todo = [p for p in self.tour if p not in self.visited]
            if todo:
                self.goal = todo[0]
                self.avoid = ()
                self.parked = parked
                self._replan()
        elif parked != self.parked:
            self.parked = parked
            self._replan()

    def _replan(self) -> None:
        assert self.goal is not None
        goal = self.points[self.goal]
        start = (self.estimate.x_m, self.estimate.y_m)
        obstacles = [c for c in (*self.parked, *self.avoid)
                     if math.hypot(c[0] - goal.x_m, c[1] - goal.y_m) > 0.2]
        try:
            route = plan(with_obstacles(self.game.grid, obstacles), start, (goal.x_m, goal.y_m))
        except NoPath:
            try:
                route = plan(self.game.grid, start, (goal.x_m, goal.y_m))
            except NoPath:
                log.warning("%s: no path to %s", self.id, self.goal)
                return
        self.waypoints = list(route.waypoints)
        self.out.append((self.keys.robot(self.id, "path"), Path(
            robot=self.id, t_s=self.t_s, goal=self.goal,
            waypoints=[(round(x, 4), round(y, 4)) for x, y in self.waypoints])))

    def _neighbours(self) -> dict[str, Neighbour]:
        result = {}
        for robot, o in self.others.items():
            if o.pose is None:
                continue
            s = o.state
            mode = "lost" if o.lost else s.mode if s is not None else "moving"
            wp = (s.wp_x_m, s.wp_y_m) if s is not None and s.goal else None
            result[robot] = Neighbour(robot, o.pose.x_m, o.pose.y_m, o.pose.vx_mps, o.pose.vy_mps,
                                      self.t_s - o.pose.t_s, mode,
                                      s.paused_by if s is not None else "", wp)
        return result

    def _decide(self, dt: float) -> Decision:
        goal = self.points[self.goal] if self.goal else None
        here = self.drive.state()
        obs = Observation(
            robot=self.id, t_s=self.t_s, dt_s=dt, x_m=self.estimate.x_m, y_m=self.estimate.y_m,
            yaw_rad=self.estimate.yaw_rad, vx_mps=here.vx_mps if here else 0.0,
            vy_mps=here.vy_mps if here else 0.0,
            waypoint=self.waypoints[0] if self.waypoints and goal else None,
            goal=(goal.x_m, goal.y_m) if goal else None, remaining_m=self._remaining(),
            others=self._neighbours(), right_of_way=tuple(self.right_of_way),
            grid=self.game.grid, paused=self.paused, arena=self.game.arena)
        self.right_of_way.clear()
        decision = self.policy.decide(obs)
        for msg in decision.send:
            self.out.append((self.keys.robot(self.id, "row"), msg))
        return decision

    def _failsafe(self) -> bool:
        """A nearby robot whose pose has gone stale: stop until it is seen again."""
        for o in self.others.values():
            if o.pose is None or o.lost:
                continue
            near = math.hypot(o.pose.x_m - self.estimate.x_m,
                              o.pose.y_m - self.estimate.y_m) < FAILSAFE_RANGE_M
            if near and self.t_s - o.pose.t_s > STALE_S:
                return True
        return False

    def _update_estimate(self, v: float, w: float, dt: float) -> None:
        here = self.drive.state()
        if self.options.pose_source != "tracker" and here is not None:
            self.estimate = PoseEstimate(here.x_m, here.y_m, here.yaw_rad)
            return
        # the tracker's pose is one tick old (or, unseen, dead reckoning goes on from the
        # estimate): propagate it by this tick's command
        tp = self.tracker_pose
        base = PoseEstimate(tp.x_m, tp.y_m, tp.yaw_rad) \
            if tp is not None and self.t_s - tp.t_s <= STALE_S else self.estimate
        self.estimate = PoseEstimate(base.x_m + v * dt * math.cos(base.yaw_rad),
                                     base.y_m + v * dt * math.sin(base.yaw_rad),
                                     wrap(base.yaw_rad + w * dt))

    def _advance(self) -> None:
        while self.waypoints and math.hypot(self.waypoints[0][0] - self.estimate.x_m,
                                            self.waypoints[0][1] - self.estimate.y_m) < REACHED_M:
            self.waypoints.pop(0)
        if self.goal is not None and not self.waypoints:
            self.visited.append(self.goal)
            self.out.append((self.keys.event, Event(kind="goal_reached", t_s=self.t_s,
                                                    robots=[self.id],
                                                    detail={"point": self.goal})))
            self.goal = None
            self.avoid = ()
            self._update_goal()

    def _remaining(self) -> float:
        if not self.waypoints:
            return 0.0
        pts = [(self.estimate.x_m, self.estimate.y_m), *self.waypoints]
        return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(pts, pts[1:]))

    @staticmethod
    def _rounded(points: tuple[tuple[float, float], ...]) -> set[tuple[float, float]]:
        return {(round(x, 2), round(y, 2)) for x, y in points}

    def _publish(self, tick: Tick, cause: PausedBy) -> None:
        here = self.drive.state()
        pose = None if here is None else Pose(
            robot=self.id, seq=tick.seq, t_s=tick.t_s, x_m=here.x_m, y_m=here.y_m,
            yaw_rad=here.yaw_rad, vx_mps=here.vx_mps, vy_mps=here.vy_mps,
            source="sim" if self.drive.simulated else "odom")
        x, y = self.estimate.x_m, self.estimate.y_m
        wp = self.waypoints[0] if self.waypoints else (x, y)
        mode: RobotMode = ("paused" if self.paused else "moving") if self.goal else \
            ("done" if self.tour else "idle")
        self.out.append((self.keys.robot(self.id, "state"), RobotState(
            robot=self.id, seq=tick.seq, t_s=tick.t_s, mode=mode,
            paused_by=cause, policy=self.policy_spec, goal=self.goal or "",
            remaining_m=round(self._remaining(), 4), wp_x_m=wp[0], wp_y_m=wp[1],
            pauses=self.metrics.pauses, pause_time_s=round(self.metrics.pause_time_s, 6),
            path_length_m=round(self.drive.travelled_m, 6), visited=list(self.visited),
            dropped=self.drops.total + self.drive.dropped, pauses_by=dict(self.metrics.by),
            late_inputs=self.late_inputs, pose=pose,
            tracked=self.options.pose_source == "tracker", reach_m=self.reach_m(tick.mode))))

    def reach_m(self, mode: str) -> float | None:
        """How far from it the robots it must hear can be (None: all of them): its
        policy's reach, and its fail-safe's where a pose can go stale (realtime, or
        steering by the tracker; in lockstep every relayed state is of the tick before)."""
        reach = self.policy.reach_m
        if mode != "lockstep" or self.options.pose_source == "tracker":
            reach = max(reach, FAILSAFE_RANGE_M)
        return None if math.isinf(reach) else reach


def bus_keys(keys: bus.Keys, robot: str) -> tuple[list[str], list[str]]:
    """What an agent publishes and what it subscribes to (also the bare exchange of
    bench/sim_speed.py, which has the game's message pattern without its logic). It
    hears the others, the operators and the tracker through its ``robot/<id>/@tick``
    only; announce and award come on one subscription (``auction/*``: the order of the
    rounds)."""
    publishes = [keys.robot(robot, topic) for topic in ("state", "path", "row")]
    publishes += [keys.auction(f"bid/{robot}"), keys.event]
    subscribes = [keys.relay(robot), keys.auction("*"), keys.event]
    return publishes, subscribes


def sim_drive(options: AgentOptions, game: GameConfig) -> SimDrive:
    """The simulated body at the robot's start place, with the seed's start noise."""
    start = game.start(options.robot)
    rng = np.random.default_rng([options.seed, game.robots.index(start)])
    dx, dy = (float(v) for v in rng.uniform(-START_NOISE_M, START_NOISE_M, 2))
    yaw = wrap(start.yaw_rad + float(rng.uniform(-START_NOISE_RAD, START_NOISE_RAD)))
    return SimDrive(start.x_m + dx, start.y_m + dy, yaw)


@contextmanager
def open_drive(options: AgentOptions, game: GameConfig,
               session: Any) -> Iterator[tuple[Drive, str]]:
    """The agent's body and what it is, for the log: ``sim``, or the ROS 2 base at
    ``ros2:NAMESPACE`` (:func:`wait_for_base`; the base is stopped when the block ends,
    however it ends)."""
    if options.drive == "sim":
        yield sim_drive(options, game), "sim"
        return
    start = game.start(options.robot)
    origin = OdomFrame.parse(options.odom_origin) if options.odom_origin else \
        OdomFrame(start.x_m, start.y_m, start.yaw_rad)
    wire = options.ros2_wire_of()
    deadline = time.monotonic() + ODOM_WAIT_S
    drive, node, cmd = ros2.connect_base(session, wire, f"clickswarm_agent_{options.robot}",
                                         origin, options.base_topics())
    try:
        wait_for_base(options, wire, drive, cmd, deadline)
        yield drive, f"ros2:{wire.namespace} ({cmd.msgtype.rsplit('/', 1)[1]} on {cmd.name})"
    finally:
        drive.stop()
        time.sleep(0.05)  # the zero command leaves before the node's tokens go
        node.close()


def wait_for_base(options: AgentOptions, wire: ros2.Wire, drive: Ros2Drive,
                  cmd: ros2.CommandTopic, deadline: float) -> None:
    """Until ``deadline``: the type the base takes on its command topic (at once when
    ``--cmd-type`` gave it), then its first odometry. A base that is not up at all is
    named by its odometry; errors are OSError or ValueError (one line, exit status 2)."""
    try:
        typed = cmd.resolve(max(0.0, deadline - time.monotonic()))
    except ros2.CommandTypeError as exc:
        raise ros2.CommandTypeError(f"agent {options.robot}: {exc}") from None
    odom = wire.topic(options.odom_topic)
    if not drive.wait_ready(max(0.0, deadline - time.monotonic())):
        raise TimeoutError(  # an OSError: the CLI's one line and exit status 2
            f"agent {options.robot}: no {ros2.ODOMETRY} on {odom} within {ODOM_WAIT_S:.0f} s "
            f"(zenoh key {wire.data_key(options.odom_topic, ros2.ODOMETRY)}); is the robot "
            f"up, in namespace {wire.namespace}, domain {wire.domain}, wire {wire.kind}, "
            "with its odometry on --odom-topic?")
    if not typed:
        assert cmd.probe is not None
        raise TimeoutError(
            f"agent {options.robot}: no subscription to {cmd.name} within "
            f"{ODOM_WAIT_S:.0f} s (liveliness key {cmd.probe.key}); expected the base to "
            f"subscribe with {ros2.TWIST} or {ros2.TWIST_STAMPED} (its command topic: "
            "--cmd-topic; or say its type with --cmd-type twist|twist_stamped)")


def batch_scheduling() -> None:
    """Run this process (and the threads it starts) as Linux's SCHED_BATCH: a simulated
    robot sharing a host with the world does not preempt it when its tick wakes it, so
    the world sends a hundred robots their ticks in one go instead of being interrupted
    by each robot it has just woken (``bench/hosts100.py``, a hundred agents on two
    cores: no late tick in three runs, against one of 46 in one run of two without).
    A robot's own host keeps the default."""
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except (AttributeError, OSError) as exc:  # not Linux, or not allowed: run as is
        log.debug("SCHED_BATCH not set: %s", exc)


def main(options: AgentOptions, bus_options: bus.BusOptions,
         stop: threading.Event | None = None) -> int:
    game = load_game(options.config, options.robots)
    keys = bus.Keys(bus_options.session)
    stop = bus.stop_on_signals(stop)
    if options.drive == "sim" and threading.current_thread() is threading.main_thread():
        batch_scheduling()
    with bus.open_session(bus_options) as session, \
            open_drive(options, game, session) as (drive, body):
        agent = Agent(options, game, keys, drive)
        publishes, subscribes = bus_keys(keys, agent.id)
        pubs = bus.Publishers(session, publishes)

        def react(kind: str, key: str, payload: bytes) -> None:
            agent.handle(kind, key, payload)
            for out_key, msg in agent.out:
                pubs.put(out_key, encode(msg))
            agent.out.clear()
            if agent.finished:
                stop.set()

        reactor = bus.Reactor(session, react, stop)  # the agent steps in zenoh's callback
        for key in subscribes:
            reactor.subscribe(key)
        token = session.liveliness().declare_token(keys.alive("agent", agent.id))
        log.info("%s up: drive %s, pose %s, policy %s", agent.id, body, options.pose_source,
                 options.policy)
        while not reactor.wait(KEEPALIVE_S if not drive.simulated else IDLE_S):
            with reactor.locked():
                drive.keepalive()
        token.undeclare()
    if agent.drops.total:
        log.warning("agent %s dropped %d malformed messages: %s", agent.id, agent.drops.total,
                    dict(agent.drops.by_key))
    if drive.dropped:
        log.warning("agent %s dropped %d malformed odometry messages", agent.id, drive.dropped)
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "agent", """
            run one robot (simulated or a ROS 2 base) in a game

            One robot, one process: each tick it takes the world's tick, lets its
            collision-avoidance policy decide go or pause, drives toward its next waypoint and
            publishes its state; between games it bids for interest points. It drives a
            simulated body, or a ROS 2 base with --drive ros2:NAMESPACE (realtime games only).
            clickswarm play starts one per robot.""",
        examples=["clickswarm agent --id r1 --config A --policy fixed",
                  "clickswarm agent --id r1 --drive ros2:/tb1 --connect tcp/10.0.0.5:7447"],
        func=lambda a: main(from_args(AgentOptions, a), bus.BusOptions.from_args(a)))
    add_arguments(p, AgentOptions)
    bus.add_bus_arguments(p)
