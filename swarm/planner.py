"""A* path planning on the arena's occupancy grid (Hart, Nilsson & Raphael, 1968).

The paper's robots plan "a path to the next interest point using the classic
A* path-planning algorithm" (section 3.1, footnote 1). The grid already keeps
robot centres a clearance away from walls (``swarm.arena.Grid``). Search is
8-connected with the octile-distance heuristic and no corner cutting; the cell
path is then shortened by line of sight into a few waypoints, which is what an
agent follows and publishes.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from swarm.arena import Arena, Grid

SQRT2 = math.sqrt(2.0)
_STEPS = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
          (1, 1, SQRT2), (1, -1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2)]


class NoPath(RuntimeError):
    """No collision-free path between two places."""


@dataclass(frozen=True)
class Plan:
    waypoints: tuple[tuple[float, float], ...]  # excluding the start, ending at the goal
    length_m: float


def _nearest_free(grid: Grid, cell: tuple[int, int]) -> tuple[int, int]:
    i, j = cell
    if grid.free[j, i]:
        return cell
    js, is_ = np.nonzero(grid.free)
    k = int(np.argmin((is_ - i) ** 2 + (js - j) ** 2))
    return int(is_[k]), int(js[k])


def astar(grid: Grid, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
    """Cells from ``start`` to ``goal`` (both included), 8-connected, no corner cutting."""
    # cells are numbered (i + 1) * height + (j + 1) on the grid with a blocked border
    # (Grid.padded), so a neighbour needs no bounds check and ties on the heap go to the
    # lower (i, j), as they would with (i, j) pairs
    free, height = grid.padded, grid.free.shape[0] + 2
    gi, gj = goal[0] + 1, goal[1] + 1
    first, last = (start[0] + 1) * height + start[1] + 1, gi * height + gj
    sides = [(height * di + dj, di, dj) for di, dj, step in _STEPS if step == 1.0]
    # a diagonal step, and the two side steps it must not cut between
    corners = [(height * di + dj, di, dj, height * di, dj) for di, dj, step in _STEPS
               if step != 1.0]
    diagonal = SQRT2 - 1.0
    g = [math.inf] * len(free)
    g[first] = 0.0
    parent = [-1] * len(free)
    closed = bytearray(len(free))
    dx, dy = abs(start[0] + 1 - gi), abs(start[1] + 1 - gj)
    open_heap = [(dx + diagonal * dy if dx > dy else dy + diagonal * dx, 0.0, first)]
    push, pop = heapq.heappush, heapq.heappop
    while open_heap:
        _, cost, node = pop(open_heap)
        if closed[node]:
            continue
        if node == last:
            cells = [node]
            while parent[node] >= 0:
                node = parent[node]
                cells.append(node)
            return [(k // height - 1, k % height - 1) for k in reversed(cells)]
        closed[node] = 1
        i, j = divmod(node, height)
        i, j = i - gi, j - gj  # from the goal
        new = cost + 1.0
        for offset, di, dj in sides:
            n = node + offset
            if new < g[n] and free[n]:
                g[n], parent[n] = new, node
                dx, dy = abs(i + di), abs(j + dj)
                push(open_heap, (new + (dx + diagonal * dy if dx > dy else dy + diagonal * dx),
                                 new, n))
        new = cost + SQRT2
        for offset, di, dj, across, along in corners:
            n = node + offset
            if new < g[n] and free[n] and free[node + across] and free[node + along]:
                g[n], parent[n] = new, node
                dx, dy = abs(i + di), abs(j + dj)
                push(open_heap, (new + (dx + diagonal * dy if dx > dy else dy + diagonal * dx),
                                 new, n))
    raise NoPath(f"no path from cell {start} to cell {goal}")


@lru_cache(maxsize=4096)
def _fractions(n: int) -> np.ndarray:
    """``n`` evenly spaced fractions from 0 to 1 (read only: shared by every call)."""
    ts = np.linspace(0.0, 1.0, n)
    ts.setflags(write=False)
    return ts


def line_of_sight(grid: Grid, a: tuple[float, float], b: tuple[float, float]) -> bool:
    """True if the straight segment a-b stays on free cells (sampled at 1/3 cell)."""
    dist = math.hypot(b[0] - a[0], b[1] - a[1])
    ts = _fractions(max(2, int(dist / (grid.resolution_m / 3.0)) + 1))
    xs = a[0] + ts * (b[0] - a[0])
    ys = a[1] + ts * (b[1] - a[1])
    ny, nx = grid.free.shape
    i = np.minimum(np.maximum((xs / grid.resolution_m).astype(int), 0), nx - 1)
    j = np.minimum(np.maximum((ys / grid.resolution_m).astype(int), 0), ny - 1)
    return bool(grid.free[j, i].all())


def _farthest_in_sight(grid: Grid, points: list[tuple[float, float]], k: int,
                       chunk: int = 32) -> int:
    """The last of ``points[k + 2:]`` in :func:`line_of_sight` of ``points[k]``, else
    ``k + 1``: what trying them one at a time from the last finds, with the same samples,
    ``chunk`` of them in one pass over the grid."""
    a = points[k]
    ny, nx = grid.free.shape
    top = len(points) - 1
    while top > k + 1:
        far = range(top, max(k + 1, top - chunk), -1)
        dxs = [points[f][0] - a[0] for f in far]
        dys = [points[f][1] - a[1] for f in far]
        ts = [_fractions(max(2, int(math.hypot(dx, dy) / (grid.resolution_m / 3.0)) + 1))
              for dx, dy in zip(dxs, dys)]
        counts = [len(t) for t in ts]
        t = np.concatenate(ts)
        xs = a[0] + t * np.repeat(dxs, counts)
        ys = a[1] + t * np.repeat(dys, counts)
        i = np.minimum(np.maximum((xs / grid.resolution_m).astype(int), 0), nx - 1)
        j = np.minimum(np.maximum((ys / grid.resolution_m).astype(int), 0), ny - 1)
        starts = np.cumsum([0, *counts[:-1]])
        seen = np.flatnonzero(np.logical_and.reduceat(grid.free[j, i], starts))
        if len(seen):
            return far[int(seen[0])]
        top -= chunk
    return k + 1


def plan(grid: Grid, start: tuple[float, float], goal: tuple[float, float]) -> Plan:
    """Waypoints from ``start`` to ``goal`` clear of the walls, and the path length."""
    if line_of_sight(grid, start, goal):
        return Plan((goal,), math.hypot(goal[0] - start[0], goal[1] - start[1]))
    cells = astar(grid, _nearest_free(grid, grid.cell(*start)),
                  _nearest_free(grid, grid.cell(*goal)))
    points = [start] + [grid.centre(i, j) for i, j in cells[1:-1]] + [goal]
    waypoints = [start]
    k = 0
    while k < len(points) - 1:
        k = _farthest_in_sight(grid, points, k)
        waypoints.append(points[k])
    length = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(waypoints, waypoints[1:]))
    return Plan(tuple(waypoints[1:]), length)


def lower_bounds(arena: Arena, grid: Grid, a: tuple[float, float],
                 bs: list[tuple[float, float]]) -> list[float]:
    """For each place b, a length that ``plan(grid, a, b)`` is never shorter than: the
    straight line, or where that line crosses a wall, the way round the nearer end of the
    wall. Between free cells a path cannot cross a wall (it keeps a clearance from it,
    checked every third of a cell), so it crosses the wall's line beyond one of its ends,
    and the way through a point of that line is shortest through the end nearest the
    crossing. Off the free cells (a robot pushed against a wall) only the line is sure."""
    b = np.asarray(bs, dtype=float).reshape(-1, 2)
    straight = np.hypot(b[:, 0] - a[0], b[:, 1] - a[1])
    if not len(b) or not arena.walls or not grid.is_free(*a):
        return straight.tolist()
    w = np.array([(v.x0, v.y0, v.x1, v.y1) for v in arena.walls])[None, :, :]
    bx, by = b[:, 0:1], b[:, 1:2]
    ex, ey = w[..., 2] - w[..., 0], w[..., 3] - w[..., 1]
    side_a = ex * (a[1] - w[..., 1]) - ey * (a[0] - w[..., 0])
    side_b = ex * (by - w[..., 1]) - ey * (bx - w[..., 0])
    dx, dy = bx - a[0], by - a[1]
    side_0 = dx * (w[..., 1] - a[1]) - dy * (w[..., 0] - a[0])
    side_1 = dx * (w[..., 3] - a[1]) - dy * (w[..., 2] - a[0])
    crosses = (side_a * side_b < 0) & (side_0 * side_1 < 0)  # properly, not at an end
    round_0 = np.hypot(w[..., 0] - a[0], w[..., 1] - a[1]) + np.hypot(bx - w[..., 0],
                                                                      by - w[..., 1])
    round_1 = np.hypot(w[..., 2] - a[0], w[..., 3] - a[1]) + np.hypot(bx - w[..., 2],
                                                                      by - w[..., 3])
    detour = np.where(crosses, np.minimum(round_0, round_1), 0.0).max(axis=1)
    ny, nx = grid.free.shape
    i = np.clip((b[:, 0] / grid.resolution_m).astype(int), 0, nx - 1)
    j = np.clip((b[:, 1] / grid.resolution_m).astype(int), 0, ny - 1)
    return np.where(grid.free[j, i], np.maximum(straight, detour), straight).tolist()
