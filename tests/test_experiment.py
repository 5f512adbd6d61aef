"""``clickswarm experiment``: a small comparison through the CLI, and its bad arguments."""

from __future__ import annotations

import csv
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

from deploy.conditions import Condition, default_label, parse_conditions
from deploy.tables import mean_sd

CONFIGS = ("intersect", "close")
GAMES = 2


def run_cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "clickswarm", *args], env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)


@pytest.fixture(scope="module")
def experiment(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("experiment")
    done = run_cli("experiment", "--policies", "fixed; mixed:=r1=ttc,*=fixed",
                   "--configs", ",".join(CONFIGS), "--games", str(GAMES), "--out", str(out))
    assert done.returncode == 0, done.stderr
    return out, done


def read_rows(out: Path) -> list[dict[str, str]]:
    with (out / "games.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_every_game_is_a_row_matching_its_summary(experiment):
    out, done = experiment
    rows = read_rows(out)
    docs = json.loads((out / "games.json").read_text())
    assert len(rows) == len(docs) == 2 * len(CONFIGS) * GAMES
    assert {(r["condition"], r["config"], r["seed"]) for r in rows} == {
        (c, k, str(s)) for c in ("all-fixed", "mixed") for k in CONFIGS for s in (1, 2)}
    for row, doc in zip(rows, docs, strict=True):
        s = doc["summary"]
        assert row["status"] == "ok" and doc["error"] is None
        assert (row["config"], int(row["seed"])) == (s["config"], s["seed"])
        assert int(row["pauses"]) == sum(r["pauses"] for r in s["robots"].values())
        assert float(row["pause_time_s"]) == pytest.approx(
            sum(r["pause_time_s"] for r in s["robots"].values()), abs=1e-3)
        assert int(row["collisions"]) == s["collisions"]
        assert float(row["sim_time_s"]) == s["sim_time_s"]
        assert row["mission_complete"] == str(s["mission_complete"])
        policies = {r["policy"] for r in s["robots"].values()}
        assert policies == ({"fixed"} if row["condition"] == "all-fixed" else {"ttc", "fixed"})
        assert s["robots"]["r1"]["policy"] == ("fixed" if row["condition"] == "all-fixed"
                                               else "ttc")
        assert (out / row["rrd"]).stat().st_size > 0
    assert f"[{len(rows)}/{len(rows)}]" in done.stderr


def test_tables_hold_the_means_of_the_games(experiment):
    out, done = experiment
    rows = read_rows(out)
    tables = (out / "tables.md").read_text()
    assert done.stdout.strip() == tables.strip()
    for condition in ("all-fixed", "mixed"):
        for config in CONFIGS:
            cell = [r for r in rows if r["condition"] == condition and r["config"] == config]
            pauses = [float(r["pauses"]) for r in cell]
            totals = [float(r["pause_time_s"]) for r in cell]
            line_p = next(ln for ln in tables.splitlines()
                          if ln.startswith(f"| | {condition} |")
                          and mean_sd(pauses) in ln)
            assert line_p
            assert mean_sd(totals) in tables
            if statistics.fmean(pauses) > 0:
                ratio = statistics.fmean(totals) / statistics.fmean(pauses)
                assert f"{ratio:.2f}" in tables
    assert ("| metric | condition | intersect | 95 % CI | vs all-fixed: p (Holm), δ | close | "
            "95 % CI | vs all-fixed: p (Holm), δ |") in tables
    assert "**number of pauses**" in tables and "**total pause time (s)**" in tables


def test_trajectory_plots_are_images(experiment):
    import matplotlib.image

    out, _ = experiment
    for config in CONFIGS:
        png = out / f"trajectories_{config}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        height, width, _ = matplotlib.image.imread(png).shape
        assert width > 2 * height > 200  # two panels side by side


@pytest.mark.parametrize("args, says", [
    (["--policies", "fixed", "--games", "0"], "--games"),
    (["--policies", "fixed", "--games", "two"], "--games"),
    (["--policies", "fixed", "--configs", "nowhere"], "nowhere"),
    (["--policies", "bogus"], "bogus"),
    (["--policies", "mined:/no/such/policy.json"], "/no/such/policy.json"),
    (["--policies", "r1=fixed,r9=ttc", "--configs", "intersect"], "r9"),
    (["--policies", "fixed;fixed"], "label"),
    (["--policies", " ; "], "--policies"),
])
def test_bad_arguments_are_one_line_and_exit_2(tmp_path, args, says):
    done = run_cli("experiment", *args, "--out", str(tmp_path / "x"), timeout=30.0)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], done.stderr
    assert not (tmp_path / "x" / "games.csv").exists()


def test_condition_names_and_star_expansion():
    assert [default_label(s) for s in ("fixed", "mined:p.json", "ttc", "none",
                                       "r1=mined:p.json,*=fixed", "r1=ttc,r2=fixed")] == [
        "all-fixed", "all-mined", "ttc", "all-none", "one-of-each", "mixed-fixed-ttc"]
    c = parse_conditions("b:=r1=mined:p.json,*=fixed;fixed")
    assert c == [Condition("b", "r1=mined:p.json,*=fixed"), Condition("all-fixed", "fixed")]
    assert c[0].team(["r1", "r2", "r3"]) == "r1=mined:p.json,r2=fixed,r3=fixed"
    assert c[1].team(["r1", "r2"]) == "fixed"
