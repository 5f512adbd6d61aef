"""``clickswarm experiment``: compare collision-avoidance policies over many games (paper, 4-5).

Every (condition, configuration, seed) is one lockstep game run through
:func:`swarm_launch.launch.play` (router, world and one process per robot): one after
another, ``--jobs N`` at once, or on a Dask cluster (:mod:`deploy.runner`). Each
finished game is stored at once in ``games.jsonl`` (:mod:`deploy.store`), so
``--resume`` plays only the missing ones. The games' summaries go to ``games.csv`` and
``games.json``; ``tables.md`` has the form of the paper's Tables 2 and 3 with 95 %
intervals and tests against ``fixed`` (:mod:`deploy.tables`, :mod:`deploy.stats`);
``comparison.png``, ``trajectories_<config>.png`` the form of Figs. 4 and 6 and one
``sweep_*.png`` per parameter swept (:mod:`deploy.plots`). Conditions and their labels
are :mod:`deploy.conditions`. This module plans the games, keeps them and writes the
files; the CLI is at its end.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import re
import secrets
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deploy import runner
from deploy.conditions import (
    DEFAULT_CONFIGS,
    Condition,
    check_plan,
    paper_conditions,
    parse_conditions,
    parse_configs,
)
from deploy.players import Pairing, RecordedGame, pair_players, read_player_games
from deploy.plots import COMPARISON_PNG, comparison_figure, plot_config, sweep_figures
from deploy.runner import GameTask, Played
from deploy.store import GAMES_JSONL, GameStore, Key, policy_of
from deploy.tables import CORE_COLUMNS, tables_markdown, team_row
from swarm import commandline
from swarm.options import check_speed

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExperimentResult:
    rows: list[dict[str, Any]]
    tables: str
    plots: list[Path]  # the comparison figure, then one trajectory figure per configuration
    wall_time_s: float
    conditions: list[Condition]  # as run: the given ones, then those the paper's tables need
    pairings: list[Pairing]
    played: int = 0  # games played by this run
    kept: int = 0  # games kept from games.jsonl (--resume)
    failed: int = 0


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


@dataclass(frozen=True)
class Run:
    """How to run the games: where, and whether to keep an earlier run's."""

    jobs: int = 1
    dask: str | None = None  # a Dask scheduler's address
    resume: bool = False
    speed: float | None = None  # realtime games at this many times real time; None: lockstep

    def mode(self) -> str:
        """As a game record says it: ``lockstep``, ``realtime x4``."""
        return "lockstep" if self.speed is None else f"realtime x{self.speed:g}"


def run_experiment(conditions: Sequence[Condition], configs: Sequence[str], games: int,
                   out: Path, seed_base: int = 1, record: bool = True,
                   max_sim_time_s: float = 600.0,
                   progress: str | None = None,
                   paper_tables: bool = True, run: Run | None = None) -> ExperimentResult:
    """Run every (condition, config, seed) game not kept in games.jsonl; write
    games.csv/json, tables.md and the plots. ``progress``: show it on stderr under this
    name (a bar on a terminal)."""
    from swarm.progress import Progress

    run = run or Run()
    if games < 1:
        raise ValueError(f"--games is {games}, expected at least 1")
    plan = plan_experiment(conditions, configs, paper_tables)
    if run.dask is not None:
        runner.connect_dask(run.dask).close()  # no dask, no scheduler: said before any game
    out.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    runs = [(c, k, seed) for c in plan.conditions if not c.recordings
            for k in configs if c.runs_on(k) for seed in range(seed_base, seed_base + games)]
    with GameStore(out / GAMES_JSONL, run.resume) as store:
        records, tasks = _to_play(plan, runs, store.kept, seed_base, record, max_sim_time_s,
                                  run)
        failed = 0
        with Progress(len(tasks), progress or "", unit="game", quiet=progress is None) as bar:
            for played in runner.games(tasks, out, run.jobs, run.dask):
                record_ = _record(played, records[_key(played.task)], out)
                store.append(record_)
                records[_key(played.task)] = record_
                row = team_row(_condition(plan, played.task.label), played.task.config,
                               played.task.seed, played.summary, record_["rrd"], played.error)
                failed += played.summary is None
                _report(bar, progress, row, played)
    rows, docs, first_rrd = _rows(plan, runs, records, out, seed_base)
    _write_games(out, rows, docs)
    tables = tables_markdown(rows, plan.conditions, configs, games, plan.pairings)
    (out / "tables.md").write_text(tables, encoding="utf-8")
    plots = _plot(out, rows, plan, configs, first_rrd)
    return ExperimentResult(rows, tables, plots, time.monotonic() - start, plan.conditions,
                            plan.pairings, len(tasks), len(runs) - len(tasks), failed)


def _key(task: GameTask) -> Key:
    return task.label, task.config, task.seed


def _condition(plan: Plan, label: str) -> Condition:
    return next(c for c in plan.conditions if c.label == label)


