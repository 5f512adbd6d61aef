"""``clickswarm world``: the clock, the auctioneer and the referee of one game.

Clock: in ``lockstep`` tick k goes out only after every live agent (and every
process named by ``--wait-for``: the tracker, scripted operators) has reported
tick k-1, and robots that cannot meet step several ticks at once
(:mod:`swarm.lockstep`: the barrier and the lookahead window), so a game runs as
fast as the processes allow and is reproducible for a seed; in ``realtime`` it
ticks at wall rate and nobody waits.
Relay: with each tick the world sends every robot its ``robot/<id>/@tick``, the
states of the others it can meet as the world has them (in lockstep: of the tick
before, which it waited for; :mod:`swarm.relay` chooses them) and the right-of-way
messages addressed to it, so an agent hears one message a tick, not the whole team
(:meth:`World.relay`).
Auctioneer: before the first tick, the sequential single-item auction of the
interest points (:class:`swarm.auction.Auctioneer`); a lost robot's unvisited points
are auctioned again. Referee (:mod:`swarm.referee`, the measures of the paper's
sections 4 and 5): collisions from truth poses (centres closer than two radii,
counted once per contact), or, where there is no truth (ROS 2 robots), from the
poses the agents steer by (``--referee pose``; the summary's ``referee`` says which,
and from what source); goal reached, mission complete. At the end it publishes a
``game_end`` Event whose detail is the game summary.

:class:`World` is free of the bus, as :class:`swarm.agent.Agent` is: messages in
(:meth:`World.handle`, through ``inbox``), messages out (``publish``); :func:`main`
is the zenoh loop.
"""

from __future__ import annotations

import argparse
import functools
import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

import msgspec

from swarm import bus, commandline, lockstep
from swarm.arena import GameConfig, InterestPoint, load_game
from swarm.auction import Auctioneer, robot_order
from swarm.lockstep import BARRIER_TIMEOUT_S, LOOKAHEAD_TICKS, RECORDER_SLACK_S, Barrier
from swarm.messages import (
    Announce,
    Award,
    Bid,
    Command,
    DropCounter,
    Event,
    OperatorStatus,
    Pose,
    RecorderStatus,
    RightOfWay,
    RobotState,
    Tick,
    TrackerStatus,
    encode,
    encode_robot_tick,
    poses_of,
)
from swarm.options import (
    CONFIG,
    DT,
    LOOKAHEAD,
    MAX_SIM_TIME,
    MODE,
    ROBOTS,
    SEED,
    SPEED,
    add_arguments,
    check_speed,
    from_args,
    opt,
    shared,
)
from swarm.referee import REFEREE_SOURCES, Referee
from swarm.relay import RELAY_MARGIN_M, audience

# RELAY_MARGIN_M and LOOKAHEAD_TICKS: imported from here by the launcher, tests and benches
__all__ = ["LOOKAHEAD_TICKS", "RELAY_MARGIN_M", "World", "WorldOptions", "add_commands",
           "format_summary", "main"]

log = logging.getLogger(__name__)

STARTUP_TIMEOUT_S = 60.0
# ... and a second more for each process still to join: a hundred agents started at once
# on two cores share them while they load, so none is up before most of them are
JOIN_S_PER_PROCESS = 1.0
FAREWELL_S = 1.0  # after game_end, the world waits this long at most for the team to go


