"""The experiment's figures: one games.csv row per game, and tables.md (paper, Tables 2 and 3).

A game's team metrics sum over its robots (the paper's Table 3 counts both
robots' pauses); a row also has every robot's own figures. Each table cell is
"mean (sd)" over the games of one condition on one configuration: number of
pauses, total pause time and average pause time = mean total / mean number, as
in the paper, plus collisions, mission time and mission completion.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

from deploy.conditions import Condition, policy_kind

CORE_COLUMNS = ("condition", "spec", "config", "seed", "status", "mission_complete",
                "sim_time_s", "wall_time_s", "collisions", "min_pair_distance_m", "pauses",
                "pause_time_s", "average_pause_s", "rrd")
ROBOT_FIELDS = ("policy", "pauses", "pause_time_s", "path_length_m", "visited", "lost")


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
            n, t = out.get(policy_kind(str(policy)), (0, 0.0))
            out[policy_kind(str(policy))] = (n + int(row[f"{rid}_pauses"]),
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