def file_stem(label: str) -> str:
    """A condition's label as part of a file name: ``all-fixed[range_cm=25]`` ->
    ``all-fixed_range_cm=25_``."""
    return re.sub(r"[^A-Za-z0-9_.=+-]", "_", label)


def _to_play(plan: Plan, runs: list[tuple[Condition, str, int]],
             kept: dict[Key, dict[str, Any]], seed_base: int, record: bool,
             max_sim_time_s: float, run: Run
             ) -> tuple[dict[Key, dict[str, Any]], list[GameTask]]:
    """The records of the games kept (played with the same policies, end and mode; not
    failed) and a task for each other game; one line per condition whose kept games are
    stale."""
    from swarm import policies

    records: dict[Key, dict[str, Any]] = {}
    tasks = []
    stale: dict[str, int] = {}
    token = secrets.token_hex(3)  # this run's sessions: games at once never hear each other
    hashes: dict[str, dict[str, str]] = {}
    for n, (c, config, seed) in enumerate(runs):
        team = c.team(plan.robots[config])
        robots = policies.parse_team(team, plan.robots[config])
        policy = hashes.setdefault(f"{team}|{config}", policy_of(robots, c.persona))
        fresh = {"condition": c.label, "spec": c.spec, "team": team, "config": config,
                 "seed": seed, "policy": policy, "max_sim_time_s": max_sim_time_s,
                 "mode": run.mode()}
        old = kept.get((c.label, config, seed))
        if old is not None and old.get("error") is None:
            if all(old.get(k, "lockstep" if k == "mode" else None) == fresh[k]
                   for k in ("policy", "max_sim_time_s", "mode")):
                records[(c.label, config, seed)] = old
                continue
            stale[c.label] = stale.get(c.label, 0) + 1
        records[(c.label, config, seed)] = fresh
        keep_rrd = record or seed == seed_base  # the first seed's draws the trajectories
        tasks.append(GameTask(c.label, config, seed, team, c.persona, max_sim_time_s,
                              f"exp-{token}-{n}",
                              f"{file_stem(c.label)}_{config}_{seed}.rrd" if keep_rrd
                              else None, speed=run.speed))
    for label, n in stale.items():
        log.warning("%s: %d game(s) in %s were played with another policy or "
                    "--max-sim-time or --mode than now (a policy file changed?); they are stale "
                    "and are played again", label, n, GAMES_JSONL)
    return records, tasks


def _record(played: Played, fresh: dict[str, Any], out: Path) -> dict[str, Any]:
    rrd = f"rrd/{played.task.rrd}" if played.task.rrd else ""
    return {**fresh, "rrd": rrd if rrd and (out / rrd).exists() else "",
            "summary": played.summary, "error": played.error or None}


def _report(bar: Any, progress: str | None, row: dict[str, Any], played: Played) -> None:
    """One line per game (a failed one's says why); the launcher's lines at debug level."""
    if played.summary is None:
        log.debug("%s %s seed %d: the launcher said:\n%s", played.task.label,
                  played.task.config, played.task.seed, played.said)
        if progress is None:
            log.warning("%s %s seed %d failed: %s", played.task.label, played.task.config,
                        played.task.seed, played.error)
    bar.done(_progress_line(row))


def _rows(plan: Plan, runs: list[tuple[Condition, str, int]],
          records: dict[Key, dict[str, Any]], out: Path, seed_base: int
          ) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[tuple[str, str], str | None]]:
    """games.csv rows and games.json documents, in the plan's order (wherever and whenever
    each game was played), and each cell's first recording for the trajectories."""
    rows: list[dict[str, Any]] = []
    docs: list[dict[str, Any]] = []
    first_rrd: dict[tuple[str, str], str | None] = {}

    def keep(c: Condition, config: str, seed: int, team: str, summary: dict[str, Any] | None,
             shown: str, error: str = "") -> None:
        rows.append(team_row(c, config, seed, summary, shown, error))
        docs.append({"condition": c.label, "spec": c.spec, "team": team, "config": config,
                     "seed": seed, "rrd": shown, "summary": summary, "error": error or None})

    for c in plan.conditions:
        for g in plan.recorded.get(c.label, []):
            keep(c, g.config, g.seed, "recorded", g.summary, str(g.path))
            first_rrd.setdefault((c.label, g.config), str(g.path))
    for c, config, seed in runs:
        r = records[(c.label, config, seed)]
        keep(c, config, seed, r["team"], r["summary"], r["rrd"], r["error"] or "")
        if seed == seed_base:
            first_rrd[(c.label, config)] = (str(out / r["rrd"]) if r["rrd"] and r["summary"]
                                            else None)
    return rows, docs, first_rrd


