"""Frame sources: one synchronised set of grey frames (one per camera) per tick.

``synthetic`` renders the truth poses (:mod:`tracker.render`); ``video:PATH``
reads files with ``cv2.VideoCapture`` (PATH may hold ``{camera}``, replaced by
each camera's name; without it the grid must have one camera); ``device:N``
opens capture devices (``device:0,1,2,3,4,5``: one index per camera, in grid
order). A source returns None when it has no more frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from tracker.camera import Grid
from tracker.render import Renderer, TruthPose


class FrameSource(Protocol):
    synthetic: bool

    def frames(self, poses: Sequence[TruthPose], tick: int) -> list[np.ndarray] | None: ...

    def close(self) -> None: ...


class SyntheticSource:
    synthetic = True

    def __init__(self, renderer: Renderer, references: bool = False) -> None:
        self.renderer, self.references = renderer, references

    def frames(self, poses: Sequence[TruthPose], tick: int) -> list[np.ndarray] | None:
        return self.renderer.render(poses, tick, self.references)

    def close(self) -> None:
        pass


class CaptureSource:
    """Frames from ``cv2.VideoCapture`` objects (files or devices), one per camera."""

    synthetic = False

    def __init__(self, grid: Grid, targets: Sequence[str | int], what: str) -> None:
        self.grid = grid
        self.captures = []
        for cam, target in zip(grid.cameras, targets, strict=True):
            cap = cv2.VideoCapture(target)
            if not cap.isOpened():
                self.close()
                raise ValueError(f"--source {what}: cannot open {target!r} for camera {cam.name}")
            self.captures.append(cap)

    def frames(self, poses: Sequence[TruthPose], tick: int) -> list[np.ndarray] | None:
        out = []
        for cam, cap in zip(self.grid.cameras, self.captures, strict=True):
            ok, frame = cap.read()
            if not ok:
                return None
            if frame.ndim == 3:
                frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            if frame.shape != (cam.height_px, cam.width_px):
                raise ValueError(f"camera {cam.name}: frame is {frame.shape[1]}x{frame.shape[0]},"
                                 f" the grid says {cam.width_px}x{cam.height_px}")
            out.append(frame)
        return out

    def close(self) -> None:
        for cap in self.captures:
            cap.release()
        self.captures = []


def video_paths(grid: Grid, pattern: str) -> list[str]:
    if "{camera}" in pattern:
        return [pattern.replace("{camera}", c.name) for c in grid.cameras]
    if len(grid.cameras) != 1:
        raise ValueError(f"--source video:{pattern}: the grid has {len(grid.cameras)} cameras;"
                         " put {camera} in the path (one file per camera)")
    return [pattern]


def parse_source(spec: str, flag: str = "--source") -> tuple[str, str]:
    """``(kind, argument)`` of a source spec, its syntax checked (``clickswarm play`` checks
    it before starting the tracker)."""
    kind, _, arg = spec.partition(":")
    if kind == "device" and arg:
        try:
            [int(v) for v in arg.split(",")]
        except ValueError:
            raise ValueError(f"{flag} {spec}: expected device:N or device:N,N,...") from None
    elif not (kind == "synthetic" and not arg or kind == "video" and arg):
        raise ValueError(f"{flag} {spec!r}: expected synthetic, video:PATH or device:N")
    return kind, arg


def open_source(spec: str, grid: Grid, renderer: Renderer | None) -> FrameSource:
    """A source from ``synthetic``, ``video:PATH`` or ``device:N[,N...]``."""
    kind, arg = parse_source(spec)
    if kind == "synthetic":
        if renderer is None:
            raise ValueError("--source synthetic: no renderer")
        return SyntheticSource(renderer)
    if kind == "video":
        paths = video_paths(grid, arg)
        for p in paths:
            if not Path(p).is_file():
                raise ValueError(f"--source video:{arg}: no such file {p}")
        return CaptureSource(grid, paths, spec)
    indices = [int(v) for v in arg.split(",")]
    if len(indices) != len(grid.cameras):
        raise ValueError(f"--source {spec}: {len(indices)} devices for "
                         f"{len(grid.cameras)} cameras in the grid")
    return CaptureSource(grid, indices, spec)


def write_videos(pattern: str, grid: Grid, frame_sets: Sequence[Sequence[np.ndarray]],
                 fps: float = 10.0) -> list[str]:
    """Writes frame sets to lossless FFV1 files (one per camera); returns the paths."""
    paths = video_paths(grid, pattern)
    writers = []
    try:
        for cam, path in zip(grid.cameras, paths, strict=True):
            w = cv2.VideoWriter(path, cv2.VideoWriter.fourcc(*"FFV1"), fps,
                                (cam.width_px, cam.height_px), isColor=False)
            if not w.isOpened():
                raise ValueError(f"video {path}: cannot write FFV1 (lossless) video")
            writers.append(w)
        for frames in frame_sets:
            for w, frame in zip(writers, frames, strict=True):
                w.write(frame)
    finally:
        for w in writers:
            w.release()
    return paths
