"""Synthetic recorded games for testing and benchmarking the miner.

A stand-in for the paper's section 4 data collection, without the bus: robots
drive straight at 0.12 m/s to random waypoints in an open arena, and a model
player watches every tick and clicks (pause/resume) by a simple rule. The
output is the ``(key, message)`` stream a recording of such a game holds, in
publication order, so the miner is tested on exactly what it reads from .rrd.

Players: ``ranger`` pauses a robot that closes in on another within 30 cm
(a range rule, like the paper's fixed policy); ``header`` pauses a robot heading
up (+y) when another is within 80 cm (a heading rule, like the paper's players,
whose trees split on H_y first). Both resume when the danger has passed, or
after ``max_pause_s`` (no deadlock).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Literal

import numpy as np

from swarm.messages import Command, Event, Message, Path, Pose, RobotState, Tick

SPEED_MPS = 0.12
Click = Literal["pause", "resume"]
Player = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray], list[tuple[int, Click]]]


def ranger(r: int, pos: np.ndarray, vel: np.ndarray, wp: np.ndarray,
           paused: np.ndarray) -> list[tuple[int, Click]]:
    """Pause robot r when it closes in on another within 30 cm; resume beyond 40 cm."""
    d = pos - pos[r]
    dist = np.hypot(d[:, 0], d[:, 1])
    dist[r] = np.inf
    if paused[r]:
        return [(r, "resume")] if dist.min() > 0.40 else []
    o = int(dist.argmin())
    closing = float(np.dot(vel[r], d[o])) > 0
    if dist[o] < 0.30 and closing and not paused[o]:
        return [(r, "pause")]
    return []


def header(r: int, pos: np.ndarray, vel: np.ndarray, wp: np.ndarray,
           paused: np.ndarray) -> list[tuple[int, Click]]:
    """Pause robot r when it heads up (+y) with another within 80 cm; resume when it is clear."""
    d = pos - pos[r]
    dist = np.hypot(d[:, 0], d[:, 1])
    dist[r] = np.inf
    heading_up = wp[r, 1] - pos[r, 1] > 0.25
    if paused[r]:
        return [(r, "resume")] if dist.min() > 0.80 else []
    if heading_up and dist.min() < 0.80 and not paused[np.argmin(dist)]:
        return [(r, "pause")]
    return []


PLAYERS: dict[str, Player] = {"ranger": ranger, "header": header}


def game_stream(player: str | Player | None = "ranger", *, robots: int = 3, ticks: int = 3000,
                dt_s: float = 0.1, seed: int = 0, size_m: tuple[float, float] = (2.0, 1.6),
                operator: str | None = None, reaction_s: float = 0.3,
                view_t: bool = True, max_pause_s: float = 4.0) -> Iterator[tuple[str, Message]]:
    """Yield a game's ``(key, message)`` stream; ``player`` clicks through ``robot/<id>/cmd``."""
    rule = PLAYERS[player] if isinstance(player, str) else player
    who = operator or f"scripted:{player if isinstance(player, str) else 'custom'}"
    rng = np.random.default_rng(seed)
    ids = [f"r{i + 1}" for i in range(robots)]
    lo, hi = np.array([0.1, 0.1]), np.array(size_m) - 0.1
    pos = rng.uniform(lo, hi, (robots, 2))
    wp = rng.uniform(lo, hi, (robots, 2))
    vel = np.zeros((robots, 2))
    paused = np.zeros(robots, dtype=bool)
    paused_at = np.zeros(robots)
    for j, rid in enumerate(ids):
        yield f"robot/{rid}/path", Path(robot=rid, t_s=0.0, goal="p",
                                        waypoints=[(float(wp[j, 0]), float(wp[j, 1]))])
    for k in range(ticks):
        t = k * dt_s
        yield "clock", Tick(seq=k, t_s=t, dt_s=dt_s, mode="lockstep")
        for j, rid in enumerate(ids):
            x, y = float(pos[j, 0]), float(pos[j, 1])
            yield f"robot/{rid}/pose", Pose(
                robot=rid, seq=k, t_s=t, x_m=x, y_m=y, yaw_rad=math.atan2(vel[j, 1], vel[j, 0]),
                vx_mps=float(vel[j, 0]), vy_mps=float(vel[j, 1]), source="sim")
            yield f"robot/{rid}/state", RobotState(
                robot=rid, seq=k, t_s=t, mode="paused" if paused[j] else "moving",
                paused_by="operator" if paused[j] else "", policy="none", goal="p",
                remaining_m=float(np.hypot(*(wp[j] - pos[j]))),
                wp_x_m=float(wp[j, 0]), wp_y_m=float(wp[j, 1]))
        d = pos[:, None, :] - pos[None, :, :]
        dist = np.hypot(d[..., 0], d[..., 1]) + np.eye(robots) * 9
        for a, b in zip(*np.nonzero(np.triu(dist < 0.12)), strict=True):
            yield "event", Event(kind="collision", t_s=t, robots=[ids[a], ids[b]])
        if rule is not None:
            for j in range(robots):
                todo = rule(j, pos, vel, wp, paused)
                if paused[j] and not todo and t - paused_at[j] > max_pause_s:
                    todo = [(j, "resume")]
                for r, op in todo:
                    paused[r] = op == "pause"
                    paused_at[r] = t
                    yield f"robot/{ids[r]}/cmd", Command(
                        op=op, issued_by=who, t_s=t + reaction_s, robot=ids[r],
                        view_t_s=t if view_t else None)
        yield from _step(pos, wp, vel, paused, ids, rng, lo, hi, t, dt_s)


def _step(pos, wp, vel, paused, ids, rng, lo, hi, t, dt_s) -> Iterator[tuple[str, Message]]:
    for j in range(len(ids)):
        to = wp[j] - pos[j]
        dist = float(np.hypot(*to))
        if dist < SPEED_MPS * dt_s:
            wp[j] = rng.uniform(lo, hi)
            yield f"robot/{ids[j]}/path", Path(robot=ids[j], t_s=t, goal="p",
                                               waypoints=[(float(wp[j, 0]), float(wp[j, 1]))])
            to = wp[j] - pos[j]
            dist = float(np.hypot(*to))
        vel[j] = 0.0 if paused[j] else to / max(dist, 1e-9) * SPEED_MPS
        pos[j] += vel[j] * dt_s
