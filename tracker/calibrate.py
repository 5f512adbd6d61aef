"""Camera pose calibration from reference markers at known floor positions.

Each camera's intrinsics and distortion are taken as known (a lab calibration,
Zhang 2000); its pose (the floor mapping) is estimated from frames showing
ArUco reference markers lying flat on the floor at the grid file's
``[[reference]]`` places: the detected corners and their known floor
coordinates (z = 0) give a Perspective-n-Point problem, solved with
``cv2.solvePnP`` (SQPnP, Terzakis & Lourakis 2020) and refined by
Levenberg-Marquardt on the reprojection error (``cv2.solvePnPRefineLM``).
Corners from several frames are pooled, which averages the sensor noise.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from tracker.camera import Camera, Grid, rotation_down
from tracker.detect import detect_corners, make_detector
from tracker.render import marker_corners

log = logging.getLogger(__name__)

MIN_MARKERS = 3


@dataclass(frozen=True)
class CameraFit:
    camera: str
    markers: int
    rms_px: float


def calibrate_camera(camera: Camera, grid: Grid, frames: Sequence[np.ndarray],
                     detector: cv2.aruco.ArucoDetector | None = None) -> tuple[Camera, CameraFit]:
    """``camera`` with its pose estimated from ``frames`` (intrinsics kept)."""
    detector = detector or make_detector()
    refs = {r.id: r for r in grid.references}
    obj, img, seen = [], [], set()
    for frame in frames:
        ids, corners = detect_corners(detector, frame)
        for marker_id, c in zip(ids, corners, strict=True):
            r = refs.get(marker_id)
            if r is None:
                continue
            obj.append(marker_corners(r.x_m, r.y_m, r.yaw_rad, r.size_m, 0.0))
            img.append(c)
            seen.add(marker_id)
    if len(seen) < MIN_MARKERS:
        raise ValueError(f"camera {camera.name}: sees {len(seen)} reference markers, "
                         f"calibration needs at least {MIN_MARKERS}")
    obj_pts = np.concatenate(obj).astype(np.float64)
    img_pts = np.concatenate(img).astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj_pts, img_pts, camera.K, camera.D,
                                  flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        raise ValueError(f"camera {camera.name}: solvePnP found no pose")
    rvec, tvec = cv2.solvePnPRefineLM(obj_pts, img_pts, camera.K, camera.D, rvec, tvec)
    fitted = camera.with_pose(rvec, tvec)
    residual = fitted.project(obj_pts) - img_pts
    rms = float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1))))
    return fitted, CameraFit(camera.name, len(seen), rms)


def calibrate(grid: Grid, frame_sets: Sequence[Sequence[np.ndarray]]
              ) -> tuple[Grid, list[CameraFit]]:
    """The grid with every camera's pose fitted to the reference markers it sees."""
    detector = make_detector()
    cameras, fits = [], []
    for i, cam in enumerate(grid.cameras):
        fitted, fit = calibrate_camera(cam, grid, [fs[i] for fs in frame_sets], detector)
        log.info("camera %s: %d reference markers, reprojection RMS %.3f px", cam.name,
                 fit.markers, fit.rms_px)
        cameras.append(fitted)
        fits.append(fit)
    return replace(grid, cameras=tuple(cameras), source=""), fits


def perturbed(grid: Grid, seed: int, shift_m: float = 0.05, tilt_deg: float = 2.0) -> Grid:
    """A grid whose cameras are moved and turned at random: 'the real mounting' for tests."""
    rng = np.random.default_rng(seed)
    cameras = []
    for cam in grid.cameras:
        centre = cam.centre_m + rng.uniform(-shift_m, shift_m, 3)
        extra = rotation_down(*rng.uniform(-tilt_deg, tilt_deg, 3)) @ rotation_down(0, 0, 0).T
        R = extra @ cam.R
        rvec, _ = cv2.Rodrigues(R)
        cameras.append(cam.with_pose(rvec, -R @ centre))
    return replace(grid, cameras=tuple(cameras), source="")


def pose_difference(a: Camera, b: Camera) -> tuple[float, float]:
    """(centre distance m, rotation angle deg) between two cameras' poses."""
    dR = a.R @ b.R.T
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(dR) - 1) / 2))))
    return float(np.linalg.norm(a.centre_m - b.centre_m)), angle
