"""The experiment's figures: one games.csv row per game, and tables.md (paper, Tables 2 and 3).

A game's team metrics sum over its robots (the paper's Table 3 counts both
robots' pauses); a row also has every robot's own figures. Each table cell is
"mean (sd)" over the games of one condition on one configuration: number of
pauses, total pause time and average pause time = mean total / mean number, as
in the paper, plus collisions, mission time and mission completion; beside it
its 95 % bootstrap confidence interval and, against the condition on ``fixed``
at its defaults, a Mann-Whitney U test with Cliff's delta, Holm-corrected over
the table (:mod:`deploy.stats`). Then the paper's Table 2 (a player against the
policy mined from that player, both as the paper deployed it, r1 alone mined,
and on every robot) and Table 3 (the test cases: both mined, one of each), our
figures (and their intervals) beside the paper's (:mod:`miner.paper`), each with
the game counts of both; and the fidelity of each mined policy to its player
(collisions and mission time).
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from deploy import stats
from deploy.conditions import (
    TEST_CASES,
    Condition,
    find,
    is_reference,
    one_of_each_spec,
    policy_kind,
    r1_mined_spec,
)
from deploy.players import Pairing
from deploy.plots import COMPARISON_PNG
from miner import paper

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


METRICS = ("number of pauses", "total pause time (s)", "average pause time (s) = total / number",
           "average pause time per game (s)", "collisions", "games with a collision",
           "mission time (s), completed games", "mission completed")
PAPER_METRICS = METRICS[:3]  # what the paper's Tables 2 and 3 give
MAX_TIME_RATIO = 1.10  # fidelity: a mined policy's mission time within 10 % of its player's


# the metrics whose games are a sample: each has a confidence interval and a test
SAMPLED = {METRICS[0]: "pauses", METRICS[1]: "pause_time_s", METRICS[3]: "average_pause_s",
           METRICS[4]: "collisions", METRICS[6]: "sim_time_s"}
RATIO = METRICS[2]  # mean total / mean number: an interval (games resampled whole), no test


def samples(rows: Sequence[dict[str, Any]]) -> dict[str, list[float]]:
    """Each sampled metric's values, one per game it counts (``cell_stats``' games)."""
    ok = [r for r in rows if r["status"] == "ok"]
    out = {}
    for metric, column in SAMPLED.items():
        games = [r for r in ok if (column != "average_pause_s" or int(r["pauses"]) > 0)
                 and (column != "sim_time_s" or r["mission_complete"])]
        out[metric] = [float(r[column]) for r in games]
    return out


def cell_cis(rows: Sequence[dict[str, Any]]) -> dict[str, str]:
    """The 95 % confidence interval of every metric of a cell that has one ("-" else)."""
    ok = [r for r in rows if r["status"] == "ok"]
    out = dict.fromkeys(METRICS, "-")
    out.update({m: stats.format_ci(stats.mean_ci(v)) for m, v in samples(rows).items()})
    out[RATIO] = stats.format_ci(stats.ratio_ci([float(r["pauses"]) for r in ok],
                                                [float(r["pause_time_s"]) for r in ok]))
    return out


def cell_stats(rows: Sequence[dict[str, Any]]) -> dict[str, str]:
    """Every table cell for the games of one condition on one configuration."""
    ok = [r for r in rows if r["status"] == "ok"]
    if not rows:
        return dict.fromkeys(METRICS, "-")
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
                    configs: Sequence[str], games: int,
                    pairings: Sequence[Pairing] = ()) -> str:
    """tables.md: Tables 2 and 3 of the paper, one row per metric and condition."""
    of = {(c.label, k): [r for r in rows if r["condition"] == c.label and r["config"] == k]
          for c in conditions for k in configs}
    cells = {key: cell_stats(games) for key, games in of.items()}
    cis = {key: cell_cis(games) for key, games in of.items()}
    ref = reference(conditions)
    tests = comparisons(of, conditions, configs, ref)
    lines = ["# Policy comparison (paper, Tables 2 and 3)", "",
             f"{games} game(s) per condition and configuration ({seed_range(rows, conditions)}), "
             "lockstep, one process per robot. Each cell is mean (standard deviation) over "
             "games of the team's figures (summed over its robots); average pause time is "
             "mean total pause time / mean number of pauses, as in the paper.", "",
             how_to_read(ref, len(tests)), "",
             f"![mission time and total pause time per condition and configuration]"
             f"({COMPARISON_PNG})", "", "Conditions:", ""]
    lines += [f"- **{c.label}**: `{c.spec}`" + _condition_note(c) for c in conditions]
    against = f"vs {ref.label}: p (Holm), δ" if ref else ""
    head = [h for k in configs for h in (k, "95 % CI", against) if h]
    lines += ["", "| metric | condition | " + " | ".join(head) + " |",
              "|---|---|" + "---|" * len(head)]
    for m in METRICS:
        lines.append(f"| **{m}** |" + " |" * (len(head) + 1))
        for c in conditions:
            row = []
            for k in configs:
                row += [cells[(c.label, k)][m], cis[(c.label, k)][m]]
                if ref is not None:
                    row.append("reference" if c == ref and m in SAMPLED
                               else tests.get((m, c.label, k), "-"))
            lines.append(f"| | {c.label} | " + " | ".join(row) + " |")
    lines += ["", *by_policy_markdown(rows, conditions, configs),
              *table2_markdown(rows, conditions, configs, pairings),
              *table3_markdown(rows, conditions, configs),
              *fidelity_markdown(rows, configs, pairings)]
    return "\n".join(lines).rstrip() + "\n"


def reference(conditions: Sequence[Condition]) -> Condition | None:
    """The condition the others are tested against: ``fixed`` on every robot (its default
    parameters), the one spelt ``fixed`` first."""
    found = [c for c in conditions if is_reference(c)]
    return min(found, key=lambda c: c.spec != "fixed") if found else None


def comparisons(of: dict[tuple[str, str], list[dict[str, Any]]],
                conditions: Sequence[Condition], configs: Sequence[str],
                ref: Condition | None) -> dict[tuple[str, str, str], str]:
    """"p 0.041, δ +0.60" for each (metric, condition, configuration) tested against
    ``ref`` on that configuration, p Holm-corrected over all of them."""
    if ref is None:
        return {}
    found: list[tuple[tuple[str, str, str], stats.Test]] = []
    for k in configs:
        base = samples(of[(ref.label, k)])
        for c in conditions:
            if c == ref:
                continue
            mine = samples(of[(c.label, k)])
            for m in SAMPLED:
                test = stats.mann_whitney(mine[m], base[m])
                if test is not None:
                    found.append(((m, c.label, k), test))
    adjusted = stats.holm([t.p for _, t in found])
    return {key: f"p {stats.format_p(p)}, δ {t.delta:+.2f}"
            for (key, t), p in zip(found, adjusted, strict=True)}


def how_to_read(ref: Condition | None, tests: int) -> str:
    ci = ("[low, high] is the 95 % confidence interval of the mean over games (BCa "
          f"bootstrap, {stats.RESAMPLES} resamples, seeded)")
    if ref is None:
        return f"How to read: {ci}; no condition runs fixed on every robot, so none is tested."
    return (f"How to read: {ci}; p is the two-sided Mann-Whitney U test of the condition's "
            f"games against {ref.label}'s on that configuration, Holm-corrected over the "
            f"{tests} comparisons of this table (a difference at the 5 % family-wise level "
            "when p < 0.05), and δ is Cliff's delta (the rank-biserial correlation), from -1 "
            f"(every game of the condition below every game of {ref.label}) through 0 to +1 "
            "(every one above).")


def _condition_note(c: Condition) -> str:
    if c.recordings:
        return f" (recorded games, not run: {len(c.recordings)} file(s))"
    where = f"; run on {', '.join(c.configs)}" if c.configs else ""
    if c.persona:
        return f" (the scripted player {c.persona} clicks, every robot on none{where})"
    return f" (added for the paper's tables{where})" if c.configs else ""


def seed_range(rows: Sequence[dict[str, Any]], conditions: Sequence[Condition]) -> str:
    """"seeds A..B" of the games run (recorded games keep their own seeds)."""
    recorded = {c.label for c in conditions if c.recordings}
    seeds = [int(r["seed"]) for r in rows if r["condition"] not in recorded]
    return f"seeds {min(seeds)}..{max(seeds)}" if seeds else "no games run"


def _of(rows: Sequence[dict[str, Any]], c: Condition | None,
        configs: Sequence[str]) -> list[dict[str, Any]]:
    return [] if c is None else [r for r in rows if r["condition"] == c.label
                                 and r["config"] in configs]


def _games(rows: Sequence[dict[str, Any]]) -> str:
    return str(sum(1 for r in rows if r["status"] == "ok"))


def _paper_vs_ours(columns: Sequence[tuple[paper.PaperCell | None, Sequence[dict[str, Any]]]]
                   ) -> list[list[str]]:
    """Table rows (metric first) for columns of (the paper's cell or None, our games)."""
    ours = [(cell_stats(rows), cell_cis(rows)) for _, rows in columns]
    out = []
    for i, m in enumerate(METRICS):
        cells = []
        for (cell, _), (figures, cis) in zip(columns, ours, strict=True):
            if cell is not None:
                cells.append((cell.pauses, cell.total_s, cell.average_s)[i]
                             if i < len(PAPER_METRICS) else "-")
            cells += [figures[m], cis[m]]
        out.append([m, *cells])
    games = []
    for cell, rows in columns:
        if cell is not None:
            games.append(cell.games)
        games += [_games(rows), ""]
    out.append(["games", *games])
    return out


def _with_ci(head: Sequence[str]) -> list[str]:
    """Column heads with a 95 % CI column after each of ours."""
    return [h for x in head for h in ((x, "95 % CI") if "ours" in x else (x,))]


def table2_markdown(rows: Sequence[dict[str, Any]], conditions: Sequence[Condition],
                    configs: Sequence[str], pairings: Sequence[Pairing]) -> list[str]:
    """The paper's Table 2 for each player condition: the player's games against the policy
    mined from that player, on r1 alone (the others none) and on every robot, pooled over the
    configurations the player played."""
    lines = []
    for p in conditions:
        if p.persona is None and not p.recordings:
            continue
        mine = [r for r in rows if r["condition"] == p.label]
        on = [k for k in configs if any(r["config"] == k for r in mine)]
        head = ["human player #1 (paper)", f"{p.label} (ours)"]
        columns: list[tuple[paper.PaperCell | None, Sequence[dict[str, Any]]]] = [
            (paper.TABLE2_PLAYER, _of(rows, p, on))]
        notes = []
        for pair in (x for x in pairings if x.player == p):
            assert pair.mined.mined_file is not None
            r1 = find(conditions, r1_mined_spec(pair.mined.mined_file))
            head += ["mined policy, one robot (paper)", f"{r1.label if r1 else 'r1 mined'} (ours)",
                     f"{pair.mined.label}, every robot (ours)"]
            columns += [(paper.TABLE2_MINED, _of(rows, r1, on)), (None, _of(rows, pair.mined, on))]
            notes.append(pair.note)
        head = _with_ci(head)
        lines += [f"## Table 2: {p.label} against the policy mined from that player", "",
                  f"Pooled over the configurations {p.label} played ({', '.join(on) or 'none'}). "
                  "The paper's human player #1 played 5 games; its mined policy ran on one robot "
                  "(the others without avoidance) in 15. "
                  + (" ".join(n + "." for n in notes) if notes else
                     "No mined policy from this player among the conditions."), "",
                  "| metric | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in _paper_vs_ours(columns)]
        lines.append("")
    return lines


def table3_markdown(rows: Sequence[dict[str, Any]], conditions: Sequence[Condition],
                    configs: Sequence[str]) -> list[str]:
    """The paper's Table 3 for each every-robot mined condition, on the test cases: (a) both
    mined, (b) one of each (r1 mined, the other fixed); our both-fixed beside."""
    cases = [k for k in configs if k in TEST_CASES]
    lines: list[str] = []
    for a in conditions:
        if a.mined_file is None or not cases:
            continue
        b = find(conditions, one_of_each_spec(a.mined_file))
        fixed = find(conditions, "fixed")
        named: list[tuple[str, Condition | None, str | None]] = [
            ("(a) both mined", a, "both mined"), ("(b) one of each", b, "one of each")]
        named += [("both fixed", fixed, None)] if fixed else []
        head = _with_ci([f"{k} ({who})" for k in cases for who in ("paper", "ours")])
        lines += [f"## Table 3: the test cases, {a.label} and one of each", "",
                  f"(a) `{a.spec}`; (b) `{b.spec if b else one_of_each_spec(a.mined_file)}`"
                  + ("" if b else " (not run)") + ". The paper does not say how many games "
                  "its Table 3 averages.", "",
                  "| metric | condition | " + " | ".join(head) + " |",
                  "|---|---|" + "---|" * len(head)]
        body = {name: _paper_vs_ours([(paper.TABLE3[k][key] if key else paper.NOT_IN_PAPER,
                                       _of(rows, c, [k])) for k in cases])
                for name, c, key in named}
        for i, metric in enumerate([*METRICS, "games"]):
            lines.append(f"| **{metric}** |" + " |" * (len(head) + 1))
            lines += [f"| | {name} | " + " | ".join(body[name][i][1:]) + " |"
                      for name, _, _ in named]
        lines.append("")
    return lines


@dataclass(frozen=True)
class Fidelity:
    """A player (teacher) against the policy mined from it (student) on one configuration
    (``config`` "all": pooled)."""

    player: str
    mined: str
    config: str
    games: tuple[int, int]
    collisions: tuple[int, int]
    mission_time_s: tuple[float, float]  # mean over games; an unfinished game counts its end
    completed: tuple[int, int]

    @property
    def time_ratio(self) -> float:
        return self.mission_time_s[1] / self.mission_time_s[0] if self.mission_time_s[0] else 0.0

    @property
    def within(self) -> bool:
        """At most the teacher's collisions, mission time within 10 % of the teacher's."""
        return (self.collisions[1] <= self.collisions[0]
                and abs(self.time_ratio - 1.0) <= MAX_TIME_RATIO - 1.0)


def fidelity(rows: Sequence[dict[str, Any]], pairing: Pairing,
             configs: Sequence[str]) -> list[Fidelity]:
    """Per configuration both were played on, then pooled ("all")."""
    teacher = [r for r in rows if r["condition"] == pairing.player.label and r["status"] == "ok"]
    student = [r for r in rows if r["condition"] == pairing.mined.label and r["status"] == "ok"]
    on = [k for k in configs if any(r["config"] == k for r in teacher)
          and any(r["config"] == k for r in student)]

    def one(config: str, ks: Sequence[str]) -> Fidelity:
        t = [r for r in teacher if r["config"] in ks]
        s = [r for r in student if r["config"] in ks]
        return Fidelity(pairing.player.label, pairing.mined.label, config, (len(t), len(s)),
                        (sum(int(r["collisions"]) for r in t),
                         sum(int(r["collisions"]) for r in s)),
                        (statistics.fmean(float(r["sim_time_s"]) for r in t),
                         statistics.fmean(float(r["sim_time_s"]) for r in s)),
                        (sum(1 for r in t if r["mission_complete"]),
                         sum(1 for r in s if r["mission_complete"])))

    return [one(k, [k]) for k in on] + ([one("all", on)] if len(on) > 1 else [])


def fidelity_markdown(rows: Sequence[dict[str, Any]], configs: Sequence[str],
                      pairings: Sequence[Pairing]) -> list[str]:
    found = [f for p in pairings for f in fidelity(rows, p, configs)]
    if not found:
        return []
    lines = ["## Fidelity: each player against the policy mined from that player", "",
             "Player / mined policy on every robot, on the same configurations and seeds (for a "
             "fair test, seeds the training games never saw). Mission time is the mean over the "
             "games, an unfinished game counting its end time. Within: the mined policy's "
             "collisions at most the player's and its mission time within 10 % of the "
             "player's.", "",
             "| player | mined | config | games | collisions | mission time (s) | ratio | "
             "completed | within |", "|---|---|---|---|---|---|---|---|---|"]
    for f in found:
        lines.append(f"| {f.player} | {f.mined} | {f.config} | {f.games[0]} / {f.games[1]} | "
                     f"{f.collisions[0]} / {f.collisions[1]} | {f.mission_time_s[0]:.2f} / "
                     f"{f.mission_time_s[1]:.2f} | {f.time_ratio:.3f} | {f.completed[0]} / "
                     f"{f.completed[1]} | {'yes' if f.within else 'no'} |")
    lines.append("")
    return lines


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