@dataclass(frozen=True)
class WorldOptions:
    """The world's flags (:mod:`swarm.options`: the parser and the launcher's argv for it
    come from these fields)."""

    config: str = shared(CONFIG)
    robots: int | None = shared(ROBOTS)
    mode: str = shared(MODE)
    dt_s: float = shared(DT)
    max_sim_time_s: float = shared(MAX_SIM_TIME)
    seed: int = shared(SEED)
    wait_for: tuple[str, ...] = opt(
        (), "wait for this process to join; in lockstep also wait for the tracker's and "
        "scripted operators' report of each tick, and stay within "
        f"{RECORDER_SLACK_S} sim s of what the recorder has on disk",
        metavar="tracker|operator:ID|recorder")
    summary: str | None = opt(None, "also write the game's summary here, as JSON",
                              metavar="FILE")
    speed: float = shared(SPEED)
    referee: str = opt("truth", "judge collisions from sim truth, or from the poses the "
                       "agents steer by (ROS 2 robots: there is no truth)",
                       choices=REFEREE_SOURCES)
    lookahead: int = shared(LOOKAHEAD)

    def __post_init__(self) -> None:
        if self.referee not in REFEREE_SOURCES:
            raise ValueError(f"--referee {self.referee}: expected one of "
                             f"{', '.join(REFEREE_SOURCES)}")
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(f"--mode {self.mode}: expected lockstep or realtime")
        if not (0.0 < self.dt_s <= 1.0):
            raise ValueError(f"--dt {self.dt_s}: expected 0 < dt <= 1 s")
        check_speed(self.speed)
        if not self.max_sim_time_s > 0:
            raise ValueError(f"--max-sim-time {self.max_sim_time_s}: expected > 0")
        if not 1 <= self.lookahead <= 100:
            raise ValueError(f"--lookahead {self.lookahead}: expected 1 to 100 ticks")
        for w in self.wait_for:
            if w not in ("tracker", "recorder") and not (w.startswith("operator:")
                                                         and len(w) > 9):
                raise ValueError(f"--wait-for {w}: expected tracker, recorder or operator:ID")


@dataclass
class _Robot:
    """What the world knows of a robot."""

    alive: bool = False
    lost: bool = False
    state: RobotState | None = None
    payload: msgspec.Raw = field(default_factory=msgspec.Raw)  # the state, as it came
    tracked: msgspec.Raw | None = None  # the tracker's latest pose of it, as it came
    commands: list[msgspec.Raw] = field(default_factory=list)  # to relay with the next tick
    swapping: bool = False  # a set_policy among them: its reach is not known yet
    assigned: list[str] = field(default_factory=list)
    joined_at: int = -1  # tick at which it (re)joined: not waited for before the next one
    lost_at: int = -1  # tick at which it was last lost (-1: never, even if back since)


