"""The experiment's statistics and parameter sweeps without games: intervals, tests and
Holm's correction in tables.md against scipy on a hand-made table; conditions expanded
from lists of parameter values; the sweep figure."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy import stats as sp

from deploy import stats
from deploy.conditions import Condition, expand, is_reference, parse_conditions
from deploy.plots import sweep_figures, sweeps
from deploy.tables import METRICS, tables_markdown, team_row

PNG = b"\x89PNG\r\n\x1a\n"
# (pauses, total pause s, sim s, collisions) per game, on intersect, seeds 1..6
GAMES = {
    "fixed": [(2, 4.0, 15.0, 0), (2, 4.5, 15.5, 0), (3, 5.0, 16.0, 0), (2, 4.2, 15.2, 0),
              (4, 6.0, 17.0, 1), (2, 4.4, 15.1, 0)],
    "ttc": [(0, 0.0, 12.4, 0), (1, 2.0, 12.6, 0), (0, 0.0, 12.5, 0), (1, 1.5, 12.9, 0),
            (0, 0.0, 12.4, 1), (1, 2.5, 13.0, 0)],
    "orca": [(2, 4.1, 15.3, 0), (3, 4.8, 15.9, 0), (2, 3.9, 15.0, 0), (2, 4.6, 15.6, 0),
             (3, 5.5, 16.4, 0), (2, 4.0, 15.4, 0)],
}


def rows_of(games: dict[str, list[tuple]], conditions: list[Condition]) -> list[dict]:
    by_spec = {c.spec: c for c in conditions}
    rows = []
    for spec, figures in games.items():
        for seed, (pauses, total, sim_s, coll) in enumerate(figures, 1):
            summary = {"config": "intersect", "seed": seed, "mode": "lockstep",
                       "mission_complete": True, "sim_time_s": sim_s, "wall_time_s": 1.0,
                       "collisions": coll, "min_pair_distance_m": 0.2,
                       "robots": {"r1": {"policy": spec, "visited": ["p1"], "pauses": pauses,
                                         "pause_time_s": total, "path_length_m": 1.0,
                                         "lost": False}}}
            rows.append(team_row(by_spec[spec], "intersect", seed, summary, ""))
    return rows


def cells(tables: str, metric: str, label: str) -> list[str]:
    """The cells of ``label``'s line under ``metric`` in the main table."""
    lines = tables.splitlines()
    at = lines.index(f"| **{metric}** |" + " |" * 4)
    line = next(ln for ln in lines[at + 1:] if ln.startswith(f"| | {label} |"))
    return [c.strip() for c in line.strip("|").split("|")][2:]


def test_intervals_tests_and_holm_match_scipy_on_a_hand_made_table():
    conditions = parse_conditions("fixed;ttc;orca")
    tables = tables_markdown(rows_of(GAMES, conditions), conditions, ["intersect"], 6)
    columns = {"number of pauses": 0, "total pause time (s)": 1, "mission time (s), completed "
               "games": 2, "collisions": 3}
    raw, keys = [], []
    for label, spec in (("ttc", "ttc"), ("all-orca", "orca")):
        for metric, i in columns.items():
            x = [float(g[i]) for g in GAMES[spec]]
            y = [float(g[i]) for g in GAMES["fixed"]]
            r = sp.mannwhitneyu(x, y, alternative="two-sided")
            raw.append(r.pvalue)
            keys.append((label, metric, x, y, r.statistic))
    # average pause time per game: games with a pause only
    for label, spec in (("ttc", "ttc"), ("all-orca", "orca")):
        x = [round(g[1] / g[0], 3) for g in GAMES[spec] if g[0]]  # as games.csv has it
        y = [round(g[1] / g[0], 3) for g in GAMES["fixed"] if g[0]]
        r = sp.mannwhitneyu(x, y, alternative="two-sided")
        raw.append(r.pvalue)
        keys.append((label, "average pause time per game (s)", x, y, r.statistic))
    adjusted = holm_by_hand(raw)
    assert "Holm-corrected over the 10 comparisons of this table" in tables
    for (label, metric, x, y, u), p in zip(keys, adjusted, strict=True):
        figure, ci, test = cells(tables, metric, label)
        if len(set(x)) == 1:  # every game alike: BCa is undefined (scipy: nan), the value
            assert ci == f"[{x[0]:.2f}, {x[0]:.2f}]"
        else:
            boot = sp.bootstrap((np.sort(x),), np.mean, confidence_level=0.95,
                                n_resamples=9999, rng=np.random.default_rng(stats.SEED))
            ci_ = boot.confidence_interval
            assert ci == f"[{ci_.low:.2f}, {ci_.high:.2f}]", (label, metric)
        delta = stats.cliffs_delta(x, y)
        assert delta == pytest.approx(2 * u / (len(x) * len(y)) - 1)
        assert test == f"p {stats.format_p(p)}, δ {delta:+.2f}", (label, metric)
    assert cells(tables, "number of pauses", "all-fixed")[2] == "reference"
    assert cells(tables, "games with a collision", "ttc")[1:] == ["-", "-"]
    # ttc pauses less than fixed in every game: delta -1, and significant after Holm
    assert cells(tables, "total pause time (s)", "ttc")[2].endswith("δ -1.00")
    assert float(re.search(r"p ([\d.]+)", cells(tables, "total pause time (s)", "ttc")[2])
                 .group(1)) < 0.05
    # the paper's ratio: an interval from whole games resampled, no test
    ratio = cells(tables, METRICS[2], "ttc")
    assert ratio[0] == f"{sum(g[1] for g in GAMES['ttc']) / sum(g[0] for g in GAMES['ttc']):.2f}"
    assert re.fullmatch(r"\[\d+\.\d\d, \d+\.\d\d\]", ratio[1]) and ratio[2] == "-"
    again = tables_markdown(list(reversed(rows_of(GAMES, conditions))), conditions,
                            ["intersect"], 6)
    assert again == tables  # seeded: the same table, whatever the order the games came in


