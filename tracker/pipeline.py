"""The per-tick tracking pipeline: frames -> detections -> fused measurements -> tracks.

One :class:`Pipeline` holds the grid, one ArUco detector and the per-robot
filters; :meth:`Pipeline.process` takes one frame per camera (a synchronised
set) and returns the tracked pose of every robot seen in that set. Robots not
seen get nothing: their poses go stale at the consumer (docs/tracker.md).
Stages: :mod:`tracker.detect`, :mod:`tracker.fuse`, :mod:`tracker.filter`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tracker.camera import Grid
from tracker.detect import Detection, detect_corners, make_detector, map_detections
from tracker.filter import FilterConfig, Filters
from tracker.fuse import fuse


@dataclass(frozen=True)
class TrackedPose:
    marker_id: int
    x_m: float
    y_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float
    cameras: tuple[str, ...]


def robot_number(robot_id: str) -> int | None:
    """The marker id of a robot: 'r3' -> 3 (the trailing number), None without one."""
    m = re.search(r"(\d+)$", robot_id)
    return int(m.group(1)) if m and int(m.group(1)) < 50 else None


class Pipeline:
    def __init__(self, grid: Grid, filter_config: FilterConfig | None = None) -> None:
        self.grid = grid
        self.detector = make_detector()
        self.filters = Filters(filter_config)
        self.frames = 0

    def detect(self, frames: Sequence[np.ndarray], keep: set[int] | None) -> list[Detection]:
        if len(frames) != len(self.grid.cameras):
            raise ValueError(f"got {len(frames)} frames for {len(self.grid.cameras)} cameras")
        out: list[Detection] = []
        for cam, frame in zip(self.grid.cameras, frames, strict=True):
            ids, corners = detect_corners(self.detector, frame)
            out += map_detections(cam, ids, corners, self.grid.plate_height_m, keep)
        self.frames += len(frames)
        return out

    def process(self, frames: Sequence[np.ndarray], t_s: float,
                keep: set[int] | None = None) -> list[TrackedPose]:
        """Tracked poses of the markers ``keep`` (every non-reference marker when None)."""
        if keep is None:
            refs = {r.id for r in self.grid.references}
            keep = set(range(50)) - refs
        detections = self.detect(frames, keep)
        measured = fuse(detections, self.filters.predictions(t_s))
        out = []
        for marker_id, m in sorted(measured.items()):
            tr = self.filters.update(marker_id, t_s, m.x_m, m.y_m, m.yaw_rad)
            out.append(TrackedPose(marker_id, float(tr.x[0]), float(tr.x[1]), tr.yaw,
                                   float(tr.x[2]), float(tr.x[3]), m.cameras))
        return out
