"""Small geometry shared by the policies: detours around a robot (the closest approach of
two robots is :mod:`swarm.approach`)."""

from __future__ import annotations

import math

import numpy as np

from swarm.arena import ROBOT_RADIUS_M, Grid
from swarm.planner import NoPath, plan

KEEP_OUT_M = 2 * ROBOT_RADIUS_M + 0.04  # a robot centre stays this far from another's


def with_obstacles(grid: Grid, centres: list[tuple[float, float]],
                   radius_m: float = KEEP_OUT_M) -> Grid:
    """The grid with a disc of ``radius_m`` blocked around each centre."""
    if not centres:
        return grid
    ny, nx = grid.free.shape
    xs = (np.arange(nx) + 0.5) * grid.resolution_m
    ys = (np.arange(ny) + 0.5) * grid.resolution_m
    free = grid.free.copy()
    for cx, cy in centres:
        free &= ((xs[None, :] - cx) ** 2 + (ys[:, None] - cy) ** 2) >= radius_m ** 2
    return Grid(grid.resolution_m, free)


def path_length(grid: Grid, start: tuple[float, float], goal: tuple[float, float]) -> float:
    try:
        return plan(grid, start, goal).length_m
    except NoPath:
        return math.inf


def alteration_cost(grid: Grid, me: tuple[float, float], goal: tuple[float, float],
                    other: tuple[float, float]) -> float:
    """The paper's footnote 3: the extra distance to go around the other robot
    while still heading to the goal (inf if the other robot blocks the way)."""
    around = path_length(with_obstacles(grid, [other]), me, goal)
    return max(0.0, around - path_length(grid, me, goal))