def holm_by_hand(p: list[float]) -> list[float]:
    """Holm (1979) as its definition reads: reject in ascending order while
    p_(i) <= alpha / (m - i + 1); the adjusted p_(i) = max_{j <= i} (m - j + 1) p_(j)."""
    m = len(p)
    order = sorted(range(m), key=p.__getitem__)
    out = [0.0] * m
    for i, k in enumerate(order):
        out[k] = min(1.0, max((m - j) * p[order[j]] for j in range(i + 1)))
    return out


def test_holm_step_down_on_a_worked_example():
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1: 0.02, 0.03, 0.06, 0.04 -> kept rising
    assert stats.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert stats.holm([0.5, 0.9]) == [1.0, 1.0]
    assert stats.holm([]) == []


def test_degenerate_cells_have_honest_intervals():
    assert stats.mean_ci([3.0]) is None  # one game: no interval
    assert stats.mean_ci([2.0, 2.0, 2.0]) == (2.0, 2.0)  # BCa undefined, every game alike
    same = stats.mann_whitney([0.0, 0.0], [0.0, 0.0])
    assert same is not None and (same.p, same.delta) == (1.0, 0.0)
    assert stats.mann_whitney([], [1.0]) is None


def test_no_fixed_condition_no_tests():
    conditions = parse_conditions("ttc;orca")
    games = {k: v for k, v in GAMES.items() if k != "fixed"}
    tables = tables_markdown(rows_of(games, conditions), conditions, ["intersect"], 6)
    assert "no condition runs fixed on every robot, so none is tested" in tables
    assert "| metric | condition | intersect | 95 % CI |" in tables


def test_parameter_lists_expand_into_one_condition_each():
    c = parse_conditions("fixed:range_cm=25,35,45;ttc:horizon_s=2,4;orca:time_horizon_s=1,3")
    assert [(x.label, x.spec) for x in c] == [
        ("all-fixed[range_cm=25]", "fixed:range_cm=25"),
        ("all-fixed[range_cm=35]", "fixed:range_cm=35"),
        ("all-fixed[range_cm=45]", "fixed:range_cm=45"),
        ("ttc[horizon_s=2]", "ttc:horizon_s=2"), ("ttc[horizon_s=4]", "ttc:horizon_s=4"),
        ("all-orca[time_horizon_s=1]", "orca:time_horizon_s=1"),
        ("all-orca[time_horizon_s=3]", "orca:time_horizon_s=3")]
    assert {x.family for x in c[:3]} == {"fixed:range_cm=25,35,45"}
    assert [is_reference(x) for x in c[:3]] == [False, True, False]  # 35 cm: fixed itself
    assert expand("r1=ttc:horizon_s=2,4,*=fixed") == [
        ("r1=ttc:horizon_s=2,*=fixed", (("r1.horizon_s", "2"),)),
        ("r1=ttc:horizon_s=4,*=fixed", (("r1.horizon_s", "4"),))]
    two = parse_conditions("b:=r1=ttc:horizon_s=2,4,*=fixed")
    assert [x.label for x in two] == ["b[r1.horizon_s=2]", "b[r1.horizon_s=4]"]
    assert two[0].team(["r1", "r2"]) == "r1=ttc:horizon_s=2,r2=fixed"
    assert parse_conditions("mine:=fixed:range_cm=25") == [
        Condition("mine", "fixed:range_cm=25", params=(("range_cm", "25"),))]
    # a spec without parameters is as before
    assert parse_conditions("fixed;mined:p.json") == [Condition("all-fixed", "fixed"),
                                                      Condition("all-mined", "mined:p.json")]


@pytest.mark.parametrize("text, says", [
    ("fixed:range_cm", "'range_cm' in 'fixed:range_cm' is not PARAM=VALUE[,VALUE...]"),
    ("fixed:range_cm=25,,35", "is not PARAM=VALUE[,VALUE...] (parameters of fixed: range_cm"),
    ("fixed:range_cm=25,25", "two conditions are named 'all-fixed[range_cm=25]'"),
    ("r1=fixed,35", "'35' in 'r1=fixed,35' is not ROBOT=POLICY"),
])
def test_bad_parameter_lists_say_what_was_wrong(text, says):
    with pytest.raises(ValueError) as err:
        parse_conditions(text)
    assert says in str(err.value)


def test_sweep_figure_plots_each_metric_against_the_parameter(tmp_path):
    conditions = parse_conditions("fixed:range_cm=25,35,45")
    games = {c.spec: GAMES[k] for c, k in zip(conditions, ("ttc", "fixed", "orca"), strict=True)}
    rows = rows_of(games, conditions)
    [(family, name, members)] = sweeps(conditions)
    assert (family, name, len(members)) == ("fixed:range_cm=25,35,45", "range_cm", 3)
    [path] = sweep_figures(rows, conditions, ["intersect"], tmp_path)
    assert path.name == "sweep_fixed_range_cm=25_35_45_range_cm.png"
    assert path.read_bytes()[:8] == PNG
