"""``clickswarm operator --scripted PERSONA``: a persona playing on the bus.

The lockstep contract: the world publishes Tick k only after every agent
published RobotState k-1 and every operator it waits for (``clickswarm world
--wait-for operator:ID``) published OperatorStatus k-1. So on Tick k this
process decides from the latest poses and states (seq k-1), publishes its
Commands (``t_s`` of tick k, ``view_t_s`` of the states it used), then
OperatorStatus(seq=k). In realtime mode the same code runs and nobody waits.
It ends on Event ``game_end``, SIGINT or SIGTERM.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Sequence

from swarm import bus
from swarm.messages import DropCounter, Event, OperatorStatus, Pose, RobotState, Tick, encode
from swarm_operator.personas import ScriptedPlayer, get_persona

log = logging.getLogger(__name__)

MAX_STATE_WAIT_S = 2.0  # lockstep: how long a tick waits for a late state k-1 (wall time)


def operator_id(persona: str) -> str:
    """The default bus id of a persona: ``scripted-NAME`` (``--wait-for operator:ID``)."""
    return f"scripted-{get_persona(persona).name}"


class _Game:
    """What the operator has seen of the game, updated from the inbox."""

    def __init__(self, keys: bus.Keys, drops: DropCounter) -> None:
        self.keys, self.drops = keys, drops
        self.poses: dict[str, Pose] = {}
        self.states: dict[str, RobotState] = {}
        self.expected: set[str] = set()  # from the agents' liveliness tokens
        self.over = False
        self.deciding: Tick | None = None  # lockstep: the tick whose k-1 states we wait for
        self.later: list[Pose | RobotState] = []

    def absorb(self, kind: str, key: str, payload: bytes) -> Tick | None:
        """Take one sample; return it if it is a Tick."""
        parts = self.keys.relative(key).split("/")
        if kind.startswith("liveliness"):  # alive/agent/<id>: the robots a tick waits for
            if kind.endswith("delete"):
                self.expected.discard(parts[-1])
            else:
                self.expected.add(parts[-1])
            return None
        if parts == ["clock"]:
            return self.drops.decode(Tick, key, payload)
        if parts == ["event"]:
            event = self.drops.decode(Event, key, payload)
            if event is not None and event.kind == "game_end":
                self.over = True
            elif event is not None and event.kind == "robot_lost":
                self.expected.difference_update(event.robots)
            return None
        if len(parts) == 3 and parts[0] == "robot" and parts[2] in ("pose", "state"):
            cls: type[Pose] | type[RobotState] = Pose if parts[2] == "pose" else RobotState
            msg = self.drops.decode(cls, key, payload)
            if msg is None or msg.robot != parts[1]:
                if msg is not None:
                    self.drops.drop(key, f"robot {msg.robot!r} on the key of {parts[1]!r}")
                return None
            if self.deciding is not None and msg.seq >= self.deciding.seq:
                self.later.append(msg)  # of the tick being decided: not seen yet
            else:
                self._take(msg)
        return None

    def _take(self, msg: Pose | RobotState) -> None:
        if isinstance(msg, Pose):
            self.poses[msg.robot] = msg
        else:
            self.states[msg.robot] = msg
            if msg.steering_pose is not None:
                self.poses[msg.robot] = msg.steering_pose
            if msg.mode == "lost":
                self.expected.discard(msg.robot)
            else:
                self.expected.add(msg.robot)

    def decided(self) -> None:
        """The tick's decision is made: take what came in for it meanwhile."""
        self.deciding = None
        for msg in self.later:
            self._take(msg)
        self.later.clear()

    def ready_for(self, tick: Tick) -> bool:
        """True when every expected robot's state and pose of tick ``seq - 1`` are in.

        A robot that is done is not waited for (its pose no longer changes); the
        state carries the robot's pose (or, tracked, the tracker's came before it)."""
        want = tick.seq - 1
        if want < 0:
            return True
        return all(r in self.states and r in self.poses
                   and (self.states[r].seq >= want or self.states[r].mode == "done")
                   for r in self.expected)


def main(options: bus.BusOptions, persona: str, seed: int = 0, ident: str | None = None,
         robots: Sequence[str] = (), stop: threading.Event | None = None) -> int:
    """Play ``persona`` on the bus until the game ends or ``stop`` is set; ``robots``
    are those whose command publishers are declared up front (others at first use)."""
    player = ScriptedPlayer(get_persona(persona), seed)
    ident = ident or operator_id(persona)
    stop = bus.stop_on_signals(stop)
    keys = bus.Keys(options.session)
    drops = DropCounter(f"operator {ident}")
    game = _Game(keys, drops)
    with bus.open_session(options) as session:
        inbox = bus.Inbox(session)
        for key in (keys.clock, keys.event, keys.robot("*", "pose"), keys.robot("*", "state")):
            inbox.subscribe(key)
        inbox.subscribe(keys.alive("agent"), kind="liveliness")
        status_key = keys(f"operator/{ident}/status")
        # declared up front: a declaration mid-game can stall the router (see bus.Publishers)
        pubs = bus.Publishers(session, [status_key, *(keys.robot(r, "cmd") for r in robots)])
        token = session.liveliness().declare_token(keys.alive("operator", ident))
        log.info("operator %s (%s, seed %d) on the bus", ident, player.issued_by, seed)
        ticks: collections.deque[Tick] = collections.deque()
        while not stop.is_set() and not game.over:
            if not ticks:
                item = inbox.get(timeout=0.2)
                if item is None:
                    continue
                tick = game.absorb(*item)
                if tick is None:
                    continue
                ticks.append(tick)
            tick = ticks.popleft()
            if tick.mode == "lockstep":
                game.deciding = tick
                _wait_for_states(game, inbox, tick, ticks, stop)
            for cmd in player.step(tick.t_s, game.poses, game.states):
                pubs.put(keys.robot(cmd.robot, "cmd"), encode(cmd))
                log.debug("%s: %s %s at t=%.2f s", ident, cmd.op, cmd.robot, cmd.t_s)
            game.decided()
            pubs.put(status_key, encode(OperatorStatus(operator=ident, seq=tick.seq,
                                                       t_s=tick.t_s, commands=player.sent,
                                                       dropped=drops.total)))
        token.undeclare()
    log.info("operator %s: %d commands, %d malformed messages dropped", ident, player.sent,
             drops.total)
    return 0


def _wait_for_states(game: _Game, inbox: bus.Inbox, tick: Tick,
                     ticks: collections.deque[Tick], stop: threading.Event) -> None:
    """Lockstep: take samples until the states of tick ``seq - 1`` are all in (bounded)."""
    deadline = time.monotonic() + MAX_STATE_WAIT_S
    while not game.ready_for(tick) and not stop.is_set():
        left = deadline - time.monotonic()
        if left <= 0:
            missing = sorted(r for r in game.expected if r not in game.states
                             or game.states[r].seq < tick.seq - 1)
            log.warning("tick %d: no state %d from %s; deciding without", tick.seq,
                        tick.seq - 1, ", ".join(missing))
            return
        item = inbox.get(timeout=min(left, 0.1))
        if item is not None:
            later = game.absorb(*item)
            if later is not None:
                ticks.append(later)
