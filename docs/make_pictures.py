"""The guide's pictures, drawn from the project's own files with matplotlib.

    .venv/bin/python docs/make_pictures.py            # writes the PNGs beside this file

- ``configurations.png``: the five game configurations (``swarm/data/games/*.toml``,
  loaded by :func:`swarm.arena.load_game`) in their arena
  (``swarm/data/arenas/default.toml``): walls, rooms, start poses, interest points;
- ``tracker_grid.png``: the default camera grid (``tracker/data/grid.toml``, loaded by
  :func:`tracker.camera.load_grid`): each camera's view at the robots' marker height
  and the reference floor markers;
- ``mined_tree.png``: the decision tree of ``tests/golden/games/ranger_policy.json``
  (nodes, thresholds, class counts) beside its rules as WEKA prints a J48 tree
  (:func:`miner.report.tree_rules`);
- ``processes.png``: the processes of one game on one host and the keys between them;
- ``routers.png``: a team over several hosts, a router on each.

The screenshots of the console and the web viewer (``console.png``, ``study.png``,
``whole_game.png``, ``web_viewer.png``) are not made here: the browser tests take them
(``CLICKSWARM_UPDATE_DOCS=1``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.patches import Circle, FancyArrowPatch, FancyBboxPatch, Polygon  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from miner.report import tree_rules  # noqa: E402
from swarm.arena import ROBOT_RADIUS_M, Arena, GameConfig, load_game  # noqa: E402
from tracker.camera import load_grid  # noqa: E402

HERE = Path(__file__).resolve().parent
CONFIGS = ("A", "C", "D", "intersect", "close")
TREE = ROOT / "tests" / "golden" / "games" / "ranger_policy.json"
ROBOT_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
DPI = 110


def draw_arena(ax: Axes, arena: Arena) -> None:
    """Walls as thick segments, rooms numbered, the axes in metres."""
    for i, (_x0, y0, x1, _y1) in enumerate(arena.rooms, start=1):
        ax.text(x1 - 0.06, y0 + 0.05, f"room {i}", ha="right", va="bottom", fontsize=6.5,
                color="0.6")
    for w in arena.walls:
        ax.plot([w.x0, w.x1], [w.y0, w.y1], color="0.2", lw=2.5, solid_capstyle="butt")
    ax.set_xlim(-0.1, arena.width_m + 0.1)
    ax.set_ylim(-0.1, arena.height_m + 0.1)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)


def draw_game(ax: Axes, game: GameConfig) -> None:
    """Start poses (discs of the robots' radius with a heading arrow) and interest points
    (a dashed line to the robot a point is assigned to, in the test cases)."""
    draw_arena(ax, game.arena)
    colour = {r.id: ROBOT_COLOURS[i % len(ROBOT_COLOURS)] for i, r in enumerate(game.robots)}
    for p in game.points:
        ax.plot(p.x_m, p.y_m, marker="*", ms=11, color=colour.get(p.robot or "", "#e6a800"),
                mec="0.2", mew=0.5, zorder=3)
        ax.annotate(p.id, (p.x_m, p.y_m), xytext=(4, 4), textcoords="offset points",
                    fontsize=7)
        if p.robot is not None:
            start = next(r for r in game.robots if r.id == p.robot)
            ax.plot([start.x_m, p.x_m], [start.y_m, p.y_m], ls="--", lw=0.8,
                    color=colour[p.robot])
    for r in game.robots:
        ax.add_patch(Circle((r.x_m, r.y_m), ROBOT_RADIUS_M, color=colour[r.id], zorder=4))
        ax.annotate("", xy=(r.x_m + 0.16 * math.cos(r.yaw_rad), r.y_m + 0.16 * math.sin(r.yaw_rad)),
                    xytext=(r.x_m, r.y_m), zorder=5,
                    arrowprops={"arrowstyle": "->", "color": "0.1", "lw": 1})
        dx, dy = label_side(r.x_m, r.y_m, r.yaw_rad, game)
        ax.annotate(r.id, (r.x_m, r.y_m), xytext=(80 * dx, 80 * dy),
                    textcoords="offset points", fontsize=7, ha="center", va="center",
                    color=colour[r.id])
    assigned = "points assigned (dashed)" if any(p.robot for p in game.points) else \
        "points auctioned"
    ax.set_title(f"{game.name}: {len(game.robots)} robots, {len(game.points)} points, "
                 f"{assigned}", fontsize=8)


def label_side(x: float, y: float, yaw: float, game: GameConfig) -> tuple[float, float]:
    """Where (m, from the robot) its label goes: below, above, left or right, the first
    clear of the other robots and points, the walls and its own heading arrow."""
    others = [(o.x_m, o.y_m) for o in (*game.robots, *game.points) if (o.x_m, o.y_m) != (x, y)]
    for dx, dy in ((0.0, -0.13), (0.0, 0.13), (-0.15, 0.0), (0.15, 0.0)):
        lx, ly = x + dx, y + dy
        ahead = math.cos(yaw) * dx + math.sin(yaw) * dy > 0.1
        inside = 0.08 < lx < game.arena.width_m - 0.08 and 0.06 < ly < game.arena.height_m - 0.06
        if inside and not ahead and all(math.hypot(lx - a, ly - b) > 0.13 for a, b in others):
            return dx, dy
    return 0.0, -0.13


def configurations(out: Path) -> None:
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.2))
    for ax, name in zip(axes.flat, CONFIGS, strict=False):
        draw_game(ax, load_game(name))
    key = axes.flat[-1]
    key.axis("off")
    arena = load_game(CONFIGS[0]).arena
    key.text(0.0, 0.95, "\n".join([
        f"arena {arena.name}: {arena.width_m} m x {arena.height_m} m,",
        f"{len(arena.rooms)} rooms joined by doorways",
        "",
        f"disc: a robot at its start place (radius {ROBOT_RADIUS_M * 100:.0f} cm),",
        "arrow: its heading",
        "star: an interest point",
        "",
        "drawn from swarm/data/games/<name>.toml",
        "and swarm/data/arenas/default.toml",
        "(docs/make_pictures.py)"]), va="top", fontsize=9, family="monospace")
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def tracker_grid(out: Path) -> None:
    """Each camera's image corners mapped to the marker plane, and the floor markers."""
    grid = load_grid()
    arena = load_game("A").arena
    fig, ax = plt.subplots(figsize=(10, 6.6))
    draw_arena(ax, arena)
    seen = np.zeros((0, 2))
    for i, cam in enumerate(grid.cameras):
        w, h = cam.width_px, cam.height_px
        edge = [(x, 0) for x in range(0, w, 64)] + [(w - 1, y) for y in range(0, h, 36)] + \
            [(x, h - 1) for x in range(w - 1, 0, -64)] + [(0, y) for y in range(h - 1, 0, -36)]
        plane = cam.to_plane(edge, grid.plate_height_m)
        colour = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        ax.add_patch(Polygon(plane[:, :2], closed=True, fill=False, lw=1.3, ls="--",
                             color=colour))
        seen = np.vstack([seen, plane[:, :2]])
        c = cam.centre_m
        ax.plot(c[0], c[1], marker="^", ms=9, color=colour, mec="0.1")
        ax.annotate(f"{cam.name}\n{c[2]:.2f} m up", (c[0], c[1]), xytext=(6, -18),
                    textcoords="offset points", fontsize=7, color=colour)
    for r in grid.references:
        s = r.size_m / 2
        ax.add_patch(Polygon([(r.x_m - s, r.y_m - s), (r.x_m + s, r.y_m - s),
                              (r.x_m + s, r.y_m + s), (r.x_m - s, r.y_m + s)], closed=True,
                             color="0.15"))
        ax.text(r.x_m, r.y_m, str(r.id), ha="center", va="center", fontsize=6, color="white")
    (x0, y0), (x1, y1) = seen.min(axis=0) - 0.05, seen.max(axis=0) + 0.05
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_title(f"default camera grid: {len(grid.cameras)} cameras (triangle: optical centre; "
                 f"dashed: view at the {grid.plate_height_m:.2f} m marker plane), "
                 f"{len(grid.references)} floor reference markers "
                 f"({grid.references[0].size_m * 100:.0f} cm, ids "
                 f"{min(r.id for r in grid.references)}-{max(r.id for r in grid.references)})",
                 fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def tree_layout(tree: dict, node: int = 0, depth: int = 0, at: list[float] | None = None,
                places: dict[int, tuple[float, int]] | None = None) -> dict[int, tuple[float, int]]:
    """``node -> (x, depth)``: leaves one unit apart left to right, parents centred."""
    at = [0.0] if at is None else at
    places = {} if places is None else places
    left, right = tree["children_left"][node], tree["children_right"][node]
    if left == -1:
        places[node] = (at[0], depth)
        at[0] += 1.0
        return places
    tree_layout(tree, left, depth + 1, at, places)
    tree_layout(tree, right, depth + 1, at, places)
    places[node] = ((places[left][0] + places[right][0]) / 2, depth)
    return places


def mined_tree(policy: Path, out: Path) -> None:
    doc = json.loads(policy.read_text())
    tree, classes = doc["tree"], doc["classes"]
    names = [f["name"] for f in doc["features"]]
    places = tree_layout(tree)
    depth = max(d for _, d in places.values())
    width = max(x for x, _ in places.values()) + 1
    fig, (ax, text) = plt.subplots(1, 2, figsize=(4.5 + 1.6 * width, 3.0 + 1.1 * depth),
                                   gridspec_kw={"width_ratios": [max(2.0, width), 2.6]})
    box = {"boxstyle": "round,pad=0.4", "lw": 1}
    for node, (x, d) in places.items():
        left, right = tree["children_left"][node], tree["children_right"][node]
        counts = tree["value"][node]
        if left == -1:
            cls = classes[tree["class"][node]]
            face = "#f4c7c3" if cls == "action" else "#d9ead3"
            label = f"{cls}\n{' / '.join(f'{c:g}' for c in counts)}"
        else:
            face = "#dbe5f1"
            label = f"{names[tree['feature'][node]]}\n<= {tree['threshold'][node]:.4g} ?"
            for child, word in ((left, "yes"), (right, "no")):
                cx, cd = places[child]
                ax.add_patch(FancyArrowPatch((x, -d - 0.18), (cx, -cd + 0.22),
                                             arrowstyle="-|>", mutation_scale=12, color="0.3"))
                ax.text((x + cx) / 2, -(d + cd) / 2, word, fontsize=8, ha="center",
                        color="0.3", backgroundcolor="white")
        ax.text(x, -d, label, ha="center", va="center", fontsize=9,
                bbox={**box, "facecolor": face})
    ax.set_xlim(-0.6, width - 0.4)
    ax.set_ylim(-depth - 0.5, 0.5)
    ax.axis("off")
    training, metrics = doc["training"], doc["metrics"]
    sources = ", ".join(src["path"] for src in doc["sources"])
    fig.suptitle(f"{policy.name}: {doc['footprint']['nodes']} nodes, "
                 f"{doc['footprint']['leaves']} leaves, depth {doc['footprint']['depth']} "
                 f"(a leaf: its class, then its {' / '.join(classes)} training instances)",
                 fontsize=9)
    text.axis("off")
    text.text(0.0, 0.95, "\n".join([
        "as WEKA prints a J48 tree:", "", tree_rules(doc), "",
        f"features: {doc['feature_set']}", f"mined from {sources}",
        f"{training['instances']} instances ({training['actions']} clicks)",
        f"cross-validation {metrics['cross_validation']['correct_pct']:.1f} % correct",
        f"minimum action range {metrics['min_action_range_cm']:.1f} cm"]),
        va="top", family="monospace", fontsize=8.5)
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def node(ax: Axes, x: float, y: float, label: str, face: str, w: float = 2.4,
         h: float = 0.7) -> None:
    """A process box centred at (x, y)."""
    ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.05",
                                facecolor=face, edgecolor="0.25", lw=1))
    ax.text(x, y, label, ha="center", va="center", fontsize=8)


