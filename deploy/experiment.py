"""``clickswarm experiment``: compare collision-avoidance policies over many games (paper, 4-5).

Every (condition, configuration, seed) is one lockstep game run through
:func:`swarm.launch.play` (router, world and one process per robot). The
games' summaries go to ``games.csv`` and ``games.json``; ``tables.md`` has the
form of the paper's Tables 2 and 3 (number of pauses, total pause time and
average pause time = total / number, as "mean (sd)" over games, plus
collisions, mission time and mission completion); ``trajectories_<config>.png``
has the form of Figs. 4 and 6 (one panel per condition: walls, interest points
as red X's, start squares, each robot's path from the first game's recording).

A condition is a team policy spec, optionally with a label, ``LABEL:=SPEC``:

- ``fixed`` -> ``all-fixed``, ``mined:FILE`` -> ``all-mined``, ``ttc`` -> ``ttc``;
- per robot, ``r1=mined:FILE,r2=fixed`` (robots not named get ``none``, as in
  ``clickswarm play``); ``*=POLICY`` names every other robot, so
  ``r1=mined:FILE,*=fixed`` is the paper's condition (b) in any configuration.
  A mined and a fixed team is ``one-of-each``; otherwise the label lists the
  policies (``mixed-fixed-ttc``).

Team metrics of a game sum over its robots (the paper's Table 3 counts both
robots' pauses); ``games.csv`` also has every robot's own figures.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import logging
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

DEFAULT_CONFIGS = ("A", "C", "D", "intersect", "close")
LABEL_SEP = ":="
CORE_COLUMNS = ("condition", "spec", "config", "seed", "status", "mission_complete",
                "sim_time_s", "wall_time_s", "collisions", "min_pair_distance_m", "pauses",
                "pause_time_s", "average_pause_s", "rrd")
ROBOT_FIELDS = ("policy", "pauses", "pause_time_s", "path_length_m", "visited", "lost")


@dataclass(frozen=True)
class Condition:
    """A named team policy spec (``spec`` may hold ``*=POLICY``)."""

    label: str
    spec: str

    def team(self, robots: Sequence[str]) -> str:
        """The spec as ``clickswarm play --policy`` takes it, for these robots."""
        if "=" not in self.spec:
            return self.spec
        named, default = [], None
        for part in self.spec.split(","):
            robot, _, policy = part.partition("=")
            if robot.strip() == "*":
                default = policy.strip()
            else:
                named.append((robot.strip(), policy.strip()))
        given = {r for r, _ in named}
        if default is not None:
            named += [(r, default) for r in robots if r not in given]
        return ",".join(f"{r}={p}" for r, p in named)


def _kind(policy: str) -> str:
    return "mined" if policy.startswith("mined:") else policy


def default_label(spec: str) -> str:
    """``fixed`` -> all-fixed, ``mined:F`` -> all-mined, ``ttc`` -> ttc, mined + fixed ->
    one-of-each."""
    if "=" not in spec:
        kinds = {_kind(spec)}
    else:
        kinds = {_kind(part.partition("=")[2].strip()) for part in spec.split(",")}
    if kinds == {"ttc"}:
        return "ttc"
    if len(kinds) == 1:
        return f"all-{kinds.pop()}"
    if kinds == {"mined", "fixed"}:
        return "one-of-each"
    return "mixed-" + "-".join(sorted(kinds))


def parse_conditions(text: str) -> list[Condition]:
    """``SPEC[;SPEC...]``, each ``SPEC`` or ``LABEL:=SPEC``; ValueError says what is wrong."""
    conditions = []
    for raw in text.split(";"):
        raw = raw.strip()
        if not raw:
            continue
        label, sep, spec = raw.partition(LABEL_SEP)
        if not sep:
            label, spec = "", raw
        label, spec = label.strip(), spec.strip()
        if not spec:
            raise ValueError(f"--policies: condition {raw!r} has no policy spec")
        for part in spec.split(",") if "=" in spec else []:
            if "=" not in part or not part.partition("=")[2].strip():
                raise ValueError(f"--policies: {part!r} in {spec!r} is not ROBOT=POLICY "
                                 "(or *=POLICY)")
        conditions.append(Condition(label or default_label(spec), spec))
    if not conditions:
        raise ValueError("--policies is empty; expected SPEC[;SPEC...], e.g. 'fixed;mined:p.json'")
    labels = [c.label for c in conditions]
    for label in labels:
        if labels.count(label) > 1:
            raise ValueError(f"--policies: two conditions are named {label!r}; give each a "
                             f"label, LABEL{LABEL_SEP}SPEC")
    return conditions


def check_plan(conditions: Sequence[Condition], configs: Sequence[str]) -> dict[str, list[str]]:
    """Load every configuration and check every condition's team spec against it, before any
    game runs; returns each configuration's robot ids."""
    from swarm import policies
    from swarm.arena import load_game

    robots = {}
    for config in configs:
        robots[config] = [r.id for r in load_game(config).robots]
        for c in conditions:
            try:
                policies.parse_team(c.team(robots[config]), robots[config])
            except ValueError as exc:
                raise ValueError(f"condition {c.label} on config {config}: {exc}") from None
    return robots