class World:
    def __init__(self, options: WorldOptions, game: GameConfig, keys: bus.Keys,
                 publish: Callable[[str, Any], None], inbox: bus.Inbox) -> None:
        self.options = options
        self.game = game
        self.keys = keys
        self.publish = publish
        self.inbox = inbox
        self.robots = {r.id: _Robot() for r in game.robots}
        self.points = {p.id: p for p in game.points}
        self.drops = DropCounter("world")
        self.barrier = Barrier(self.robots, options.wait_for, options.dt_s)
        self.auctioneer = Auctioneer(self._announce, self._award, self.pump, self.live)
        self.referee = Referee(options.referee)
        self.t_s = 0.0
        self.seq = 0
        self.tracker: TrackerStatus | None = None
        self.recorder: RecorderStatus | None = None
        self.operators: dict[str, OperatorStatus] = {}
        self.stop = threading.Event()
        self.orphans: list[InterestPoint] = []  # points of lost robots, still to auction again
        self.late_ticks = 0  # realtime: ticks sent more than half a period after due
        self.max_late_s = 0.0
        self.rows: dict[str, list[msgspec.Raw]] = {}  # right of way, by the robot it is for
        self.over = False  # game_end is out: a robot that goes now leaves, it is not lost

    @property
    def alive_others(self) -> set[str]:
        """The processes of ``--wait-for`` roles (tracker, operator:ID, recorder) up."""
        return self.barrier.up

    # ---- inputs -------------------------------------------------------------------------

    def handle(self, tag: str, key: str, payload: bytes) -> None:
        rel = self.keys.relative(key)
        if tag.startswith("liveliness"):
            self._on_liveliness(tag.endswith("put"), rel.split("/"))
            return
        cls = bus.message_type(rel)
        if cls is None:
            return
        msg = self.drops.decode(cls, rel, payload)
        if msg is not None:
            self._on_message(rel, msg, msgspec.Raw(payload))

    def _on_message(self, rel: str, msg: Any, raw: msgspec.Raw) -> None:
        """A message decoded once, on ``rel``; ``raw``: its payload, to relay verbatim."""
        parts = rel.split("/")
        if isinstance(msg, RobotState) and self._about_robot(parts, msg.robot):
            self._on_state(rel, msg, raw)
        elif isinstance(msg, Pose) and self._about_robot(parts, msg.robot):
            self.referee.keep(rel, msg)
            if msg.source == "tracker":
                self.robots[msg.robot].tracked = raw
        elif isinstance(msg, Command):
            self._on_command(parts, msg, raw)
        elif isinstance(msg, RightOfWay) and parts[1] == msg.robot and msg.other in self.robots:
            self.rows.setdefault(msg.other, []).append(raw)
        elif isinstance(msg, Bid) and parts[2] == msg.robot:
            self.auctioneer.take(msg)
        else:
            self._on_status(parts, msg)

    def _about_robot(self, parts: list[str], robot: str) -> bool:
        """The message is on the key of the robot it is about, a robot of this game."""
        return parts[1] == robot and robot in self.robots

    def _on_state(self, rel: str, msg: RobotState, raw: msgspec.Raw) -> None:
        robot = self.robots[msg.robot]
        robot.state, robot.payload = msg, raw
        if robot.lost and msg.seq > robot.lost_at and not self.over:
            # it answered a tick sent after it was lost: it is back, whatever the
            # liveliness tokens said (their put and delete can cross after a cut link)
            self._rejoin(msg.robot)
        for key, pose in poses_of(rel, msg):
            self.referee.keep(key, pose)

    def _on_command(self, parts: list[str], msg: Command, raw: msgspec.Raw) -> None:
        """An operator's command, relayed with the next tick of its robot (or of all)."""
        if parts[0] == "fleet":
            targets = list(self.robots)
        else:
            targets = [parts[1]] if parts[1] in self.robots else []
        for target in targets:
            self.robots[target].commands.append(raw)
            self.robots[target].swapping |= msg.op == "set_policy"

    def _on_status(self, parts: list[str], msg: Any) -> None:
        """The tracker's, the recorder's or an operator's report of a tick."""
        if isinstance(msg, TrackerStatus):
            self.tracker = msg
            self.barrier.ack("tracker", msg.seq)
        elif isinstance(msg, RecorderStatus):
            self.recorder = msg
            self.barrier.ack("recorder", msg.seq)
        elif isinstance(msg, OperatorStatus) and parts[1] == msg.operator:
            self.operators[msg.operator] = msg
            self.barrier.ack(f"operator:{msg.operator}", msg.seq)

    def _on_liveliness(self, up: bool, parts: list[str]) -> None:
        if len(parts) != 3 or parts[0] != "alive":
            return
        role, ident = parts[1], parts[2]
        if role == "agent" and ident in self.robots:
            robot = self.robots[ident]
            if self.over:
                robot.alive = up and not robot.lost
            elif up and robot.lost:
                self._rejoin(ident)
            elif up:
                robot.alive = True
            elif robot.alive:
                self._lose(ident, "liveliness token gone")
        elif role in ("tracker", "operator", "recorder"):
            name = f"operator:{ident}" if role == "operator" else role
            if up:
                self.alive_others.add(name)
            else:
                self.alive_others.discard(name)

    def pump(self, until: Callable[[], bool], timeout_s: float) -> bool:
        """Handle messages until ``until()`` holds (True) or the timeout passes (False)."""
        deadline = time.monotonic() + timeout_s
        while not until():
            left = deadline - time.monotonic()
            if left <= 0 or self.stop.is_set():
                return until()
            item = self.inbox.get(timeout=min(left, 0.1))
            if item is not None:
                self.handle(*item)
        return True

    # ---- the team -----------------------------------------------------------------------

    def live(self) -> list[str]:
        return sorted((r for r, s in self.robots.items() if s.alive and not s.lost),
                      key=robot_order)

    def _lose(self, robot: str, why: str) -> None:
        state = self.robots[robot]
        if state.lost:
            return
        state.lost, state.alive, state.lost_at = True, False, self.seq
        log.warning("robot %s lost at t=%.1f s (%s)", robot, self.t_s, why)
        self.publish(self.keys.event, Event(kind="robot_lost", t_s=self.t_s, robots=[robot],
                                            detail={"reason": why}))
        todo = [p for p in state.assigned if p not in self.visited()]
        state.assigned = [p for p in state.assigned if p not in todo]
        self.orphans.extend(self.points[p] for p in todo)  # auctioned between ticks

    def _rejoin(self, robot: str) -> None:
        """A lost robot is back (its link returned): it keeps only what it still owns."""
        state = self.robots[robot]
        state.lost, state.alive, state.joined_at = False, True, self.seq
        log.warning("robot %s back at t=%.1f s", robot, self.t_s)
        self.publish(self.keys.event, Event(kind="robot_found", t_s=self.t_s, robots=[robot],
                                            detail={"tour": list(state.assigned)}))

    def visited(self) -> set[str]:
        return {p for r in self.robots.values() if r.state is not None for p in r.state.visited}

    def mission_complete(self) -> bool:
        return set(self.points) <= self.visited()

    # ---- the auction --------------------------------------------------------------------

    def allocate(self) -> None:
        """The interest points shared out before the first tick."""
        self.auctioneer.allocate(self.game.points)

    def _announce(self, announce: Announce) -> None:
        self.publish(self.keys.auction("announce"), announce)

    def _award(self, award: Award) -> None:
        self.publish(self.keys.auction("award"), award)
        self.robots[award.robot].assigned.append(award.point)

    # ---- the clock and the relay --------------------------------------------------------

    def window(self) -> int:
        """Lockstep: how many ticks from this one every robot steps at once, told in one
        ``RobotTick`` (``steps``; :func:`swarm.lockstep.window`). 1 while anybody else
        takes part (an operator, the tracker, a command or right of way on its way, an
        auction to run), and with ``--lookahead 1``."""
        o = self.options
        if o.mode != "lockstep" or o.lookahead == 1 or self.seq == 0 or self.orphans \
                or self.rows or self.alive_others - {"recorder"}:
            return 1
        most = min(o.lookahead, int(round((o.max_sim_time_s - self.t_s) / o.dt_s)) + 1)
        if self.barrier.recorder_ticks(self.seq) is not None:
            # the recorder writes once half its slack went by: a window of that many
            # ticks seldom waits for it (a fixed bound, not what it has on disk now)
            most = min(most, max(1, self.barrier.slack // 2))
        steps = lockstep.window(list(self.robots.values()), self.seq, most, o.dt_s)
        self._recorder_allows(steps)
        return steps

    def _recorder_allows(self, steps: int) -> None:
        """Wait until the recorder has on disk all but the slack of a window of ``steps``
        (at most ``BARRIER_TIMEOUT_S``): no robot steps further ahead of it than the
        world may go one tick at a time. The world waits rather than cut the window
        short: a window's length comes from the game alone, or a recorded game on a busy
        host (its recorder behind) stepped other windows and came out another game."""
        def allowed() -> bool:
            ticks = self.barrier.recorder_ticks(self.seq)  # one tick: the barrier's wait
            return ticks is None or steps == 1 or ticks >= steps

        self.pump(allowed, BARRIER_TIMEOUT_S)

    def relay(self, tick: Tick, steps: int = 1) -> None:
        """Send each robot its tick (:class:`RobotTick`) with the states of the robots
        it can meet (:func:`swarm.relay.audience`), the right-of-way messages and
        commands for it and the tracker's poses, so the robot steps on what the world
        had when it sent the tick, in order, and a lockstep game stays exact."""
        rows, self.rows = self.rows, {}
        lost = [r for r, s in self.robots.items() if s.lost]
        tick_raw = msgspec.Raw(encode(tick))
        hears = audience(list(self.robots.values()))
        for (robot, me), others in zip(self.robots.items(), hears, strict=True):
            commands, me.commands, me.swapping = me.commands, [], False
            self.publish(self.keys.relay(robot), encode_robot_tick(
                tick_raw, [o.payload for o in others], rows.get(robot, []), commands,
                [r.tracked for r in (me, *others) if r.tracked is not None], me.assigned, lost,
                steps))

    # ---- the game -----------------------------------------------------------------------

    def run(self) -> dict[str, Any] | None:
        """Play the game; its summary, or None when stopped before it started."""
        o = self.options
        log.info("waiting for %s", " ".join([*self.robots, *o.wait_for]))
        if not self._team_joined():
            return None
        self.allocate()
        started = time.monotonic()
        complete = False
        while not self.stop.is_set():
            ticks = self._send(started)
            self._wait_for_reports(ticks, started)
            self._judge(ticks)
            if self.orphans:
                orphans, self.orphans = self.orphans, []
                self.auctioneer.auction(orphans)
            complete = self.mission_complete()
            if complete:
                self.publish(self.keys.event, Event(kind="mission_complete", t_s=self.t_s))
            if complete or self.t_s >= o.max_sim_time_s or not self.live():
                break
            self.seq += 1
        summary = self.summary(complete, time.monotonic() - started)
        self.over = True
        self.publish(self.keys.event, Event(kind="game_end", t_s=self.t_s, detail=summary))
        return summary

    def see_off(self, timeout_s: float = FAREWELL_S) -> list[str]:
        """After ``game_end``: handle messages until every robot and every process of
        ``--wait-for`` has gone (each exits on game_end, so its liveliness token going
        says the event reached it), at most ``timeout_s``, so the world's session, the
        game's router in ``play``, closes behind the last of them. Those still up."""
        def still_up() -> list[str]:
            return self.live() + sorted(set(self.options.wait_for) & self.alive_others)

        self.pump(lambda: not still_up(), timeout_s)
        return still_up()

    def _team_joined(self) -> bool:
        """Wait for every robot and every process of ``--wait-for``: True once they are
        up, False when stopped first; a wait of STARTUP_TIMEOUT_S, and JOIN_S_PER_PROCESS
        for each one still missing, in which none more joined raises (a hundred agents
        starting on two cores take longer than that in all, and keep joining)."""
        started_wait = time.monotonic()

        def missing() -> list[str]:
            return [r for r in self.robots if r not in self.live()] + self.barrier.absent()

        waiting_for = len(missing())
        while not self.pump(lambda: not missing(), self._join_wait(waiting_for)):
            if self.stop.is_set():  # stopped, not timed out: no game, nothing to report
                log.info("stopped after %.1f s, before the game started (waiting for %s)",
                         time.monotonic() - started_wait, ", ".join(missing()))
                return False
            if len(missing()) >= waiting_for:
                raise TimeoutError(
                    f"waited {time.monotonic() - started_wait:.0f} s for "
                    f"{', '.join(missing())} to join the game (none joined in the last "
                    f"{self._join_wait(waiting_for):.0f} s)")
            waiting_for = len(missing())
            log.info("still waiting for %d of them", waiting_for)
        return True

    @staticmethod
    def _join_wait(missing: int) -> float:
        return STARTUP_TIMEOUT_S + JOIN_S_PER_PROCESS * missing

    def _send(self, started: float) -> list[Tick]:
        """This step's ticks (a window of them in lockstep): the first goes out on the
        clock and, relayed, to every robot with how many to step."""
        o = self.options
        first = Tick.nth(self.seq, o.dt_s, o.mode)
        self.t_s = first.t_s
        if o.mode == "realtime":
            self._note_lateness(started)
        steps = self.window()
        log.debug("tick %d: window of %d", self.seq, steps)
        ticks = [first] + [Tick.nth(self.seq + n, o.dt_s, o.mode) for n in range(1, steps)]
        self.publish(self.keys.clock, first)
        self.relay(first, steps)
        return ticks

    def _note_lateness(self, started: float) -> None:
        """Realtime: how late this tick goes out, against the wall clock."""
        o = self.options
        late_s = time.monotonic() - (started + self.seq * o.dt_s / o.speed)
        self.max_late_s = max(self.max_late_s, late_s)
        if late_s > 0.5 * o.dt_s / o.speed:
            self.late_ticks += 1
            log.debug("tick %d sent %.0f ms late", self.seq, 1000 * late_s)

    def _wait_for_reports(self, ticks: list[Tick], started: float) -> None:
        """Lockstep: until every robot and process reported the last of ``ticks``, the
        clock going on tick by tick as they do; a robot that does not report in
        ``BARRIER_TIMEOUT_S`` is lost. Realtime: until the next tick is due."""
        o = self.options
        self.referee.open_window(len(ticks))
        if o.mode != "lockstep":
            due = started + (self.seq + 1) * o.dt_s / o.speed
            self.pump(lambda: False, max(0.0, due - time.monotonic()))
            return
        later, last = ticks[1:], ticks[-1].seq  # a window's clock goes on as it is reported
        send = functools.partial(self.publish, self.keys.clock)
        if self.pump(functools.partial(self.barrier.clock_on, later, last, send),
                     BARRIER_TIMEOUT_S):
            return
        for robot in self.barrier.unanswered(last):
            self._lose(robot, f"no state for tick {last} in {BARRIER_TIMEOUT_S:.0f} s")
        for tick in later:
            send(tick)

    def _judge(self, ticks: list[Tick]) -> None:
        """The referee's verdict on each tick, as if the game stepped one at a time."""
        for tick in ticks:
            self.seq, self.t_s = tick.seq, tick.t_s
            for event in self.referee.judge(tick):
                self.publish(self.keys.event, event)
        self.referee.close_window()

    # ---- the summary --------------------------------------------------------------------

    def summary(self, complete: bool, wall_s: float) -> dict[str, Any]:
        summary: dict[str, Any] = {
            "config": self.game.name, "seed": self.options.seed, "mode": self.options.mode,
            "mission_complete": complete, "sim_time_s": round(self.t_s, 3),
            "wall_time_s": round(wall_s, 3),
            "realtime_factor": round(self.t_s / wall_s, 2) if wall_s > 0 else None,
            **self.referee.verdict(),
            "robots": {r: _robot_summary(self.robots[r])
                       for r in sorted(self.robots, key=robot_order)},
            "dropped": {"world": self.drops.total},
        }
        if self.options.mode == "realtime":
            summary["late_ticks"] = self.late_ticks
            summary["max_tick_lateness_s"] = round(self.max_late_s, 4)
        return summary | self._processes_summary()

    def _processes_summary(self) -> dict[str, Any]:
        """What the tracker, the recorder and the operators reported last."""
        summary: dict[str, Any] = {}
        if self.tracker is not None:
            summary["tracker"] = {"frames": self.tracker.frames,
                                  "rms_error_m": self.tracker.rms_error_m,
                                  "dropped": self.tracker.dropped}
        if self.recorder is not None:
            summary["recorder"] = {"messages": self.recorder.messages,
                                   "dropped": self.recorder.dropped}
        for name, status in sorted(self.operators.items()):
            summary.setdefault("operators", {})[name] = {"commands": status.commands,
                                                         "dropped": status.dropped}
        return summary


def _robot_summary(robot: _Robot) -> dict[str, Any]:
    """A robot's row of the summary, from its last state (zeros if it sent none)."""
    s = robot.state
    if s is None:
        return {"policy": "", "visited": [], "pauses": 0, "pause_time_s": 0.0,
                "average_pause_s": 0.0, "pauses_by": {}, "path_length_m": 0.0,
                "lost": robot.lost_at >= 0, "dropped": 0, "late_inputs": 0}
    return {
        "policy": s.policy,
        "visited": list(s.visited),
        "pauses": s.pauses,
        "pause_time_s": round(s.pause_time_s, 3),
        "average_pause_s": round(s.pause_time_s / s.pauses, 3) if s.pauses else 0.0,
        "pauses_by": dict(sorted(s.pauses_by.items())),
        "path_length_m": round(s.path_length_m, 3),
        "lost": robot.lost_at >= 0,  # at some time: a robot back since is no clean game
        "dropped": s.dropped,
        "late_inputs": s.late_inputs,
    }


def format_summary(s: dict[str, Any]) -> str:
    """The summary as a person reads it: a line of the game, a row per robot."""
    closest = s["min_pair_distance_m"]
    lines = [f"game {s['config']} seed {s['seed']} ({s['mode']}): mission "
             f"{'complete' if s['mission_complete'] else 'NOT complete'} in {s['sim_time_s']} "
             f"sim s, {s['wall_time_s']} wall s (x{s['realtime_factor']}); collisions "
             f"{s['collisions']}; closest pair "
             + ("- (one robot)" if closest is None else f"{closest} m"),
             f"{'robot':6} {'pid':>7} {'policy':14} {'visited':24} {'pauses':>6} "
             f"{'paused s':>8} {'path m':>7}"]
    for r, v in s["robots"].items():
        lines.append(f"{r:6} {v.get('pid', ''):>7} {v['policy']:14} "
                     f"{','.join(v['visited']) or '-':24} {v['pauses']:>6} "
                     f"{v['pause_time_s']:>8.1f} {v['path_length_m']:>7.2f}")
    return "\n".join(lines)


def main(options: WorldOptions, bus_options: bus.BusOptions,
         stop: threading.Event | None = None) -> int:
    game = load_game(options.config, options.robots)
    keys = bus.Keys(bus_options.session)
    # --listen: the world is the game's router too (``clickswarm play`` runs it so)
    mode = "router" if bus_options.listen else "client"
    with bus.open_session(bus_options, mode) as session:
        inbox = bus.Inbox(session)
        pubs = bus.Publishers(session, [keys.clock, keys.event, keys.auction("announce"),
                                        keys.auction("award"),
                                        *(keys.relay(r.id) for r in game.robots)])
        world = World(options, game, keys, lambda k, m: pubs.put(
            k, m if isinstance(m, bytes) else encode(m)), inbox)
        world.stop = bus.stop_on_signals(stop)
        for key in (keys.robot("*", "state"), keys.robot("*", "row"), keys.robot("*", "pose"),
                    keys.robot("*", "cmd"), keys.fleet_cmd, keys.auction("bid/*"),
                    keys("tracker/status"), keys("recorder/status"), keys("operator/*/status")):
            inbox.subscribe(key)
        inbox.subscribe(keys("alive/**"), kind="liveliness")
        token = session.liveliness().declare_token(keys.alive("world", "world"))
        summary = world.run()
        if summary is not None:
            print(format_summary(summary), flush=True)
            if options.summary:
                FilePath(options.summary).write_text(json.dumps(summary) + "\n")
            if left := world.see_off():
                log.info("closing with %s still up %.0f s after game_end", ", ".join(left),
                         FAREWELL_S)
        token.undeclare()
    if summary is None:
        return 130  # stopped by a signal before the game started
    if world.drops.total:
        log.warning("world dropped %d malformed messages: %s", world.drops.total,
                    dict(world.drops.by_key))
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "world", """
            run the clock, auctioneer and referee of a game

            The game's clock (lockstep: tick k goes out once every agent reported tick k-1;
            realtime: at wall rate), the auction of the interest points and the referee
            (collisions, points visited, mission complete); it prints the summary when the game
            ends. clickswarm play starts one; start it by hand to run a game's processes
            yourself.""",
        examples=["clickswarm world --config A --listen tcp/127.0.0.1:7447",
                  "clickswarm world --config intersect --mode realtime --speed 2"],
        func=lambda a: main(from_args(WorldOptions, a), bus.BusOptions.from_args(a)))
    add_arguments(p, WorldOptions)
    bus.add_bus_arguments(p)