def vertical(ax: Axes, x: float, y0: float, y1: float, label: str, colour: str,
             side: str) -> None:
    """An arrow from (x, y0) to (x, y1), its label beside it (``side``: left or right)."""
    ax.add_patch(FancyArrowPatch((x, y0), (x, y1), arrowstyle="-|>", mutation_scale=11,
                                 color=colour, lw=1.1))
    ax.text(x + (-0.08 if side == "left" else 0.08), (y0 + y1) / 2, label, fontsize=6.5,
            ha="right" if side == "left" else "left", va="center", color=colour)


WORLD, AGENT, READER, ROBOT = "#fde9c9", "#dbe5f1", "#e2efda", "#eeeeee"
HEARS, SAYS = "#b45f06", "#1f4e79"


def processes(out: Path) -> None:
    """One host, as ``clickswarm play`` runs a game: the world is the game's router, so
    every key goes through it; each process above or below it hears (orange) and says
    (blue) the keys beside its arrows."""
    fig, ax = plt.subplots(figsize=(12.5, 7.2))
    ax.set_xlim(0, 12.5)
    ax.set_ylim(0, 7.2)
    ax.axis("off")
    bar_y0, bar_y1 = 3.2, 4.0
    ax.add_patch(FancyBboxPatch((0.25, bar_y0), 12.0, bar_y1 - bar_y0,
                                boxstyle="round,pad=0.05", facecolor=WORLD, edgecolor="0.25"))
    ax.text(6.25, (bar_y0 + bar_y1) / 2, "\n".join([
        "clickswarm world: the clock, the relay of each robot's tick, the auctioneer, the "
        "referee; in `play` also the game's zenoh router",
        "(tcp/127.0.0.1:PORT), so every key here goes through it. It hears robot/*/state, row, "
        "pose, cmd, fleet/cmd, auction/bid/*, */status, alive/**;",
        "it says clock, robot/<id>/@tick, auction/announce, auction/award, event"]),
        ha="center", va="center", fontsize=8)
    top = [(1.6, "clickswarm agent --id r1\n(planner, policy, drive sim)", AGENT,
            "robot/r1/@tick\nauction/*\nevent", "robot/r1/state\npath, row\nauction/bid/r1\nevent"),
           (4.8, "clickswarm agent --id r2\n(planner, policy, drive sim)", AGENT,
            "robot/r2/@tick\nauction/*\nevent", "robot/r2/state\npath, row\nauction/bid/r2\nevent"),
           (8.0, "clickswarm agent --id r3\n(drive ros2:/r3)", AGENT,
            "robot/r3/@tick\nauction/*\nevent, odom", "robot/r3/state\npath, row\nauction/bid/r3\n"
            "event, cmd_vel"),
           (11.1, "clickswarm ros2-robot\n(or a real base) /r3", ROBOT, "cmd_vel", "odom")]
    for x, label, face, hears, says in top:
        node(ax, x, 6.1, label, face)
        vertical(ax, x - 0.35, bar_y1 + 0.05, 5.72, hears, HEARS, "left")
        vertical(ax, x + 0.35, 5.72, bar_y1 + 0.05, says, SAYS, "right")
    bottom = [(1.6, "clickswarm record\n(.rrd; a live viewer)",
               "clickswarm/<s>/**\nalive/**", "recorder/status"),
              (4.8, "clickswarm operator\n(web console or scripted)",
               "clock, event\nrobot/*/state\nrobot/*/pose, path", "robot/<id>/cmd\nfleet/cmd\n"
               "operator/<op>/status"),
              (8.0, "clickswarm tracker\n(the camera grid)", "robot/*/state\nevent\n"
               "alive/agent/*", "robot/<id>/pose\ntracker/status"),
              (11.1, "clickswarm cmd, echo, list\n(a shell)", "cmd: clock,\nrobot/*/state\n"
               "echo: KEY_EXPR", "cmd:\nrobot/<id>/cmd\nfleet/cmd")]
    for x, label, hears, says in bottom:
        node(ax, x, 0.9, label, READER)
        vertical(ax, x - 0.35, bar_y0 - 0.05, 1.28, hears, HEARS, "left")
        vertical(ax, x + 0.35, 1.28, bar_y0 - 0.05, says, SAYS, "right")
    ax.text(6.25, 7.0, "the processes of one game on one host (clickswarm play); keys are "
            "under clickswarm/<session>/ (cmd_vel and odom: the ROS 2 wire, outside it)",
            ha="center", fontsize=9)
    ax.text(6.25, 0.1, "orange: what a process hears; blue: what it says. The world, the "
            "recorder, operators, tracker and tools hear through one subscriber on "
            "clickswarm/**,\nfiltered in the process; an agent hears its robot/<id>/@tick, "
            "auction/* and event. Every process holds a liveliness token alive/<role>/<id>.",
            ha="center", fontsize=7, color="0.3")
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def link(ax: Axes, points: Sequence[tuple[float, float]], label: str, at: int) -> None:
    """A line through ``points`` with an arrow head at both ends, labelled on segment
    ``at``."""
    xs, ys = zip(*points, strict=True)
    ax.plot(xs, ys, color=HEARS, lw=1.3)
    for (xa, ya), (xb, yb) in ((points[1], points[0]), (points[-2], points[-1])):
        ax.add_patch(FancyArrowPatch((xa, ya), (xb, yb), arrowstyle="-|>", mutation_scale=12,
                                     color=HEARS, lw=0))
    (xa, ya), (xb, yb) = points[at], points[at + 1]
    ax.text((xa + xb) / 2, (ya + yb) / 2 + 0.08, label, ha="center", va="bottom", fontsize=7,
            color=HEARS)