def team_row(condition: Condition, config: str, seed: int, summary: dict[str, Any] | None,
             rrd: str, error: str = "") -> dict[str, Any]:
    """One games.csv row: the game's team metrics and each robot's own."""
    row: dict[str, Any] = {"condition": condition.label, "spec": condition.spec,
                           "config": config, "seed": seed, "rrd": rrd}
    if summary is None:
        return {**row, "status": f"error: {error}"}
    robots = summary["robots"]
    pauses = sum(int(r["pauses"]) for r in robots.values())
    total = round(sum(float(r["pause_time_s"]) for r in robots.values()), 3)
    row.update(status="ok", mission_complete=bool(summary["mission_complete"]),
               sim_time_s=summary["sim_time_s"], wall_time_s=summary["wall_time_s"],
               collisions=int(summary["collisions"]),
               min_pair_distance_m=summary["min_pair_distance_m"], pauses=pauses,
               pause_time_s=total, average_pause_s=round(total / pauses, 3) if pauses else 0.0)
    for rid, r in robots.items():
        for f in ROBOT_FIELDS:
            value = r.get(f)
            row[f"{rid}_{f}"] = " ".join(value) if isinstance(value, list) else value
    return row


# --- tables ---------------------------------------------------------------------------------

def mean_sd(values: Sequence[float]) -> str:
    """The paper's "mean (sd)" (sample sd; 0.00 for one game; "-" for none)."""
    if not values:
        return "-"
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.fmean(values):.2f} ({sd:.2f})"


def cell_stats(rows: Sequence[dict[str, Any]]) -> dict[str, str]:
    """Every table cell for the games of one condition on one configuration."""
    ok = [r for r in rows if r["status"] == "ok"]
    pauses = [float(r["pauses"]) for r in ok]
    totals = [float(r["pause_time_s"]) for r in ok]
    per_game = [float(r["average_pause_s"]) for r in ok if int(r["pauses"]) > 0]
    mean_pauses = statistics.fmean(pauses) if pauses else 0.0
    ratio = f"{statistics.fmean(totals) / mean_pauses:.2f}" if mean_pauses > 0 else "-"
    done = [float(r["sim_time_s"]) for r in ok if r["mission_complete"]]
    collisions = [float(r["collisions"]) for r in ok]
    failed = len(rows) - len(ok)
    return {
        "number of pauses": mean_sd(pauses),
        "total pause time (s)": mean_sd(totals),
        "average pause time (s) = total / number": ratio,
        "average pause time per game (s)": mean_sd(per_game),
        "collisions": f"{mean_sd(collisions)}, {int(sum(collisions))} in all",
        "games with a collision": f"{sum(1 for c in collisions if c > 0)}/{len(ok)}",
        "mission time (s), completed games": mean_sd(done),
        "mission completed": f"{len(done)}/{len(rows)}" + (f" ({failed} failed)" if failed
                                                           else ""),
    }


