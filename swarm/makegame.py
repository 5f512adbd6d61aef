"""``clickswarm make-game``: a generated arena of the paper's rooms, and a game in it.

The paper's arena (section 4, Fig. 2) is six rooms of 1.6 m x 1.6 m in a 3 x 2 grid,
each joined to its neighbours by a 0.5 m doorway in the middle of the wall between
them (``swarm/data/arenas/default.toml``). A team of dozens has no room to work in
there, so ``make-game --rooms CxR`` builds the same rooms in a C x R grid (``--rooms
3x2`` is the default arena, wall for wall) and a game for ``--robots N`` robots with
``--points-per-robot K`` interest points each, auctioned as in any game.

Places (starts and points) are the nodes of one lattice, ``SPACING_M`` apart and half
of that from the room walls, so 16 a room: every place is clear of the walls by more
than the planner's clearance, two robots at places are clear of each other by twice
their keep-out (``KEEP_OUT_M``) plus a lane, so a third can pass between two parked
ones, and every doorway opens midway between two lattice columns. The robots' starts
come first, then the points, dealt one at a time to the rooms in a shuffled order (a
room's own places shuffled too), so both spread over every room and no room holds
more than one place more than another; start headings are drawn at random. The
shuffles are the seed's (a numpy Generator): the same seed writes the same files.
Every place is checked to be reachable from the first start on the planner's grid.

Two files come out: the game (``--out FILE.toml``, as ``swarm/data/games/A.toml``)
and its arena (``FILE-arena.toml`` next to it, as ``default.toml``), which the game
names relative to its own folder; ``play``, ``experiment``, ``record``, the console
and the tracker take ``--config FILE.toml`` as they take ``A``. A team the rooms cannot
hold at that spacing is refused in one line naming the most they hold.
"""

from __future__ import annotations

import argparse
import math
import re
import shlex
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from swarm import commandline
from swarm.arena import (
    CLEARANCE_M,
    Arena,
    GameConfig,
    InterestPoint,
    RobotStart,
    Wall,
    load_game,
)
from swarm.policies.geometry import KEEP_OUT_M

ROOM_M = 1.6  # a room's side, as the default arena's
DOORWAY_M = 0.5
WALL_THICKNESS_M = 0.04
SPACING_M = 2 * KEEP_OUT_M + 0.08  # 0.4 m: an 8 cm lane between two parked robots
PER_SIDE = round(ROOM_M / SPACING_M)  # places along a room's side: 4, so 16 a room
MOST_ROOMS_PER_SIDE = 20  # a 32 m arena: 1 600 000 grid cells for A*


def parse_rooms(text: str) -> tuple[int, int]:
    """``CxR`` (``8x5``) as (columns, rows); ValueError naming the flag if it is not one."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    cols, rows = (int(m.group(1)), int(m.group(2))) if m else (0, 0)
    if not (1 <= cols <= MOST_ROOMS_PER_SIDE and 1 <= rows <= MOST_ROOMS_PER_SIDE):
        raise ValueError(f"--rooms {text}: expected COLSxROWS, each 1 to "
                         f"{MOST_ROOMS_PER_SIDE} (e.g. 8x5)")
    return cols, rows


def _m(v: float) -> float:
    return round(v, 6)


def _wall_line(length_m: float, rooms: int) -> list[tuple[float, float]]:
    """The stretches [a, b] of a wall along ``rooms`` rooms, a doorway in each room."""
    cuts = [0.0]
    for k in range(rooms):
        middle = (k + 0.5) * ROOM_M
        cuts += [middle - DOORWAY_M / 2, middle + DOORWAY_M / 2]
    cuts.append(length_m)
    return [(_m(cuts[k]), _m(cuts[k + 1])) for k in range(0, len(cuts), 2)]


def make_arena(cols: int, rows: int) -> Arena:
    """``cols`` x ``rows`` rooms of ``ROOM_M`` joined by doorways, walls in the default
    arena's order: the outer four, the inner ones along y (west to east), then along x."""
    w, h = _m(cols * ROOM_M), _m(rows * ROOM_M)
    walls = [Wall(0.0, 0.0, w, 0.0), Wall(w, 0.0, w, h), Wall(w, h, 0.0, h), Wall(0.0, h, 0.0, 0.0)]
    for i in range(1, cols):
        x = _m(i * ROOM_M)
        walls += [Wall(x, a, x, b) for a, b in _wall_line(h, rows)]
    for j in range(1, rows):
        y = _m(j * ROOM_M)
        walls += [Wall(a, y, b, y) for a, b in _wall_line(w, cols)]
    rooms = tuple((_m(i * ROOM_M), _m(j * ROOM_M), _m((i + 1) * ROOM_M), _m((j + 1) * ROOM_M))
                  for j in range(rows) for i in range(cols))
    return Arena(f"rooms{cols}x{rows}", w, h, WALL_THICKNESS_M, tuple(walls), rooms)


