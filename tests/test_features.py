"""Feature sets: the relative features' geometry, and one code path for miner and policy."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from swarm.features import FEATURE_SETS, Body, feature_set, mode_code, state_vector


def test_relative_features_head_on():
    own = Body(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, mode_code("paused"))   # paused: still "would go"
    other = Body(1.0, 0.5, -0.12, 0.0, 0.0, 0.5, mode_code("moving"))
    rng, bearing, closing, tca, dca, mode = FEATURE_SETS["relative"].vector(own, other)
    assert rng == pytest.approx(100 * math.hypot(1.0, 0.5))
    assert bearing == pytest.approx(math.atan2(0.5, 1.0))            # left of its course
    assert closing == pytest.approx(100 * 0.24 * 1.0 / math.hypot(1.0, 0.5))
    assert tca == pytest.approx(1.0 / 0.24) and dca == pytest.approx(50.0)
    assert mode == mode_code("moving") == 0
    done = Body(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, mode_code("done"))
    assert FEATURE_SETS["relative"].vector(done, other)[2] == pytest.approx(
        100 * 0.12 * 1.0 / math.hypot(1.0, 0.5))                      # only the other moves


def test_relative_features_once_the_closest_approach_is_past():
    """Passing 22 cm apart: before abreast the time of closest approach is positive, after it
    negative, and the distance of closest approach is the least still to come; the other's
    velocity is its course while it moves (its measured one while turning is not), none once
    paused."""
    fs = FEATURE_SETS["relative"]
    names = fs.features
    own = Body(0.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    before = dict(zip(names, fs.vector(own, Body(0.48, 0.22, 0.0, 0.0, -1.0, 0.22))))
    assert before["tca_s"] == pytest.approx(2.0) and before["dca_cm"] == pytest.approx(22.0)
    after = dict(zip(names, fs.vector(own, Body(-0.48, 0.22, -0.12, 0.0, -1.0, 0.22))))
    assert after["tca_s"] == pytest.approx(-2.0)
    assert after["dca_cm"] == pytest.approx(100 * math.hypot(0.48, 0.22)) == after["range_cm"]
    assert after["closing_cmps"] < 0
    paused = dict(zip(names, fs.vector(own, Body(0.48, 0.22, -0.12, 0.0, -1.0, 0.22,
                                                 mode_code("paused")))))
    assert paused["tca_s"] == pytest.approx(4.0) and paused["dca_cm"] == pytest.approx(22.0)
    assert paused["other_mode"] == mode_code("paused")


@pytest.mark.parametrize("name", sorted(FEATURE_SETS))
def test_arrays_and_scalars_agree(name):
    """The miner computes on arrays, an agent on floats: the same numbers."""
    rng = np.random.default_rng(1)
    a, b = (Body(*rng.uniform(-2, 2, (6, 50)), rng.integers(0, 5, 50)) for _ in range(2))
    fs = feature_set(name)
    X = fs.vector(a, b)
    assert X.shape == (50, len(fs.features))
    for i in (0, 17, 49):
        pick = [Body(*(np.asarray(v)[i].item() for v in vars(body).values())) for body in (a, b)]
        assert np.array_equal(fs.vector(*pick), X[i])


def test_paper_vector_is_the_papers():
    assert state_vector(0.01, 0.0, 0.1, 0.0, (0.5, 0.2), 0.31, 0.4) == pytest.approx(
        (50.0, math.atan2(0.4, 0.3), 10.0, 0.0, 49.0, 20.0))


def test_unknown_feature_set_is_one_line_exit_2(tmp_path):
    with pytest.raises(ValueError, match="expected one of paper, relative"):
        feature_set("mine")
    proc = subprocess.run([sys.executable, "-m", "clickswarm", "mine", "--features", "mine",
                           "--out", str(tmp_path), str(tmp_path / "x.rrd")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "feature set 'mine'" in proc.stderr
