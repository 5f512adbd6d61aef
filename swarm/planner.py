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
import threading
from array import array
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from swarm.arena import Arena, Grid, Wall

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
    # lower (i, j), as they would with (i, j) pairs. The steps a cell allows are worked
    # out once a grid (_moves) and the heuristic once a search (_scratch): the loop only
    # adds and compares, in the order and with the floats it always did (the same paths)
    height = grid.free.shape[0] + 2
    sides, corners, side_moves, corner_moves = _moves(grid.padded, height)
    first = (start[0] + 1) * height + start[1] + 1
    last = (goal[0] + 1) * height + goal[1] + 1
    h, parent = _scratch(grid.padded, height, goal)
    g = [math.inf] * len(h)
    g[first] = 0.0
    closed = bytearray(len(h))
    open_heap = [(h[first], 0.0, first)]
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
        new = cost + 1.0
        for offset in side_moves[sides[node]]:
            n = node + offset
            if new < g[n]:
                g[n], parent[n] = new, node
                push(open_heap, (new + h[n], new, n))
        new = cost + SQRT2
        for offset in corner_moves[corners[node]]:
            n = node + offset
            if new < g[n]:
                g[n], parent[n] = new, node
                push(open_heap, (new + h[n], new, n))
    raise NoPath(f"no path from cell {start} to cell {goal}")


@lru_cache(maxsize=4)  # one grid a game; keyed by its bytes, hashed once
def _moves(padded: bytes, height: int) -> tuple[bytes, bytes, list[tuple[int, ...]],
                                                  list[tuple[int, ...]]]:
    """The steps A* may take from each cell of ``padded``, worked out once for the grid:
    the side steps to a free cell, and the diagonal steps to a free cell between two free
    ones (no corner cutting). Each is a code a cell (one byte, one bit a step, in the order
    of ``_STEPS``) and, for each of the 16 codes, the offsets of its steps in that order;
    A* takes a cell's steps as ``side_moves[sides[cell]]``."""
    cells = np.frombuffer(padded, dtype=bool).reshape(-1, height)
    width = cells.shape[0]

    def free(di: int, dj: int) -> np.ndarray:  # the cell (di, dj) away, of each inner cell
        return cells[1 + di:width - 1 + di, 1 + dj:height - 1 + dj]

    codes = []
    for diagonal in (False, True):
        steps = [(di, dj) for di, dj, step in _STEPS if (step != 1.0) == diagonal]
        code = np.zeros((width, height), dtype=np.uint8)
        for bit, (di, dj) in enumerate(steps):
            ok = free(di, dj) & free(di, 0) & free(0, dj) if diagonal else free(di, dj)
            code[1:-1, 1:-1] |= ok.astype(np.uint8) << bit
        codes.append((code.tobytes(), [tuple(height * di + dj for bit, (di, dj)
                                             in enumerate(steps) if c >> bit & 1)
                                       for c in range(16)]))
    (sides, side_moves), (corners, corner_moves) = codes
    return sides, corners, side_moves, corner_moves


_buffers = threading.local()  # A*'s arrays of a cell each, one a thread


def _scratch(padded: bytes, height: int, goal: tuple[int, int]) -> tuple[array, array]:
    """A*'s heuristic, the octile distance (in cells) from each cell of ``padded`` to
    ``goal`` (the four blocks of the grid around the goal read off :func:`_octiles`), and
    its parents, none yet (-1): the arrays of the thread's last search, written over."""
    width = len(padded) // height
    h, parent = getattr(_buffers, "arrays", (array("d"), array("q")))
    if len(h) != len(padded):
        h, parent = array("d", bytes(8 * len(padded))), array("q", bytes(8 * len(padded)))
        _buffers.arrays = h, parent
    np.frombuffer(parent, dtype=np.int64).fill(-1)
    octile = np.frombuffer(h).reshape(width, height)
    gi, gj = goal[0] + 1, goal[1] + 1
    table = _octiles(width, height)
    octile[:gi, :gj] = table[gi:0:-1, gj:0:-1]
    octile[:gi, gj:] = table[gi:0:-1, :height - gj]
    octile[gi:, :gj] = table[:width - gi, gj:0:-1]
    octile[gi:, gj:] = table[:width - gi, :height - gj]
    return h, parent


@lru_cache(maxsize=4)
def _octiles(width: int, height: int) -> np.ndarray:
    """The octile distance of ``di`` side steps by ``dj`` (row ``di``, column ``dj``): the
    same floats as ``dx + (SQRT2 - 1) * dy`` (``dx >= dy``) in Python, A*'s heuristic as
    it once worked it out itself at each step."""
    dx = np.arange(width)[:, None]
    dy = np.arange(height)[None, :]
    diagonal = SQRT2 - 1.0
    table = np.where(dx > dy, dx + diagonal * dy, dy + diagonal * dx)
    table.setflags(write=False)
    return table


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


