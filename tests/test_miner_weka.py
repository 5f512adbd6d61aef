"""Our tree is WEKA 3.6 J48's on the same train.arff: same tree, same CV figures (issue 13)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from miner.game import game_from_messages
from miner.report import train_arff
from miner.synth import game_stream
from miner.vectors import training_set

spec = importlib.util.spec_from_file_location(
    "weka_compare", Path(__file__).parents[1] / "bench" / "weka_compare.py")
weka_compare = importlib.util.module_from_spec(spec)
sys.modules["weka_compare"] = weka_compare   # its dataclass looks its module up
spec.loader.exec_module(weka_compare)


@pytest.mark.skipif(weka_compare.find_weka() is None, reason="java or weka.jar not installed")
@pytest.mark.parametrize("persona", ["ranger", "header"])
def test_our_tree_and_cross_validation_are_j48s(tmp_path, persona):
    games = [game_from_messages(game_stream(persona, ticks=2000, seed=s)) for s in (7, 8)]
    arff = tmp_path / "train.arff"
    arff.write_text(train_arff(training_set(games)))
    weka, ours = weka_compare.run_j48(arff), weka_compare.ours(arff)
    assert ours.tree == weka.tree and ours.tree.count(": ") >= 3
    assert ours.correct_pct == pytest.approx(weka.correct_pct, abs=1e-3)
    assert ours.kappa == pytest.approx(weka.kappa, abs=1e-4)
    assert ours.rmse == pytest.approx(weka.rmse, abs=1e-4)
