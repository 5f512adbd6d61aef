"""The arena and the game configurations, loaded from data files.

An arena is walls (segments) and rooms; a game configuration (the paper's
Fig. 2 configurations A, C, D and Fig. 5 test cases ``intersect`` and
``close``) is robots' start poses and interest points. Both are TOML files in
``swarm/data``, decoded by msgspec (:mod:`swarm.datafile`) into frozen dataclasses
that check the rest themselves (unique ids, starts and points clear of the walls), so
a bad file fails at load with one line naming the file and the path of the bad field
(``game config x.toml: $.robots[0].x_m: expected a number, got a string``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, TypeVar

import msgspec
import numpy as np
from msgspec import UNSET, UnsetType

from swarm.datafile import TOML_WORDS, convert, read_toml
from swarm.messages import Name, Real, RobotId

ROBOT_RADIUS_M = 0.06
TOP_SPEED_MPS = 0.12
REACHED_M = 0.01  # a robot has reached a waypoint this near it
CLEARANCE_M = 0.10  # robot centre to wall surface: radius plus a 4 cm margin

T = TypeVar("T")


class ConfigError(ValueError):
    """A data file that is missing or not what it should be."""


@dataclass(frozen=True)
class Wall:
    x0: float
    y0: float
    x1: float
    y1: float


@dataclass(frozen=True)
class Arena:
    name: str
    width_m: float
    height_m: float
    wall_thickness_m: float
    walls: tuple[Wall, ...]
    rooms: tuple[tuple[float, float, float, float], ...]

    def __post_init__(self) -> None:
        if not (self.width_m > 0 and self.height_m > 0):
            raise ConfigError(f"arena {self.name}: width and height must be positive")

    def contains(self, x: float, y: float) -> bool:
        return 0.0 < x < self.width_m and 0.0 < y < self.height_m

    def wall_distance(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest wall surface."""
        return float(self._wall_distance(np.array([x]), np.array([y]))[0])

    def _wall_distance(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        best = np.full(xs.shape, np.inf)
        for w in self.walls:
            dx, dy = w.x1 - w.x0, w.y1 - w.y0
            length2 = dx * dx + dy * dy
            t = np.clip(((xs - w.x0) * dx + (ys - w.y0) * dy) / length2, 0.0, 1.0)
            d = np.hypot(xs - (w.x0 + t * dx), ys - (w.y0 + t * dy))
            best = np.minimum(best, d)
        return best - self.wall_thickness_m / 2

    def grid(self, resolution_m: float = 0.025, clearance_m: float = CLEARANCE_M) -> Grid:
        return Grid.build(self, resolution_m, clearance_m)


@dataclass(frozen=True)
class Grid:
    """Occupancy grid: ``free[j, i]`` is True where a robot centre may be."""

    resolution_m: float
    free: np.ndarray = field(repr=False)

    @classmethod
    def build(cls, arena: Arena, resolution_m: float, clearance_m: float) -> Grid:
        """Free: each wall's surface at least ``clearance_m`` away, each wall looked at
        only in the cells of its box grown by that (no cell beyond is near it)."""
        nx = int(round(arena.width_m / resolution_m))
        ny = int(round(arena.height_m / resolution_m))
        cx = (np.arange(nx) + 0.5) * resolution_m
        cy = (np.arange(ny) + 0.5) * resolution_m
        free = np.ones((ny, nx), dtype=bool)
        reach = clearance_m + arena.wall_thickness_m / 2 + resolution_m
        for w in arena.walls:
            i0, i1 = np.searchsorted(cx, (min(w.x0, w.x1) - reach, max(w.x0, w.x1) + reach))
            j0, j1 = np.searchsorted(cy, (min(w.y0, w.y1) - reach, max(w.y0, w.y1) + reach))
            xs, ys = np.meshgrid(cx[i0:i1], cy[j0:j1])
            near = Arena(arena.name, arena.width_m, arena.height_m, arena.wall_thickness_m,
                         (w,), ())
            free[j0:j1, i0:i1] &= near._wall_distance(xs, ys) >= clearance_m
        xs, ys = np.meshgrid(cx, cy)
        free &= (xs > 0) & (xs < arena.width_m) & (ys > 0) & (ys < arena.height_m)
        free.setflags(write=False)
        return cls(resolution_m, free)

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape

    def cell(self, x: float, y: float) -> tuple[int, int]:
        ny, nx = self.free.shape
        i = min(max(int(x / self.resolution_m), 0), nx - 1)
        j = min(max(int(y / self.resolution_m), 0), ny - 1)
        return i, j

    def centre(self, i: int, j: int) -> tuple[float, float]:
        return ((i + 0.5) * self.resolution_m, (j + 0.5) * self.resolution_m)

    def is_free(self, x: float, y: float) -> bool:
        i, j = self.cell(x, y)
        return bool(self.free[j, i])

    @cached_property
    def padded(self) -> bytes:
        """``free`` with a blocked border, one byte a cell, column after column: cell
        (i, j) is byte (i + 1) * (ny + 2) + j + 1. What A* reads (swarm.planner)."""
        ny, nx = self.free.shape
        cells = np.zeros((nx + 2, ny + 2), dtype=bool)
        cells[1:-1, 1:-1] = self.free.T
        return cells.tobytes()


@dataclass(frozen=True)
class RobotStart:
    id: RobotId
    x_m: Real
    y_m: Real
    yaw_rad: Real = 0.0


@dataclass(frozen=True)
class InterestPoint:
    id: Name
    x_m: Real
    y_m: Real
    robot: RobotId | None = None  # pre-assigned (test cases); None means auctioned


@dataclass(frozen=True)
class GameConfig:
    name: str
    arena: Arena
    robots: tuple[RobotStart, ...]
    points: tuple[InterestPoint, ...]
    source: str = ""

    def __post_init__(self) -> None:
        where = f"game config {self.source or self.name}"
        ids = [r.id for r in self.robots]
        if len(set(ids)) != len(ids) or not ids:
            raise ConfigError(f"{where}: robot ids must be unique and at least one")
        pids = [p.id for p in self.points]
        if len(set(pids)) != len(pids) or not pids:
            raise ConfigError(f"{where}: interest point ids must be unique and at least one")
        grid = self.grid
        things: tuple[RobotStart | InterestPoint, ...] = (*self.robots, *self.points)
        for thing in things:
            if not grid.is_free(thing.x_m, thing.y_m):
                raise ConfigError(f"{where}: {thing.id} at ({thing.x_m}, {thing.y_m}) is "
                                  f"inside a wall or closer than {CLEARANCE_M} m to one")
        for p in self.points:
            if p.robot is not None and p.robot not in ids:
                raise ConfigError(f"{where}: point {p.id} is assigned to unknown robot "
                                  f"{p.robot!r}")

    @cached_property
    def grid(self) -> Grid:
        return self.arena.grid()

    def start(self, robot: str, flag: str = "--id") -> RobotStart:
        """The start place of ``robot``; ValueError naming the flag when it is not one."""
        for r in self.robots:
            if r.id == robot:
                return r
        raise ValueError(f"{flag} {robot}: not a robot of game {self.name} "
                         f"({', '.join(r.id for r in self.robots)}; --robots N adds more)")

    def with_robots(self, n: int) -> GameConfig:
        """This configuration with ``n`` robots: extra ones get free start places."""
        if n < 1:
            raise ConfigError(f"--robots {n}: expected at least 1")
        if n <= len(self.robots):
            robots = self.robots[:n]
            kept = {r.id for r in robots}
            points = tuple(p for p in self.points if p.robot is None or p.robot in kept)
            return GameConfig(self.name, self.arena, robots, points, self.source)
        grown = list(self.robots)
        for x, y in self._spare_starts():
            if len(grown) == n:
                break
            grown.append(RobotStart(f"r{len(grown) + 1}", x, y, 0.0))
        if len(grown) < n:
            raise ConfigError(f"--robots {n}: the arena has start places for {len(grown)}")
        return GameConfig(self.name, self.arena, tuple(grown), self.points, self.source)

    def _spare_starts(self) -> list[tuple[float, float]]:
        """Free places 0.3 m apart, nearest the configured starts first."""
        taken = [(r.x_m, r.y_m) for r in self.robots] + [(p.x_m, p.y_m) for p in self.points]
        ox, oy = self.robots[0].x_m, self.robots[0].y_m
        places = []
        for j in range(int(self.arena.height_m / 0.3)):
            for i in range(int(self.arena.width_m / 0.3)):
                x, y = round(0.3 + 0.3 * i, 3), round(0.3 + 0.3 * j, 3)
                if self.grid.is_free(x, y) and all(math.hypot(x - a, y - b) > 0.25
                                                    for a, b in taken):
                    places.append((x, y))
        return sorted(places, key=lambda p: (math.hypot(p[0] - ox, p[1] - oy), p))


def _data_file(kind: str, name: str) -> Path:
    """The file of a configuration named ``name``: a path (a .toml file, or any that
    exists), else a built-in one; ConfigError naming the built-in ones if neither."""
    path = Path(name)
    if path.suffix == ".toml" or path.exists():
        return path
    found = _data_folder(kind) / f"{name}.toml"
    if not found.is_file():
        raise ConfigError(f"{kind} config {name!r}: no such built-in one "
                          f"({', '.join(_names(kind))}) and no such file")
    return Path(str(found))


def _data_folder(kind: str) -> Any:
    return resources.files("swarm") / "data" / ("arenas" if kind == "arena" else "games")


def _names(kind: str) -> list[str]:
    return sorted(p.name.removesuffix(".toml") for p in _data_folder(kind).iterdir()
                  if p.name.endswith(".toml"))


def _read_toml(path: Path, what: str) -> dict[str, Any]:
    return read_toml(path, f"{what} {path}", ConfigError)


# The files as msgspec checks them; other keys (the arena's ``doorway_m``) are notes.
_Segment = tuple[Real, Real, Real, Real]  # [x0, y0, x1, y1], m
_Size = Annotated[float, msgspec.Meta(gt=0.0, le=1e300)]


class _ArenaFile(msgspec.Struct):
    width_m: _Size
    height_m: _Size
    wall_thickness_m: Real
    walls: list[_Segment]
    rooms: list[_Segment] = []
    name: str | UnsetType = UNSET


class _GameFile(msgspec.Struct):
    robots: list[RobotStart]
    points: list[InterestPoint]
    arena: str = "default"
    name: str | UnsetType = UNSET


def _decoded(path: Path, what: str, kind: type[T]) -> T:
    """The TOML file at ``path`` as ``kind``; ConfigError "WHAT PATH: $.field: ..." if not."""
    return convert(_read_toml(path, what), kind, f"{what} {path}", TOML_WORDS, ConfigError)


def load_arena(name: str = "default") -> Arena:
    path = _data_file("arena", name)
    f = _decoded(path, "arena", _ArenaFile)
    return Arena(path.stem if f.name is UNSET else f.name, f.width_m, f.height_m,
                 f.wall_thickness_m, tuple(Wall(*w) for w in f.walls), tuple(f.rooms))


def load_game(name: str, robots: int | None = None) -> GameConfig:
    """A configuration by name (``A``, ``C``, ``D``, ``intersect``, ``close``) or file,
    with ``robots`` robots when given (see :meth:`GameConfig.with_robots`). Its arena is
    a built-in one by name, or a TOML file named relative to the game file's folder (as
    ``clickswarm make-game`` writes them, side by side)."""
    path = _data_file("game", name)
    f = _decoded(path, "game config", _GameFile)
    arena = f.arena
    if arena.endswith(".toml") and not Path(arena).is_absolute():
        arena = str(path.parent / arena)
    game = GameConfig(path.stem if f.name is UNSET else f.name, load_arena(arena),
                      tuple(f.robots), tuple(f.points), str(path))
    return game if robots is None else game.with_robots(robots)


def game_names() -> list[str]:
    return _names("game")
