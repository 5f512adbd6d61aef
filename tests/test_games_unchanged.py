"""The same seed plays the same game: summaries equal goldens taken before the house
was rearranged (issue 22), for every configuration under fixed, ttc, orca and a mined
policy. A change meant to keep behaviour (a split, a rename, options declared once)
that changes a game fails here; a change meant to change games rewrites them
(``CLICKSWARM_REGEN_GOLDEN=1``) and says so in its commit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import GOLDEN, check_golden, game

from swarm_launch.launch import comparable

MINED = GOLDEN / "games" / "ranger_policy.json"  # mined from scripted:ranger on A and D
POLICIES = {"fixed": "fixed", "ttc": "ttc", "orca": "orca", "mined": f"mined:{MINED}"}
CONFIGS = ["A", "C", "D", "intersect", "close"]


@pytest.mark.parametrize("config", CONFIGS)
@pytest.mark.parametrize("name", list(POLICIES))
def test_a_seed_plays_the_game_it_played_before(config: str, name: str) -> None:
    summary = comparable(game(config=config, policy=POLICIES[name], seed=7))
    for robot in summary["robots"].values():  # the mined file's path is the test's own
        robot["policy"] = robot["policy"].replace(str(MINED), Path(MINED).name)
    check_golden(f"games/{config}-{name}.json", json.dumps(summary, indent=1) + "\n")
