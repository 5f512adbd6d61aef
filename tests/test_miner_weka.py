"""WEKA 3.6 J48 on our train.arff reaches a CV accuracy within 5 points of ours (issue 7)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from miner.game import game_from_messages
from miner.report import train_arff
from miner.synth import game_stream
from miner.vectors import training_set

spec = importlib.util.spec_from_file_location(
    "weka_compare", Path(__file__).parents[1] / "bench" / "weka_compare.py")
weka_compare = importlib.util.module_from_spec(spec)
spec.loader.exec_module(weka_compare)


@pytest.mark.skipif(weka_compare.find_weka() is None, reason="java or weka.jar not installed")
def test_j48_cross_validation_within_five_points_of_ours(tmp_path):
    games = [game_from_messages(game_stream("ranger", ticks=2000, seed=s)) for s in (7, 8)]
    arff = tmp_path / "train.arff"
    arff.write_text(train_arff(training_set(games)))
    weka, _ = weka_compare.run_j48(arff)
    ours, _ = weka_compare.ours(arff)
    assert abs(weka - ours) <= 5.0, (weka, ours)
