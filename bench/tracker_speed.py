"""Tracker speed: fused frame sets per second for six 1280x720 cameras on one core, and
the ratio of the full pipeline (detect + map + fuse + filter) to bare
``ArucoDetector.detectMarkers`` on the same pre-rendered frames; plus error against truth.

Usage: python bench/tracker_speed.py [--sets N] [--robots-routes 4] [--scale 1.0]
"""

from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np

from swarm.arena import load_arena
from tracker.camera import load_grid
from tracker.detect import make_detector
from tracker.pipeline import Pipeline
from tracker.render import Renderer
from tracker.scenario import trajectories


def best_of(runs: int, fn) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=30, help="frame sets (one per camera each)")
    ap.add_argument("--runs", type=int, default=5, help="timed runs; the best is reported")
    ap.add_argument("--scale", type=float, default=1.0, help="image scale (1.0: 1280x720)")
    a = ap.parse_args()
    cv2.setNumThreads(1)
    grid = load_grid().scaled(a.scale)
    renderer = Renderer(grid, load_arena(), seed=1)
    steps = list(trajectories(a.sets, 0.2))
    t0 = time.perf_counter()
    sets = [renderer.render(poses, k) for k, (_, poses) in enumerate(steps)]
    render_s = (time.perf_counter() - t0) / len(sets)
    detector = make_detector()

    def bare() -> None:
        for frames in sets:
            for f in frames:
                detector.detectMarkers(f)

    errors: list[float] = []

    def full() -> None:
        errors.clear()
        pipe = Pipeline(grid)
        for (t, poses), frames in zip(steps, sets, strict=True):
            truth = {p[0]: p for p in poses}
            for tp in pipe.process(frames, t, set(truth)):
                q = truth[tp.marker_id]
                errors.append(math.hypot(tp.x_m - q[1], tp.y_m - q[2]))

    bare_s = full_s = math.inf
    for _ in range(a.runs):  # interleaved, best of each: robust to a busy shared machine
        bare_s, full_s = min(bare_s, best_of(1, bare)), min(full_s, best_of(1, full))
    n = len(sets)
    w, h = grid.cameras[0].width_px, grid.cameras[0].height_px
    print(f"tracker speed: {len(grid.cameras)} cameras {w}x{h}, {n} frame sets, 1 thread")
    print(f"{'':28}{'sets/s':>10}{'ms/set':>10}")
    print(f"{'bare detectMarkers':28}{n / bare_s:>10.1f}{1000 * bare_s / n:>10.2f}")
    print(f"{'full pipeline (fused)':28}{n / full_s:>10.1f}{1000 * full_s / n:>10.2f}")
    print(f"fused frame sets per second: {n / full_s:.1f} (target >= 30)   "
          f"pipeline / bare detectMarkers: {full_s / bare_s:.3f} (target <= 1.3)")
    rms = math.sqrt(float(np.mean(np.square(errors)))) if errors else float("nan")
    print(f"position error vs truth: RMS {1000 * rms:.2f} mm over {len(errors)} poses; "
          f"rendering (not timed above): {1000 * render_s:.1f} ms/set")


if __name__ == "__main__":
    main()