def tables_markdown(rows: Sequence[dict[str, Any]], conditions: Sequence[Condition],
                    configs: Sequence[str], games: int) -> str:
    """tables.md: Tables 2 and 3 of the paper, one row per metric and condition."""
    cells = {(c.label, k): cell_stats([r for r in rows if r["condition"] == c.label
                                       and r["config"] == k])
             for c in conditions for k in configs}
    metrics = list(next(iter(cells.values())).keys())
    lines = ["# Policy comparison (the form of the paper's Tables 2 and 3)", "",
             f"{games} game(s) per condition and configuration (seeds "
             f"{min(int(r['seed']) for r in rows)}..{max(int(r['seed']) for r in rows)}), "
             "lockstep, one process per robot. Each cell is mean (standard deviation) over "
             "games of the team's figures (summed over its robots); average pause time is "
             "mean total pause time / mean number of pauses, as in the paper.", "",
             "Conditions:", ""]
    lines += [f"- **{c.label}**: `{c.spec}`" for c in conditions]
    lines += ["", "| metric | condition | " + " | ".join(configs) + " |",
              "|---|---|" + "---|" * len(configs)]
    for m in metrics:
        lines.append(f"| **{m}** |" + " |" * (len(configs) + 1))
        for c in conditions:
            lines.append(f"| | {c.label} | "
                         + " | ".join(cells[(c.label, k)][m] for k in configs) + " |")
    lines += ["", *by_policy_markdown(rows, conditions, configs)]
    return "\n".join(lines)


def kind_totals(row: dict[str, Any]) -> dict[str, tuple[int, float]]:
    """A game's (pauses, pause time) summed over the robots of each policy kind."""
    out: dict[str, tuple[int, float]] = {}
    for key, policy in row.items():
        if key.endswith("_policy") and policy:
            rid = key.removesuffix("_policy")
            n, t = out.get(_kind(str(policy)), (0, 0.0))
            out[_kind(str(policy))] = (n + int(row[f"{rid}_pauses"]),
                                       t + float(row[f"{rid}_pause_time_s"]))
    return out


