"""``clickswarm experiment``: compare collision-avoidance policies over many games (paper, 4-5).

Every (condition, configuration, seed) is one lockstep game run through
:func:`swarm.launch.play` (router, world and one process per robot). The
games' summaries go to ``games.csv`` and ``games.json``; ``tables.md`` has the
form of the paper's Tables 2 and 3 (:mod:`deploy.tables`);
``trajectories_<config>.png`` the form of Figs. 4 and 6 (:mod:`deploy.plots`).
Conditions and their labels are :mod:`deploy.conditions`. This module runs the
games and writes the files; the CLI is at its end.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import logging
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deploy.conditions import (
    DEFAULT_CONFIGS,
    Condition,
    check_plan,
    paper_conditions,
    parse_conditions,
    parse_configs,
)
from deploy.players import Pairing, RecordedGame, pair_players, read_player_games
from deploy.plots import COMPARISON_PNG, comparison_figure, plot_config
from deploy.tables import CORE_COLUMNS, tables_markdown, team_row

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExperimentResult:
    rows: list[dict[str, Any]]
    tables: str
    plots: list[Path]  # the comparison figure, then one trajectory figure per configuration
    wall_time_s: float
    conditions: list[Condition]  # as run: the given ones, then those the paper's tables need
    pairings: list[Pairing]


@dataclass(frozen=True)
class Plan:
    """What an experiment will do, checked before any game runs."""

    conditions: list[Condition]
    robots: dict[str, list[str]]  # each configuration's robot ids
    recorded: dict[str, list[RecordedGame]]  # a player:FILE condition's games
    pairings: list[Pairing]


def plan_experiment(conditions: Sequence[Condition], configs: Sequence[str],
                    paper_tables: bool = True) -> Plan:
    """Check every condition, read recorded players' games, pair players with the policies
    mined from them and (``paper_tables``) add the conditions Tables 2 and 3 need."""
    robots = check_plan(conditions, configs)
    recorded = {c.label: read_player_games(c, configs) for c in conditions if c.recordings}
    pairings = pair_players(conditions, recorded)
    added: list[Condition] = []
    if paper_tables:
        played = {label: tuple(k for k in configs if any(g.config == k for g in games))
                  for label, games in recorded.items()}
        added = paper_conditions(conditions, configs, [
            (x.player, x.mined, played.get(x.player.label, x.player.configs)) for x in pairings])
        for c in added:
            log.info("experiment: the paper's tables need %s (%s) on %s; added", c.label, c.spec,
                     ", ".join(c.configs or configs))
    return Plan([*conditions, *added], robots, recorded, pairings)


def play_game(c: Condition, config: str, seed: int, team: str, rrd: Path | None,
              max_sim_time_s: float) -> tuple[dict[str, Any] | None, str]:
    """One lockstep game (the scripted player clicking, for a player condition); returns
    (summary, "") or (None, what failed)."""
    from swarm.launch import PlayOptions, play

    launcher_lines = io.StringIO()
    try:
        with contextlib.redirect_stderr(launcher_lines):
            return play(PlayOptions(
                config=config, policy=team, seed=seed, mode="lockstep",
                max_sim_time_s=max_sim_time_s, record=str(rrd) if rrd else None,
                operator=f"scripted:{c.persona}" if c.persona else None)), ""
    except (RuntimeError, TimeoutError) as exc:
        log.warning("%s %s seed %d failed: %s; launcher said:\n%s", c.label, config, seed, exc,
                    launcher_lines.getvalue())
        return None, str(exc)


def run_experiment(conditions: Sequence[Condition], configs: Sequence[str], games: int,
                   out: Path, seed_base: int = 1, record: bool = True,
                   max_sim_time_s: float = 600.0,
                   progress: str | None = None,
                   paper_tables: bool = True) -> ExperimentResult:
    """Run every (condition, config, seed) game; write games.csv/json, tables.md and plots.
    ``progress``: show it on stderr under this name (a bar on a terminal)."""
    from swarm import policies
    from swarm.progress import Progress

    if games < 1:
        raise ValueError(f"--games is {games}, expected at least 1")
    plan = plan_experiment(conditions, configs, paper_tables)
    out.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    rows: list[dict[str, Any]] = []
    docs: list[dict[str, Any]] = []
    first_rrd: dict[tuple[str, str], str | None] = {}
    runs = [(c, k, seed) for c in plan.conditions if not c.recordings
            for k in configs if c.runs_on(k) for seed in range(seed_base, seed_base + games)]

    def keep(c: Condition, config: str, seed: int, team: str, summary: dict[str, Any] | None,
             shown: str, error: str = "") -> dict[str, Any]:
        row = team_row(c, config, seed, summary, shown, error)
        rows.append(row)
        docs.append({"condition": c.label, "spec": c.spec, "team": team, "config": config,
                     "seed": seed, "rrd": shown, "summary": summary, "error": error or None})
        return row

    for c in plan.conditions:
        for g in plan.recorded.get(c.label, []):
            keep(c, g.config, g.seed, "recorded", g.summary, str(g.path))
            first_rrd.setdefault((c.label, g.config), str(g.path))
    bar = Progress(len(runs), progress or "", unit="game", quiet=progress is None)
    with tempfile.TemporaryDirectory(prefix="clickswarm-experiment-") as tmp, bar:
        for c, config, seed in runs:
            team = c.team(plan.robots[config])
            name = f"{c.label}_{config}_{seed}.rrd"
            rrd = (out / "rrd" / name if record
                   else Path(tmp) / name if seed == seed_base else None)
            if rrd is not None:
                rrd.parent.mkdir(parents=True, exist_ok=True)
            summary, error = play_game(c, config, seed, team, rrd, max_sim_time_s)
            row = keep(c, config, seed, team, summary,
                       str(rrd.relative_to(out)) if record and rrd else "", error)
            if seed == seed_base:
                first_rrd[(c.label, config)] = (str(rrd) if rrd and summary and rrd.exists()
                                                else None)
            bar.done(_progress_line(row))
        _write_games(out, rows, docs)
        tables = tables_markdown(rows, plan.conditions, configs, games, plan.pairings)
        (out / "tables.md").write_text(tables, encoding="utf-8")
        plots = [out / COMPARISON_PNG]
        comparison_figure(rows, plan.conditions, configs, plots[0])
        for config in configs:
            panels = [(c.label, policies.parse_team(c.team(plan.robots[config]),
                                                    plan.robots[config]),
                       first_rrd.get((c.label, config))) for c in plan.conditions
                      if (c.label, config) in first_rrd]
            if not panels:
                continue
            path = out / f"trajectories_{config}.png"
            plot_config(config, panels, path)
            plots.append(path)
    return ExperimentResult(rows, tables, plots, time.monotonic() - start, plan.conditions,
                            plan.pairings)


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
                    "comparison.png, trajectories_<config>.png and (with --record) rrd/*.rrd "
                    "into --out.")
    p.add_argument("--policies", required=True, metavar="SPEC[;SPEC...]",
                   help="conditions, ';'-separated; each a team spec (fixed, ttc, mined:FILE, "
                   "r1=mined:FILE,*=fixed) or a player (player:scripted:NAME, "
                   "player:FILE.rrd,...), optionally labelled LABEL:=SPEC")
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
    p.add_argument("--paper-conditions", action=argparse.BooleanOptionalAction, default=True,
                   help="add the conditions the paper's Tables 2 and 3 need and --policies "
                   "lacks: r1 alone on a player's mined policy, one of each on intersect and "
                   "close (default on)")
    p.set_defaults(func=run_experiment_command)


def run_experiment_command(args: argparse.Namespace) -> int:
    games = parse_number("--games", args.games, int, 1)
    seed_base = parse_number("--seed-base", args.seed_base, int, 0)
    max_sim_time = parse_number("--max-sim-time", args.max_sim_time, float, 1.0)
    conditions = parse_conditions(args.policies)
    configs = parse_configs(args.configs)
    result = run_experiment(conditions, configs, games, args.out, seed_base, args.record,
                            max_sim_time, progress="experiment",
                            paper_tables=args.paper_conditions)
    print(result.tables)
    print(f"experiment: {len(result.rows)} games in {result.wall_time_s:.1f} s -> {args.out}",
          file=sys.stderr)
    return 0
