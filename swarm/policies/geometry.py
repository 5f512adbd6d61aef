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
    """The grid with a disc of ``radius_m`` blocked around each centre (cell centres
    closer than ``radius_m``; each disc worked out on the cells of its own box only)."""
    if not centres:
        return grid
    ny, nx = grid.free.shape
    res = grid.resolution_m
    xs = (np.arange(nx) + 0.5) * res
    ys = (np.arange(ny) + 0.5) * res
    free = grid.free.copy()
    for cx, cy in centres:  # a cell a whole cell beyond the box is farther than radius_m
        x0, x1 = max(0, math.floor((cx - radius_m) / res) - 1), math.ceil((cx + radius_m) / res) + 1
        y0, y1 = max(0, math.floor((cy - radius_m) / res) - 1), math.ceil((cy + radius_m) / res) + 1
        if x0 >= nx or y0 >= ny or x1 <= 0 or y1 <= 0:
            continue
        free[y0:y1, x0:x1] &= ((xs[None, x0:x1] - cx) ** 2
                               + (ys[y0:y1, None] - cy) ** 2) >= radius_m ** 2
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
