"""Fusion of one robot's detections from several cameras into one measurement.

Each detection is weighted by its inverse variance, taken proportional to the
square of its marker's side in pixels (the corner error is about constant in
pixels, so the arena error scales with metres per pixel). Positions are the
weighted mean; headings the weighted circular mean (mean of unit vectors).
Before averaging, detections farther than ``gate_m`` from the heaviest one
(or from the filter's prediction, when given) are dropped as outliers: a
wrong corner or a misread id must not pull a good view off.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from tracker.detect import Detection


@dataclass(frozen=True)
class Measurement:
    """A fused observation of one marker at one instant."""

    marker_id: int
    x_m: float
    y_m: float
    yaw_rad: float
    cameras: tuple[str, ...]


def fuse_one(dets: list[Detection], anchor: tuple[float, float] | None = None,
             gate_m: float = 0.03) -> Measurement | None:
    if anchor is None:
        best = max(dets, key=lambda d: d.side_px)
        anchor = (best.x_m, best.y_m)
    kept = [d for d in dets if math.hypot(d.x_m - anchor[0], d.y_m - anchor[1]) <= gate_m]
    if not kept:
        return None
    weights = [d.side_px ** 2 for d in kept]
    total = sum(weights)
    x = sum(w * d.x_m for w, d in zip(weights, kept, strict=True)) / total
    y = sum(w * d.y_m for w, d in zip(weights, kept, strict=True)) / total
    c = sum(w * math.cos(d.yaw_rad) for w, d in zip(weights, kept, strict=True))
    s = sum(w * math.sin(d.yaw_rad) for w, d in zip(weights, kept, strict=True))
    return Measurement(kept[0].marker_id, x, y, math.atan2(s, c),
                       tuple(sorted(d.camera for d in kept)))


def fuse(detections: Iterable[Detection],
         predictions: Mapping[int, tuple[float, float]] | None = None,
         gate_m: float = 0.03) -> dict[int, Measurement]:
    """One measurement per marker id seen; ``predictions`` (id -> x, y) anchor the gate."""
    by_id: dict[int, list[Detection]] = defaultdict(list)
    for d in detections:
        by_id[d.marker_id].append(d)
    out = {}
    for marker_id, dets in by_id.items():
        anchor = (predictions or {}).get(marker_id)
        m = fuse_one(dets, anchor, gate_m) if anchor is not None else None
        if m is None:  # no prediction, or the robot moved off it: trust the views
            m = fuse_one(dets, None, gate_m)
        if m is not None:
            out[marker_id] = m
    return out
