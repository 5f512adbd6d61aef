"""``play --tracker synthetic``: agents steer by the camera tracker's poses."""

from __future__ import annotations

from conftest import game


def test_play_with_the_tracker_in_the_loop():
    s = game(config="A", policy="fixed", seed=1, tracker="synthetic")
    assert s["mission_complete"] and s["collisions"] == 0
    assert s["tracker"]["frames"] >= 6 * s["sim_time_s"] / 0.1 * 0.9
    assert 0 < s["tracker"]["rms_error_m"] <= 0.01