def _plot(out: Path, rows: list[dict[str, Any]], plan: Plan, configs: Sequence[str],
          first_rrd: dict[tuple[str, str], str | None]) -> list[Path]:
    from swarm import policies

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
    plots += sweep_figures(rows, plan.conditions, configs, out)
    return plots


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
    p = commandline.add_command(
        subparsers, "experiment",
        """
            compare policies over many lockstep games (Tables 2-3, Figs. 4, 6)

            Run every condition on every configuration for --games seeds, in lockstep with one
            process per robot, and write games.jsonl (each game as it ends), games.csv,
            games.json, tables.md, comparison.png, trajectories_<config>.png, sweep_*.png and
            rrd/*.rrd into --out. Exit status 1 when a game failed (the others are in the
            tables; --resume plays it again).""",
        examples=["clickswarm experiment --policies 'fixed;ttc;mined:policy.json' --out results",
                  "clickswarm experiment --policies 'fixed:range_cm=25,35' --games 5 "
                  "--out sweep"],
        func=run_experiment_command)
    p.add_argument("--policies", required=True, metavar="SPEC[;SPEC...]",
                   help="conditions, ';'-separated; each a team spec (fixed, ttc, mined:FILE, "
                   "r1=mined:FILE,*=fixed, with parameters fixed:range_cm=25) or a player "
                   "(player:scripted:NAME, player:FILE.rrd,...), optionally labelled "
                   "LABEL:=SPEC; a list of values, fixed:range_cm=25,35,45, is one condition "
                   "per value (a sweep)")
    p.add_argument("--configs", default=",".join(DEFAULT_CONFIGS), metavar="CONFIG[,CONFIG...]",
                   help="comma-separated configurations")
    p.add_argument("--games", default="15", metavar="N",
                   help="games (seeds) per condition and configuration")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--seed-base", default="1", metavar="SEED", help="first seed")
    p.add_argument("--record", action=argparse.BooleanOptionalAction, default=True,
                   help="keep a .rrd per game in OUT/rrd/ (without it only the first game per "
                   "cell is, for the plots)")
    p.add_argument("--max-sim-time", default="600", metavar="S",
                   help="end a game at this sim time, s")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: each game exact for its seed, as fast as it goes; "
                   "realtime: on wall time, at --speed")
    p.add_argument("--speed", metavar="S",
                   help="realtime: sim seconds per wall second (0 < S <= 100; default: 1)")
    p.add_argument("--paper-conditions", action=argparse.BooleanOptionalAction, default=True,
                   help="add the conditions the paper's Tables 2 and 3 need and --policies "
                   "lacks: r1 alone on a player's mined policy, one of each on intersect and "
                   "close")
    p.add_argument("--jobs", default="1", metavar="N", help="play N games at once on this host")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="play each game as a task of the Dask scheduler at ADDRESS "
                   "(tcp://HOST:8786; its workers need clickswarm; pip install "
                   "'clickswarm[cluster]'); recordings come back into OUT/rrd/")
    p.add_argument("--resume", action="store_true",
                   help=f"keep the games OUT/{GAMES_JSONL} holds (played with the same policy "
                   "files, --max-sim-time and --mode) and play only the others; without it "
                   "the run starts anew")


def run_experiment_command(args: argparse.Namespace) -> int:
    games = parse_number("--games", args.games, int, 1)
    seed_base = parse_number("--seed-base", args.seed_base, int, 0)
    max_sim_time = parse_number("--max-sim-time", args.max_sim_time, float, 1.0)
    jobs = parse_number("--jobs", args.jobs, int, 1)
    if args.dask is not None and jobs > 1:
        raise ValueError(f"--jobs {jobs} with --dask {args.dask}: the Dask cluster's workers "
                         "play the games; give one or the other")
    speed = None if args.mode == "lockstep" else 1.0
    if args.speed is not None:
        if args.mode == "lockstep":
            raise ValueError(f"--speed {args.speed} in lockstep games, which go as fast as "
                             "they can: --speed is for --mode realtime")
        speed = parse_number("--speed", args.speed, float, 0.01)
        check_speed(speed)
    conditions = parse_conditions(args.policies)
    configs = parse_configs(args.configs)
    # a kill (SIGTERM) ends the run as Ctrl-C does: the games in flight stopped, the
    # finished ones in games.jsonl
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        result = run_experiment(conditions, configs, games, args.out, seed_base, args.record,
                                max_sim_time, progress="experiment",
                                paper_tables=args.paper_conditions,
                                run=Run(jobs, args.dask, args.resume, speed))
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(result.tables)
    rate = (f", {3600 * result.played / result.wall_time_s:.0f} games/h"
            if result.played and result.wall_time_s > 0 else "")
    print(f"experiment: {len(result.rows)} games ({result.played} played, {result.kept} kept "
          f"from {GAMES_JSONL}, {result.failed} failed) in {result.wall_time_s:.1f} s{rate} "
          f"-> {args.out}", file=sys.stderr)
    return 1 if result.failed else 0


def _interrupt(*_: object) -> None:
    raise KeyboardInterrupt
