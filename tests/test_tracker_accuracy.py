"""Tracker accuracy on synthetic 1280x720 frames against truth (issue 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.arena import load_arena
from tracker.calibrate import calibrate, perturbed, pose_difference
from tracker.camera import GridError, load_grid
from tracker.pipeline import Pipeline
from tracker.render import Renderer
from tracker.scenario import trajectories

DOORWAYS = [(1, 1.6, 0.8, 0.4), (2, 0.8, 1.6, 2.0), (3, 3.2, 2.4, -2.5), (4, 4.0, 1.6, -0.9),
            (5, 2.4, 1.6, 1.3), (6, 3.2, 0.8, 3.0), (7, 1.6, 2.4, -0.2)]


def heading_error_deg(a: float, b: float) -> float:
    return math.degrees(abs((a - b + math.pi) % (2 * math.pi) - math.pi))


def track(grid, renderer, steps):
    """Position errors (m), heading errors (deg), cameras per pose, poses published/truth."""
    pipe = Pipeline(grid)
    pos, head, views, published, total = [], [], [], 0, 0
    for k, (t, poses) in enumerate(steps):
        truth = {p[0]: p for p in poses}
        total += len(poses)
        for tp in pipe.process(renderer.render(poses, k), t, set(truth)):
            q = truth[tp.marker_id]
            pos.append(math.hypot(tp.x_m - q[1], tp.y_m - q[2]))
            head.append(heading_error_deg(tp.yaw_rad, q[3]))
            views.append(len(tp.cameras))
            published += 1
    return np.array(pos), np.array(head), np.array(views), published, total


@pytest.fixture(scope="module")
def arena():
    return load_arena()


@pytest.fixture(scope="module")
def grid():
    return load_grid()


def test_moving_robots_through_doorways_within_1cm_and_2deg(grid, arena):
    pos, head, views, published, total = track(grid, Renderer(grid, arena, seed=3),
                                               trajectories(60, 0.2))
    rms = math.sqrt(np.mean(pos ** 2))
    assert published >= 0.95 * total  # occasional occlusion may hide a robot from every view
    assert rms <= 0.01, f"position RMS {rms * 1000:.2f} mm"
    assert pos.max() <= 0.01
    assert math.sqrt(np.mean(head ** 2)) <= 2.0 and head.max() <= 2.0, head.max()
    assert (views >= 2).sum() >= 0.5 * len(views)  # routes cross doorways: fused views


def test_robots_at_doorways_are_fused_from_two_cameras(grid, arena):
    renderer = Renderer(grid, arena, seed=4)
    steps = [(0.1 * k, DOORWAYS) for k in range(5)]
    pos, head, views, published, total = track(grid, renderer, steps)
    assert published >= total - 2
    assert views.min() >= 2, views
    assert math.sqrt(np.mean(pos ** 2)) <= 0.01 and pos.max() <= 0.01
    assert head.max() <= 2.0


def test_calibrated_grid_tracks_within_the_same_error(grid, arena):
    world = perturbed(grid, seed=5)  # the real mounting, which the tracker is not told
    world_renderer = Renderer(world, arena, seed=6)
    sets = [world_renderer.render([], k, references=True) for k in range(2)]
    fitted, fits = calibrate(grid, sets)
    assert all(f.markers >= 5 for f in fits)
    for cam, real in zip(fitted.cameras, world.cameras, strict=True):
        shift_m, angle_deg = pose_difference(cam, real)
        assert shift_m < 0.01 and angle_deg < 0.2
    steps = list(trajectories(25, 0.2))
    pos, head, *_ = track(fitted, world_renderer, steps)
    assert math.sqrt(np.mean(pos ** 2)) <= 0.01 and pos.max() <= 0.01
    assert head.max() <= 2.0
    nominal, *_ = track(grid, world_renderer, steps)  # without calibration: centimetres off
    assert math.sqrt(np.mean(nominal ** 2)) > 0.02


def test_renderer_is_deterministic_for_a_seed(grid, arena):
    a = Renderer(grid, arena, seed=9).render_camera(0, DOORWAYS[:2], frame=3)
    b = Renderer(grid, arena, seed=9).render_camera(0, DOORWAYS[:2], frame=3)
    c = Renderer(grid, arena, seed=10).render_camera(0, DOORWAYS[:2], frame=3)
    assert a.shape == (720, 1280) and np.array_equal(a, b) and not np.array_equal(a, c)


def test_bad_grid_file_names_file_and_field(tmp_path):
    bad = tmp_path / "g.toml"
    bad.write_text('marker_size_m = 0.08\nplate_height_m = 0.1\n[[camera]]\nname = "c"\n'
                   'size_px = [1280, 720]\nintrinsics = [800, 800, 640]\n'
                   'position_m = [1, 1, 2]\n')
    with pytest.raises(GridError, match=r"g\.toml.*camera\[0\].*'intrinsics'"):
        load_grid(str(bad))
    with pytest.raises(GridError, match="no such file"):
        load_grid(str(tmp_path / "none.toml"))
