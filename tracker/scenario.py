"""Scripted robot motions for tracker tests and benchmarks (no bus, no planner).

Each robot is a :class:`swarm.drive.SimDrive` unicycle following waypoints with
:func:`swarm.drive.turn_then_drive` (the agents' own controller), so the truth
has the real game's motion: turns in place at up to 1.5 rad/s, then straight
runs at 0.12 m/s. The default routes cross doorways, where two cameras see a
robot at once.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from swarm.drive import PoseEstimate, SimDrive, turn_then_drive
from tracker.render import TruthPose

# (robot number, start (x, y, yaw), waypoints): each route passes a doorway
ROUTES: tuple[tuple[int, tuple[float, float, float], tuple[tuple[float, float], ...]], ...] = (
    (1, (1.25, 0.8, 0.0), ((1.6, 0.8), (1.95, 0.8), (1.95, 0.5))),
    (2, (0.8, 1.25, 1.2), ((0.8, 1.6), (0.8, 1.95), (1.1, 1.95))),
    (3, (3.2, 2.05, 3.0), ((3.2, 2.4), (2.85, 2.4), (2.85, 2.7))),
    (4, (4.0, 1.95, -1.0), ((4.0, 1.6), (4.0, 1.25), (4.3, 1.25))),
)


def trajectories(n_ticks: int, dt_s: float = 0.1,
                 routes: Sequence = ROUTES) -> Iterator[tuple[float, list[TruthPose]]]:
    """``(t_s, [(number, x, y, yaw), ...])`` for ticks 0..n_ticks-1."""
    drives = [(n, SimDrive(*start), list(wps)) for n, start, wps in routes]
    for k in range(n_ticks):
        yield k * dt_s, [(n, d.x, d.y, d.yaw) for n, d, _ in drives]
        for _, d, wps in drives:
            while wps and abs(d.x - wps[0][0]) + abs(d.y - wps[0][1]) < 1e-3:
                wps.pop(0)
            if wps:
                v, w = turn_then_drive(PoseEstimate(d.x, d.y, d.yaw), wps[0], dt_s)
                d.apply(v, w, dt_s)
