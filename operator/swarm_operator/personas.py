"""Scripted operators: models of the paper's human players (section 3.1, Table 4).

A persona watches the team from above, as a person at the console does, and
pauses a robot when two robots are about to collide, then resumes it when the
danger has passed. Like a person it

- perceives with noise (Gaussian error on positions and velocities, drawn from
  a seeded ``numpy.random.Generator``, so a game is reproducible for a seed);
- reacts late: an action decided from what it saw at world time ``t`` is sent
  at ``t + reaction_s``;
- attends to one robot at a time: while a decided action waits for its
  reaction time, it decides nothing else.

Danger is judged by the closest approach of two robots moving at constant
velocity within a horizon (the same test a person does by eye,
:func:`swarm.approach.closest_approach`), each robot perceived as a
:class:`swarm.neighbour.Neighbour` (its velocity the motion the persona sees,
its mode ``paused`` once the persona has paused it). The personas differ in what
velocity they see:

- ``ranger`` (player #1): range and closing velocity; it watches only pairs
  within arm's reach (``watch_m``) and extrapolates the measured velocities.
- ``header`` (player #2, whose tree split on ``headingY``): the heading to each
  robot's next waypoint (``wp_x_m, wp_y_m`` in RobotState) at top speed, with a
  longer horizon and no range gate.

Corrections (``clickswarm learn``, DAgger). When the robots run a policy, the persona
corrects it as it watches: a robot the policy lets go that it would pause, it pauses;
a robot the policy holds (``RobotState.paused_by == "policy"``) that it would let go
(its own resume test: the danger it sees is past), it releases with a resume, which
overrides the policy (:mod:`swarm.agent`). Each command says what the policy had
decided in the view the persona clicked from (``Command.policy_said``) and whether it
went against it (``Command.intervention``): against that decision and the policy's decision
when the command goes out, a reaction time later (a pause of a robot the policy has held
meanwhile, from the same view, corrects nothing); under ``none`` every pause is one.

Everything here is pure: :meth:`ScriptedPlayer.step` takes what a tick shows
and returns the Commands to send, so it is tested without a bus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from swarm.approach import Approach, closest_approach
from swarm.arena import ROBOT_RADIUS_M, TOP_SPEED_MPS
from swarm.messages import Command, Pose, RobotState
from swarm.neighbour import Neighbour

OPENING_GAP_M = 2 * ROBOT_RADIUS_M + 0.03  # a robot moving away from this close may go


@dataclass(frozen=True)
class Persona:
    name: str
    description: str
    motion: Literal["velocity", "heading"]
    reaction_s: float
    position_noise_m: float
    velocity_noise_mps: float
    horizon_s: float
    danger_m: float  # pause when the predicted closest approach is below this
    clear_m: float  # resume when the predicted closest approach is above this
    watch_m: float = math.inf  # only pairs closer than this are watched
    patience_s: float = 30.0  # a deadlock of its own pauses is broken after this

    def __post_init__(self) -> None:
        if not (0.0 <= self.reaction_s and 0.0 < self.danger_m < self.clear_m
                and self.horizon_s > 0.0):
            raise ValueError(f"persona {self.name}: expected reaction_s >= 0, horizon_s > 0 "
                             f"and 0 < danger_m < clear_m")


PERSONAS: dict[str, Persona] = {
    p.name: p for p in (
        Persona("ranger", "watches range and closing velocity of nearby pairs (player #1)",
                motion="velocity", reaction_s=0.4, position_noise_m=0.01,
                velocity_noise_mps=0.01, horizon_s=3.0, danger_m=0.18, clear_m=0.24,
                watch_m=0.7),
        Persona("header", "watches each robot's heading to its next waypoint (player #2)",
                motion="heading", reaction_s=0.6, position_noise_m=0.015,
                velocity_noise_mps=0.0, horizon_s=4.5, danger_m=0.19, clear_m=0.25),
    )
}


def get_persona(name: str) -> Persona:
    """A persona by name; ``scripted:NAME`` is accepted too."""
    bare = name.removeprefix("scripted:")
    if bare not in PERSONAS:
        raise ValueError(f"persona {name!r}: expected one of "
                         + ", ".join(f"scripted:{n}" for n in PERSONAS))
    return PERSONAS[bare]


def stopped(seen: Neighbour) -> bool:
    """Not moving, as the persona sees it: paused (by anyone, or by it), idle, done, lost."""
    return seen.mode != "moving"


def intended(seen: Neighbour) -> tuple[float, float]:
    """Its motion if it were (or stays) free to go: to its next waypoint at top speed, none
    once it is done, lost or idle."""
    if seen.mode in ("done", "lost", "idle"):
        return 0.0, 0.0
    return _heading(seen.x_m, seen.y_m, seen.wp)


def approach(a: Neighbour, b: Neighbour, horizon_s: float, *, a_goes: bool | None = None,
             b_goes: bool | None = None) -> Approach:
    """The closest approach of a and b within the horizon at constant velocity.

    ``a_goes=True`` uses a's intended motion, ``False`` holds it still, ``None`` its
    motion now."""
    def vel(s: Neighbour, goes: bool | None) -> tuple[float, float]:
        if goes is None:
            return s.vx_mps, s.vy_mps
        return intended(s) if goes else (0.0, 0.0)

    (avx, avy), (bvx, bvy) = vel(a, a_goes), vel(b, b_goes)
    return closest_approach(a.x_m - b.x_m, a.y_m - b.y_m, avx - bvx, avy - bvy, horizon_s)


HELD_BY_POLICY = ("policy", "right_of_way")  # paused_by of a robot its policy holds


@dataclass
class _Pending:
    due_t_s: float
    view_t_s: float
    op: Literal["pause", "resume"]
    robot: str
    policy_said: Literal["", "go", "pause"] = ""


@dataclass
class ScriptedPlayer:
    """A persona playing one game: feed it each tick, send what it returns."""

    persona: Persona
    seed: int = 0
    issued_by: str = ""
    rng: np.random.Generator = field(init=False, repr=False)
    paused: dict[str, float] = field(default_factory=dict)  # robot -> t_s we paused it
    held: dict[str, float] = field(default_factory=dict)  # robot -> t_s its policy held it
    released: dict[str, float] = field(default_factory=dict)  # robot -> t_s we released it
    pending: _Pending | None = None
    sent: int = 0
    interventions: int = 0

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.issued_by = self.issued_by or f"scripted:{self.persona.name}"

    def perceive(self, poses: dict[str, Pose],
                 states: dict[str, RobotState]) -> list[Neighbour]:
        p = self.persona
        seen = []
        for rid in sorted(poses):
            pose, state = poses[rid], states.get(rid)
            ex, ey = self.rng.normal(0.0, p.position_noise_m, 2)
            evx, evy = self.rng.normal(0.0, p.velocity_noise_mps, 2)
            x, y = pose.x_m + ex, pose.y_m + ey
            mode = state.mode if state is not None else "moving"
            paused_by = state.paused_by if state is not None else ""
            if mode == "moving" and rid in self.paused:  # its pause is on its way
                mode, paused_by = "paused", "operator"
            elif mode == "paused" and rid in self.released:  # its release is on its way
                mode, paused_by = "moving", ""
            wp = (state.wp_x_m, state.wp_y_m) if state is not None else None
            if mode != "moving":
                vx = vy = 0.0
            elif p.motion == "velocity" and math.hypot(pose.vx_mps, pose.vy_mps) > 0.03:
                vx, vy = pose.vx_mps + evx, pose.vy_mps + evy
            else:
                vx, vy = _heading(x, y, wp)
            seen.append(Neighbour(rid, x, y, vx, vy, mode=mode, paused_by=paused_by, wp=wp))
        return seen

    def step(self, t_s: float, poses: dict[str, Pose],
             states: dict[str, RobotState]) -> list[Command]:
        """The commands to send at world time ``t_s``, seeing ``poses`` and ``states``."""
        for rid, since in list(self.paused.items()):
            st = states.get(rid)
            if st is not None and (st.mode in ("done", "lost")
                                   or (st.mode == "moving" and st.t_s > since + 1.0)):
                del self.paused[rid]  # finished, or someone else resumed it
        self._track_policy(states)
        out = []
        if self.pending is not None and t_s + 1e-9 >= self.pending.due_t_s:
            out.append(self._issue(self.pending, t_s, states.get(self.pending.robot)))
            self.pending = None
        if self.pending is None and poses:
            view_t_s = max((s.t_s for s in states.values()), default=t_s)
            action = self._decide(self.perceive(poses, states), t_s)
            if action is not None:
                op, robot = action
                self.pending = _Pending(t_s + self.persona.reaction_s, view_t_s, op, robot,
                                        policy_said(states.get(robot)))
                if self.persona.reaction_s <= 0.0:
                    out.append(self._issue(self.pending, t_s, states.get(robot)))
                    self.pending = None
        return out

    def _track_policy(self, states: dict[str, RobotState]) -> None:
        """Which robots their policy holds now (and since when), and which of our
        releases have taken effect (the robot moved, or a second has passed)."""
        for rid, st in states.items():
            if st.mode == "paused" and st.paused_by in HELD_BY_POLICY:
                self.held.setdefault(rid, st.t_s)
            else:
                self.held.pop(rid, None)
        for rid, since in list(self.released.items()):
            now = states.get(rid)
            if now is None or now.mode != "paused" or now.t_s > since + 1.0:
                del self.released[rid]

    def _issue(self, action: _Pending, t_s: float, now: RobotState | None) -> Command:
        """The command of ``action``, sent at ``t_s`` with the robot's state ``now``: an
        intervention when it goes against what the policy decided in the view it was
        decided from and still decides now (a pause of a robot its policy has held since,
        or a release of one it has let go since, corrects nothing: the policy and the
        player decided the same in the same view, the policy acting first)."""
        if action.op == "pause":
            self.paused[action.robot] = t_s
        else:
            if action.robot not in self.paused:  # a robot its policy holds
                self.released[action.robot] = t_s
            self.paused.pop(action.robot, None)
        against = (("pause", "go"), ("resume", "pause"))
        intervention = ((action.op, action.policy_said) in against
                        and (action.op, policy_said(now)) in against)
        self.sent += 1
        self.interventions += intervention
        return Command(op=action.op, issued_by=self.issued_by, t_s=t_s, robot=action.robot,
                       view_t_s=action.view_t_s, intervention=intervention,
                       policy_said=action.policy_said)

    def _decide(self, seen: list[Neighbour],
                t_s: float) -> tuple[Literal["pause", "resume"], str] | None:
        pause = self._most_urgent_pause(seen)
        if pause is not None:
            return "pause", pause
        resume = self._resume(seen, t_s)
        return ("resume", resume) if resume is not None else None

    def _watched(self, a: Neighbour, b: Neighbour) -> bool:
        return math.hypot(a.x_m - b.x_m, a.y_m - b.y_m) < self.persona.watch_m

    def _most_urgent_pause(self, seen: list[Neighbour]) -> str | None:
        p = self.persona
        best: tuple[float, str] | None = None
        for i, a in enumerate(seen):
            for b in seen[i + 1:]:
                if (stopped(a) and stopped(b)) or not self._watched(a, b):
                    continue
                near = approach(a, b, p.horizon_s)
                if near.d_m >= p.danger_m:
                    continue
                victim = self._whom_to_pause(a, b)
                if best is None or near.t_s < best[0]:
                    best = (near.t_s, victim)
        return best[1] if best is not None else None

    def _whom_to_pause(self, a: Neighbour, b: Neighbour) -> str:
        """Of a dangerous pair, pause the moving robot whose stop leaves the wider gap."""
        if stopped(a) or stopped(b):
            return b.robot if stopped(a) else a.robot
        gap_a = approach(a, b, self.persona.horizon_s, a_goes=False).d_m
        gap_b = approach(a, b, self.persona.horizon_s, b_goes=False).d_m
        if abs(gap_a - gap_b) < 0.02:  # as good: the higher id gives way
            return b.robot
        return a.robot if gap_a > gap_b else b.robot

    def _resume(self, seen: list[Neighbour], t_s: float) -> str | None:
        p = self.persona
        by_id = {s.robot: s for s in seen}
        fallback: tuple[float, str] | None = None
        # ours first, then those their policy holds (not those we released already)
        since = {**{r: t for r, t in self.held.items() if r not in self.released},
                 **self.paused}
        for rid in sorted(self.paused, key=lambda r: (self.paused[r], r)) + sorted(
                (r for r in since if r not in self.paused), key=lambda r: (since[r], r)):
            me = by_id.get(rid)
            if me is None or (rid not in self.paused and me.mode != "paused"):
                continue
            others = [o for o in seen if o.robot != rid and self._watched(me, o)]
            approaches = [approach(me, o, p.horizon_s, a_goes=True) for o in others]
            gap = min((a.d_m for a in approaches), default=math.inf)
            opening = all(a.t_s == 0.0 and a.d_m > OPENING_GAP_M for a in approaches)
            if gap > p.clear_m or opening:
                return rid
            stuck = all(stopped(o) for o in others)
            if stuck and t_s - since[rid] > p.patience_s and (
                    fallback is None or gap > fallback[0]):
                fallback = (gap, rid)
        return fallback[1] if fallback is not None else None


def policy_said(state: RobotState | None) -> Literal["", "go", "pause"]:
    """What the robot's policy had decided, as its state shows: ``pause`` while it holds
    the robot, ``go`` while the robot moves (and always under ``none``); "" when an
    operator's pause hides it."""
    if state is None:
        return ""
    if state.mode == "paused" and state.paused_by in HELD_BY_POLICY:
        return "pause"
    if state.policy == "none" or state.mode == "moving":
        return "go"
    return ""


def _heading(x: float, y: float, wp: tuple[float, float] | None) -> tuple[float, float]:
    """Top-speed velocity towards the robot's next waypoint (zero at the waypoint, or
    without one)."""
    if wp is None:
        return 0.0, 0.0
    hx, hy = wp[0] - x, wp[1] - y
    norm = math.hypot(hx, hy)
    if norm < 0.02:
        return 0.0, 0.0
    return TOP_SPEED_MPS * hx / norm, TOP_SPEED_MPS * hy / norm
