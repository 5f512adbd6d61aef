"""Frames written with cv2.VideoWriter (FFV1, lossless) and read back give the same poses."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.arena import load_arena
from tracker.camera import load_grid
from tracker.pipeline import Pipeline
from tracker.render import Renderer
from tracker.scenario import trajectories
from tracker.sources import open_source, write_videos


def poses_of(grid, frame_sets, times):
    pipe = Pipeline(grid)
    return [[(p.marker_id, p.x_m, p.y_m, p.yaw_rad) for p in pipe.process(fs, t)]
            for fs, t in zip(frame_sets, times, strict=True)]


def test_video_file_gives_the_renderers_poses(tmp_path):
    grid = load_grid()
    renderer = Renderer(grid, load_arena(), seed=2)
    steps = list(trajectories(6, 0.2))
    rendered = [renderer.render(poses, k) for k, (_, poses) in enumerate(steps)]
    pattern = str(tmp_path / "{camera}.mkv")
    paths = write_videos(pattern, grid, rendered)
    assert len(paths) == 6
    source = open_source(f"video:{pattern}", grid, None)
    try:
        read = [source.frames([], k) for k in range(len(steps))]
        assert source.frames([], len(steps)) is None  # end of file
    finally:
        source.close()
    for got, want in zip(read, rendered, strict=True):
        assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))  # lossless
    times = [t for t, _ in steps]
    direct, replayed = poses_of(grid, rendered, times), poses_of(grid, read, times)
    assert direct == replayed
    assert sum(len(p) for p in direct) >= 0.95 * 4 * len(steps)


def test_bad_sources_are_one_line_errors(tmp_path):
    grid = load_grid()
    with pytest.raises(ValueError, match="expected synthetic, video:PATH or device:N"):
        open_source("webcam", grid, None)
    with pytest.raises(ValueError, match="no such file"):
        open_source(f"video:{tmp_path}/{{camera}}.mkv", grid, None)
    with pytest.raises(ValueError, match="put {camera} in the path"):
        open_source(f"video:{tmp_path}/x.mkv", grid, None)
    with pytest.raises(ValueError, match="2 devices for 6 cameras"):
        open_source("device:0,1", grid, None)