def by_policy_markdown(rows: Sequence[dict[str, Any]], conditions: Sequence[Condition],
                       configs: Sequence[str]) -> list[str]:
    """Pauses of the robots of each policy within a mixed condition (the paper's Table 2 counts
    the mined robot's pauses)."""
    mixed = [c for c in conditions
             if len({k for r in rows if r["condition"] == c.label and r["status"] == "ok"
                     for k in kind_totals(r)}) > 1]
    if not mixed:
        return []
    lines = ["## Pauses by the robots of each policy, in mixed conditions", "",
             "Number of pauses / total pause time (s), mean (sd) over games, summed over "
             "the robots of that policy.", "",
             "| condition | robots | " + " | ".join(configs) + " |",
             "|---|---|" + "---|" * len(configs)]
    for c in mixed:
        games = [r for r in rows if r["condition"] == c.label and r["status"] == "ok"]
        for kind in sorted({k for r in games for k in kind_totals(r)}):
            cells = []
            for config in configs:
                got = [kind_totals(r).get(kind, (0, 0.0)) for r in games
                       if r["config"] == config]
                cells.append(f"{mean_sd([float(n) for n, _ in got])} / "
                             f"{mean_sd([t for _, t in got])}")
            lines.append(f"| {c.label} | {kind} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


# --- plots ----------------------------------------------------------------------------------

def read_paths(rrd: str | Path) -> dict[str, list[tuple[float, float]]]:
    """Each robot's path from a recording: its truth poses (or tracked poses, if no truth)."""
    from swarm import messages
    from swarm import rrd as rrd_reader

    truth: dict[str, list[tuple[float, float]]] = {}
    pose: dict[str, list[tuple[float, float]]] = {}
    for key, msg in rrd_reader.read_messages(rrd):
        if isinstance(msg, messages.Pose):
            into = truth if key.endswith("/truth") else pose
            into.setdefault(msg.robot, []).append((msg.x_m, msg.y_m))
    return {r: truth.get(r) or pose.get(r, []) for r in sorted({*truth, *pose})}


POLICY_COLOURS = {"mined": "c", "fixed": "tab:blue", "ttc": "tab:green", "none": "tab:gray"}
ROBOT_STYLES = ("-", "--", ":", "-.")


def plot_config(config: str, panels: Sequence[tuple[str, dict[str, str], str | None]],
                out: Path) -> None:
    """One figure for a configuration: a panel per (label, robot policies, recording)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarm.arena import load_game

    game = load_game(config)
    a = game.arena
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False)
    for ax, (label, team, rrd) in zip(axes[0], panels, strict=True):
        for w in a.walls:
            ax.plot([w.x0, w.x1], [w.y0, w.y1], color="k", lw=2.5, solid_capstyle="butt")
        for p in game.points:
            ax.plot(p.x_m, p.y_m, "x", color="red", ms=8, mew=2)
        for r in game.robots:
            ax.plot(r.x_m, r.y_m, "s", mfc="none", mec="k", ms=10)
        paths = read_paths(rrd) if rrd else {}
        for i, (rid, path) in enumerate(paths.items()):
            if not path:
                continue
            kind = _kind(team.get(rid, "none"))
            xs, ys = zip(*path, strict=True)
            ax.plot(xs, ys, ROBOT_STYLES[i % len(ROBOT_STYLES)],
                    color=POLICY_COLOURS.get(kind, "tab:purple"), lw=1.4, label=f"{rid} ({kind})")
        ax.set_title(f"{config}: {label}" + ("" if rrd else " (no recording)"), fontsize=10)
        ax.set_xlim(-0.05, a.width_m + 0.05)
        ax.set_ylim(-0.05, a.height_m + 0.05)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        if paths:
            ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)


# --- the run --------------------------------------------------------------------------------

@dataclass(frozen=True)
class ExperimentResult:
    rows: list[dict[str, Any]]
    tables: str
    plots: list[Path]
    wall_time_s: float


def run_experiment(conditions: Sequence[Condition], configs: Sequence[str], games: int,
                   out: Path, seed_base: int = 1, record: bool = True,
                   max_sim_time_s: float = 600.0,
                   progress: str | None = None) -> ExperimentResult:
    """Run every (condition, config, seed) game; write games.csv/json, tables.md and plots.
    ``progress``: show it on stderr under this name (a bar on a terminal)."""
    from swarm import policies
    from swarm.launch import PlayOptions, play
    from swarm.progress import Progress

    if games < 1:
        raise ValueError(f"--games is {games}, expected at least 1")
    robots = check_plan(conditions, configs)
    out.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    rows: list[dict[str, Any]] = []
    docs: list[dict[str, Any]] = []
    first_rrd: dict[tuple[str, str], str | None] = {}
    total = len(conditions) * len(configs) * games
    bar = Progress(total, progress or "", unit="game", quiet=progress is None)
    with tempfile.TemporaryDirectory(prefix="clickswarm-experiment-") as tmp, bar:
        for c in conditions:
            for config in configs:
                team = c.team(robots[config])
                for seed in range(seed_base, seed_base + games):
                    name = f"{c.label}_{config}_{seed}.rrd"
                    rrd = (out / "rrd" / name if record
                           else Path(tmp) / name if seed == seed_base else None)
                    if rrd is not None:
                        rrd.parent.mkdir(parents=True, exist_ok=True)
                    summary, error = None, ""
                    launcher_lines = io.StringIO()
                    try:
                        with contextlib.redirect_stderr(launcher_lines):
                                summary = play(PlayOptions(
                                config=config, policy=team, seed=seed, mode="lockstep",
                                max_sim_time_s=max_sim_time_s, record=str(rrd) if rrd else None))
                    except (RuntimeError, TimeoutError) as exc:
                        error = str(exc)
                        log.warning("%s %s seed %d failed: %s; launcher said:\n%s", c.label,
                                    config, seed, exc, launcher_lines.getvalue())
                    shown = str(rrd.relative_to(out)) if record and rrd else ""
                    row = team_row(c, config, seed, summary, shown, error)
                    rows.append(row)
                    docs.append({"condition": c.label, "spec": c.spec, "team": team,
                                 "config": config, "seed": seed, "rrd": shown,
                                 "summary": summary, "error": error or None})
                    if seed == seed_base:
                        first_rrd[(c.label, config)] = (str(rrd) if rrd and summary
                                                        and rrd.exists() else None)
                    bar.done(_progress_line(row))
        _write_games(out, rows, docs)
        tables = tables_markdown(rows, conditions, configs, games)
        (out / "tables.md").write_text(tables, encoding="utf-8")
        plots = []
        for config in configs:
            panels = [(c.label, policies.parse_team(c.team(robots[config]), robots[config]),
                       first_rrd.get((c.label, config))) for c in conditions]
            path = out / f"trajectories_{config}.png"
            plot_config(config, panels, path)
            plots.append(path)
    return ExperimentResult(rows, tables, plots, time.monotonic() - start)


def _progress_line(row: dict[str, Any]) -> str:
    head = f"{row['condition']} {row['config']} seed {row['seed']}: "
    if row["status"] != "ok":
        return head + row["status"]
    done = "" if row["mission_complete"] else ", mission NOT complete"
    return (head + f"{row['collisions']} collisions, {row['pauses']} pauses "
            f"({row['pause_time_s']:.1f} s), {row['sim_time_s']} sim s{done}")


def _write_games(out: Path, rows: list[dict[str, Any]], docs: list[dict[str, Any]]) -> None:
    extra = sorted({k for r in rows for k in r} - set(CORE_COLUMNS))
    with (out / "games.csv").open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=[*CORE_COLUMNS, *extra], restval="")
        writer.writeheader()
        writer.writerows(rows)
    (out / "games.json").write_text(json.dumps(docs, indent=1) + "\n", encoding="utf-8")


def parse_number(flag: str, text: str, kind: type = int, minimum: float | None = None) -> Any:
    """A flag's value checked here, so a bad one is a one-line error (exit 2)."""
    try:
        value = kind(text)
    except ValueError:
        raise ValueError(f"{flag} is {text!r}, expected a {'whole ' if kind is int else ''}"
                         "number") from None
    if not math.isfinite(value) or (minimum is not None and value < minimum):
        raise ValueError(f"{flag} is {text}, expected at least {minimum}")
    return value


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "experiment", help="compare policies over many lockstep games (Tables 2-3, Figs. 4, 6)",
        description="Run every condition on every configuration for --games seeds, in lockstep "
                    "with one process per robot, and write games.csv, games.json, tables.md, "
                    "trajectories_<config>.png and (with --record) rrd/*.rrd into --out.")
    p.add_argument("--policies", required=True, metavar="SPEC[;SPEC...]",
                   help="conditions, ';'-separated; each a team spec (fixed, ttc, mined:FILE, "
                   "r1=mined:FILE,*=fixed) optionally labelled LABEL:=SPEC")
    p.add_argument("--configs", default=",".join(DEFAULT_CONFIGS),
                   help="comma-separated configurations (default A,C,D,intersect,close)")
    p.add_argument("--games", default="15", help="games (seeds) per condition and "
                   "configuration (default 15)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--seed-base", default="1", help="first seed (default 1)")
    p.add_argument("--record", action=argparse.BooleanOptionalAction, default=True,
                   help="keep a .rrd per game in OUT/rrd/ (default on; without it only the "
                   "first game per cell is recorded, to a temporary file, for the plots)")
    p.add_argument("--max-sim-time", default="600",
                   help="end a game at S sim s (default 600)")
    p.set_defaults(func=run_experiment_command)


def parse_configs(text: str) -> list[str]:
    configs = [c.strip() for c in text.split(",") if c.strip()]
    if not configs:
        raise ValueError("--configs is empty; expected e.g. A,C,D,intersect,close")
    if len(set(configs)) != len(configs):
        raise ValueError(f"--configs {text!r} names a configuration twice")
    return configs


def run_experiment_command(args: argparse.Namespace) -> int:
    games = parse_number("--games", args.games, int, 1)
    seed_base = parse_number("--seed-base", args.seed_base, int, 0)
    max_sim_time = parse_number("--max-sim-time", args.max_sim_time, float, 1.0)
    conditions = parse_conditions(args.policies)
    configs = parse_configs(args.configs)
    result = run_experiment(conditions, configs, games, args.out, seed_base, args.record,
                            max_sim_time, progress="experiment")
    print(result.tables)
    print(f"experiment: {len(result.rows)} games in {result.wall_time_s:.1f} s -> {args.out}",
          file=sys.stderr)
    return 0