def routers(out: Path) -> None:
    """Several hosts: a router on each, every process on its own host's router."""
    fig, ax = plt.subplots(figsize=(12.5, 6.0))
    ax.set_xlim(0, 12.5)
    ax.set_ylim(0, 6.0)
    ax.axis("off")
    hosts = [(0.2, "host 1: the lab PC", "clickswarm router\n--listen tcp/0.0.0.0:7447\n"
              "(usrpwd or mTLS)", ["clickswarm world", "clickswarm record",
                                   "clickswarm operator"]),
             (4.35, "host 2: a robot", "clickswarm router (or rmw_zenohd)\n--listen "
              "tcp/127.0.0.1:7447\n--connect tcp/HOST1:7447", ["clickswarm agent --id r1",
                                                               "ROS 2 base /tb1"]),
             (8.5, "host 3", "clickswarm router\n--listen tcp/127.0.0.1:7447\n--connect "
              "tcp/HOST1:7447", ["clickswarm agent --id r2", "clickswarm agent --id r3"])]
    for x0, title, router, procs in hosts:
        ax.add_patch(FancyBboxPatch((x0, 0.2), 3.8, 3.9, boxstyle="round,pad=0.05",
                                    facecolor="none", edgecolor="0.55", ls="--"))
        ax.text(x0 + 0.1, 3.98, title, fontsize=9, va="top")
        node(ax, x0 + 1.9, 3.15, router, WORLD, w=3.3, h=0.75)
        spine = x0 + 0.45
        ax.plot([spine, spine], [2.75, 2.3 - 0.75 * (len(procs) - 1)], color="0.35", lw=1)
        for k, proc in enumerate(procs):
            y = 2.3 - 0.75 * k
            node(ax, x0 + 2.15, y, proc, AGENT if "agent" in proc else READER, w=2.7, h=0.5)
            ax.plot([spine, x0 + 0.8], [y, y], color="0.35", lw=1)
        ax.text(spine + 0.06, 2.62, "tcp/127.0.0.1:7447 (loopback)", fontsize=6.5,
                color="0.35")
    r1 = 0.2 + 1.9
    link(ax, [(4.35 + 1.9, 3.55), (4.35 + 1.9, 4.45), (r1 + 0.3, 4.45), (r1 + 0.3, 3.55)],
         "host 2 -> host 1: tcp/HOST1:7447 or tls/HOST1:7447", 1)
    link(ax, [(8.5 + 1.9, 3.55), (8.5 + 1.9, 5.0), (r1 - 0.3, 5.0), (r1 - 0.3, 3.55)],
         "host 3 -> host 1, with the team's credentials (--zenoh-config)", 1)
    ax.text(6.25, 5.75, "several hosts: a router per host, on loopback, connected to the main "
            "router; every process connects to its own host's router", ha="center", fontsize=9)
    ax.text(6.25, 5.45, "a cut cable is then one dead link for the main router to close, "
            "however many processes run behind it", ha="center", fontsize=8, color="0.35")
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=HERE, help="folder (default: docs/)")
    parser.add_argument("--tree", type=Path, default=TREE, help="a policy.json to draw")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    configurations(args.out / "configurations.png")
    tracker_grid(args.out / "tracker_grid.png")
    mined_tree(args.tree, args.out / "mined_tree.png")
    processes(args.out / "processes.png")
    routers(args.out / "routers.png")
    for name in ("configurations", "tracker_grid", "mined_tree", "processes", "routers"):
        print(args.out / f"{name}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