def most_robots(cols: int, rows: int, points_per_robot: int) -> int:
    """The largest team whose starts and points the rooms hold, one place each."""
    return cols * rows * PER_SIDE * PER_SIDE // (1 + points_per_robot)


def _room_places(room: tuple[float, float, float, float]) -> list[tuple[float, float]]:
    x0, y0 = room[0], room[1]
    return [(round(x0 + (i + 0.5) * SPACING_M, 3), round(y0 + (j + 0.5) * SPACING_M, 3))
            for j in range(PER_SIDE) for i in range(PER_SIDE)]


def deal_places(arena: Arena, n: int, rng: np.random.Generator) -> list[tuple[float, float]]:
    """``n`` places, dealt to the rooms in a shuffled order, one at a time."""
    rooms = [[_room_places(r)[k] for k in rng.permutation(PER_SIDE * PER_SIDE)]
             for r in arena.rooms]
    order = rng.permutation(len(rooms))
    return [rooms[order[k % len(rooms)]][k // len(rooms)] for k in range(n)]


def make_game(name: str, robots: int, cols: int, rows: int, points_per_robot: int,
              seed: int) -> GameConfig:
    """The game: ``robots`` starts then ``robots * points_per_robot`` points, dealt."""
    if robots < 1:
        raise ValueError(f"--robots {robots}: expected at least 1")
    if seed < 0:
        raise ValueError(f"--seed {seed}: expected 0 or more")
    if points_per_robot < 1:
        raise ValueError(f"--points-per-robot {points_per_robot}: expected at least 1")
    most = most_robots(cols, rows, points_per_robot)
    if robots > most:
        raise ValueError(f"--robots {robots}: {cols}x{rows} rooms hold at most {most} robots "
                         f"with {points_per_robot} points each ({PER_SIDE * PER_SIDE} places "
                         f"a room, {SPACING_M:g} m apart); give more --rooms or fewer points")
    arena = make_arena(cols, rows)
    rng = np.random.default_rng(seed)
    places = deal_places(arena, robots * (1 + points_per_robot), rng)
    yaws = rng.uniform(-math.pi, math.pi, robots)
    starts = tuple(RobotStart(f"r{k + 1}", x, y, round(float(yaw), 3))
                   for k, ((x, y), yaw) in enumerate(zip(places, yaws)))
    points = tuple(InterestPoint(f"p{k + 1}", x, y)
                   for k, (x, y) in enumerate(places[robots:]))
    game = GameConfig(name, arena, starts, points)
    check_reachable(game)
    return game


def check_reachable(game: GameConfig) -> None:
    """Every start and point is on the free cells joined (4-connected, which A*'s
    8-connected search without corner cutting also goes) to the first start's."""
    grid = game.grid
    free = grid.free
    i, j = grid.cell(game.robots[0].x_m, game.robots[0].y_m)
    seen = np.zeros_like(free)
    seen[j, i] = True
    while True:
        grown = seen.copy()
        grown[1:] |= seen[:-1]
        grown[:-1] |= seen[1:]
        grown[:, 1:] |= seen[:, :-1]
        grown[:, :-1] |= seen[:, 1:]
        grown &= free
        if np.array_equal(grown, seen):
            break
        seen = grown
    things: tuple[RobotStart | InterestPoint, ...] = (*game.robots, *game.points)
    for thing in things:
        ti, tj = grid.cell(thing.x_m, thing.y_m)
        if not seen[tj, ti]:
            raise ValueError(f"make-game: {thing.id} at ({thing.x_m}, {thing.y_m}) cannot be "
                             f"reached from {game.robots[0].id} (clearance {CLEARANCE_M} m)")


# ---- the files ---------------------------------------------------------------------------

def _num(v: float) -> str:
    return repr(float(v))


def _segments(rows: Sequence[Sequence[float]], per_line: int) -> str:
    cells = [f"[{', '.join(_num(v) for v in r)}]" for r in rows]
    lines = [", ".join(cells[k:k + per_line]) for k in range(0, len(cells), per_line)]
    return "[\n" + "".join(f"  {line},\n" for line in lines) + "]"


def arena_toml(arena: Arena, cols: int, rows: int) -> str:
    walls = [(w.x0, w.y0, w.x1, w.y1) for w in arena.walls]
    return (
        f"# {cols} x {rows} rooms of {ROOM_M} m x {ROOM_M} m joined by {DOORWAY_M} m doorways "
        "(clickswarm make-game;\n# the paper's arena is 3 x 2 of them). Walls are segments "
        "[x0, y0, x1, y1] in metres,\n# arena frame (origin lower left, x right, y up); "
        "doorways are the gaps between segments.\n"
        f'name = "{arena.name}"\nwidth_m = {_num(arena.width_m)}\n'
        f"height_m = {_num(arena.height_m)}\nwall_thickness_m = {_num(arena.wall_thickness_m)}\n"
        f"doorway_m = {_num(DOORWAY_M)}\n\n"
        f"# the outer four, then the inner ones along y (west to east), then along x\n"
        f"walls = {_segments(walls, 4)}\n\n"
        "# rooms [x0, y0, x1, y1], row by row from the bottom\n"
        f"rooms = {_segments(list(arena.rooms), 4)}\n")


def game_toml(game: GameConfig, arena_file: str, command: str) -> str:
    robots = "".join(f'  {{ id = "{r.id}", x_m = {_num(r.x_m)}, y_m = {_num(r.y_m)}, '
                     f"yaw_rad = {_num(r.yaw_rad)} }},\n" for r in game.robots)
    points = "".join(f'  {{ id = "{p.id}", x_m = {_num(p.x_m)}, y_m = {_num(p.y_m)} }},\n'
                     for p in game.points)
    return (
        f"# Generated by: {command}\n"
        f"# {len(game.robots)} robots and {len(game.points)} interest points (auctioned) "
        f"spread over the rooms\n# of {arena_file} (next to this file).\n"
        f'name = "{game.name}"\narena = "{arena_file}"\n'
        f"robots = [\n{robots}]\npoints = [\n{points}]\n")


def _count(flag: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"{flag} {text}: expected a whole number") from None


def write_game(out: Path, robots: int, cols: int, rows: int, points_per_robot: int,
               seed: int) -> GameConfig:
    """The game, written to ``out`` and its arena next to it, as read back from there."""
    game = make_game(out.stem, robots, cols, rows, points_per_robot, seed)
    arena_path = out.with_name(f"{out.stem}-arena.toml")
    command = shlex.join(["clickswarm", "make-game", "--robots", str(robots), "--rooms",
                          f"{cols}x{rows}", "--points-per-robot", str(points_per_robot),
                          "--seed", str(seed), "--out", out.name])
    arena_path.write_text(arena_toml(game.arena, cols, rows))
    out.write_text(game_toml(game, arena_path.name, command))
    written = load_game(str(out))  # read back as every command will read it
    assert written.robots == game.robots and written.points == game.points
    return written


def rooms_for(robots: int) -> tuple[int, int]:
    """A grid of rooms about 3:2 with a room for every two robots (3x2 for 12)."""
    rooms = max(1, math.ceil(robots / 2))
    rows = max(1, round(math.sqrt(rooms / 1.5)))
    return math.ceil(rooms / rows), rows


def main(robots: int, rooms: str, points_per_robot: int, seed: int, out: Path | None) -> int:
    if out is None:
        raise ValueError("--out: missing; expected the game's FILE.toml")
    if out.suffix != ".toml":
        raise ValueError(f"--out {out}: expected the game's FILE.toml")
    if not out.parent.is_dir():
        raise ValueError(f"--out {out}: no such folder {out.parent}")
    cols, rows = parse_rooms(rooms)
    game = write_game(out, robots, cols, rows, points_per_robot, seed)
    print(f"{out}: {len(game.robots)} robots, {len(game.points)} points in {cols}x{rows} "
          f"rooms ({game.arena.width_m:g} m x {game.arena.height_m:g} m, arena "
          f"{out.with_name(out.stem + '-arena.toml')})")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "make-game", """
            write a game of N robots in a grid of the paper's rooms

            Write a game (and its arena, FILE-arena.toml next to it): COLSxROWS rooms of 1.6 m
            joined by 0.5 m doorways, N robots and K interest points per robot spread over them,
            the same for the same seed. Play it with --config FILE.toml.""",
        examples=["clickswarm make-game --robots 40 --rooms 5x4 --out big.toml",
                  "clickswarm play --config big.toml --policy fixed"],
        func=lambda a: main(_count("--robots", a.robots), a.rooms,
                            _count("--points-per-robot", a.points_per_robot),
                            _count("--seed", a.seed), a.out))
    p.add_argument("--robots", default="12", metavar="N", help="team size")
    p.add_argument("--rooms", default="3x2", metavar="COLSxROWS",
                   help="the grid of rooms, 1.6 m each (3x2: the paper's arena)")
    p.add_argument("--points-per-robot", default="2", metavar="K",
                   help="interest points per robot")
    p.add_argument("--seed", default="0", help="seed of the places and headings")
    p.add_argument("--out", type=Path, metavar="FILE.toml", help="the game file to write")