def _in_sight(grid: Grid, a: tuple[float, float], bs: list[tuple[float, float]],
              every: int = 1) -> np.ndarray:
    """For each of ``bs``, whether the samples of :func:`line_of_sight` from ``a`` to it
    are on free cells, in one pass over the grid; ``every`` > 1 looks only at every so
    many of them (the first included): False then still means out of sight."""
    dxs = [b[0] - a[0] for b in bs]
    dys = [b[1] - a[1] for b in bs]
    ts = [_fractions(max(2, int(math.hypot(dx, dy) / (grid.resolution_m / 3.0)) + 1))[::every]
          for dx, dy in zip(dxs, dys)]
    counts = [len(t) for t in ts]
    t = np.concatenate(ts)
    xs = a[0] + t * np.repeat(dxs, counts)
    ys = a[1] + t * np.repeat(dys, counts)
    ny, nx = grid.free.shape
    i = np.minimum(np.maximum((xs / grid.resolution_m).astype(int), 0), nx - 1)
    j = np.minimum(np.maximum((ys / grid.resolution_m).astype(int), 0), ny - 1)
    return np.logical_and.reduceat(grid.free[j, i], np.cumsum([0, *counts[:-1]]))


COARSE = 12  # every 12th sample, 4 cells apart: a wall's blocked band is wider, so most
#              lines through a wall are out of sight by these alone


def _farthest_in_sight(grid: Grid, points: list[tuple[float, float]], k: int,
                       chunk: int = 32) -> int:
    """The last of ``points[k + 2:]`` in :func:`line_of_sight` of ``points[k]``, else
    ``k + 1``: what trying them one at a time from the last finds, with the same samples,
    ``chunk`` of them at a time. A chunk is looked at first by :data:`COARSE` of their
    samples (those out of sight by them are out of sight), then the others in full."""
    a = points[k]
    top = len(points) - 1
    while top > k + 1:
        far = range(top, max(k + 1, top - chunk), -1)
        coarse = _in_sight(grid, a, [points[f] for f in far], COARSE)
        maybe = [f for f, seen in zip(far, coarse) if seen]
        if maybe:
            seen = np.flatnonzero(_in_sight(grid, a, [points[f] for f in maybe]))
            if len(seen):
                return maybe[int(seen[0])]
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
    w = _wall_ends(arena.walls)[None, :, :]
    bx, by = b[:, 0:1], b[:, 1:2]
    ex, ey = w[..., 2] - w[..., 0], w[..., 3] - w[..., 1]
    side_a = ex * (a[1] - w[..., 1]) - ey * (a[0] - w[..., 0])
    side_b = ex * (by - w[..., 1]) - ey * (bx - w[..., 0])
    dx, dy = bx - a[0], by - a[1]
    side_0 = dx * (w[..., 1] - a[1]) - dy * (w[..., 0] - a[0])
    side_1 = dx * (w[..., 3] - a[1]) - dy * (w[..., 2] - a[0])
    crosses = (side_a * side_b < 0) & (side_0 * side_1 < 0)  # properly, not at an end
    to, wall = np.nonzero(crosses)  # the way round is worked out for these pairs only
    w, x, y = w[0, wall], b[to, 0], b[to, 1]
    round_0 = np.hypot(w[:, 0] - a[0], w[:, 1] - a[1]) + np.hypot(x - w[:, 0], y - w[:, 1])
    round_1 = np.hypot(w[:, 2] - a[0], w[:, 3] - a[1]) + np.hypot(x - w[:, 2], y - w[:, 3])
    detour = np.zeros(len(b))
    np.maximum.at(detour, to, np.minimum(round_0, round_1))
    ny, nx = grid.free.shape
    i = np.clip((b[:, 0] / grid.resolution_m).astype(int), 0, nx - 1)
    j = np.clip((b[:, 1] / grid.resolution_m).astype(int), 0, ny - 1)
    return np.where(grid.free[j, i], np.maximum(straight, detour), straight).tolist()


@lru_cache(maxsize=8)
def _wall_ends(walls: tuple[Wall, ...]) -> np.ndarray:
    """The walls' ends, one row (x0, y0, x1, y1) a wall."""
    ends = np.array([(v.x0, v.y0, v.x1, v.y1) for v in walls]).reshape(-1, 4)
    ends.setflags(write=False)
    return ends
