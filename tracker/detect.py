"""ArUco marker detection and the inverse camera map to the arena.

Detection is OpenCV's ``cv2.aruco.ArucoDetector`` (Garrido-Jurado et al. 2014,
"Automatic generation and detection of highly reliable fiducial markers under
occlusion") on DICT_4X4_50 with sub-pixel corner refinement
(``CORNER_REFINE_SUBPIX``, Förstner-style ``cornerSubPix``, window half a
marker cell). Each marker's four
corners are mapped through the camera model to the plane of the marker
(:meth:`tracker.camera.Camera.to_plane`: undistort, then ray/plane
intersection); the centre is the mean of the mapped corners and the heading the
direction of the marker's top edge normal, averaged over both edge pairs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from tracker.camera import Camera
from tracker.render import ARUCO_DICT


@dataclass(frozen=True)
class Detection:
    """One marker seen by one camera, mapped into the arena frame."""

    marker_id: int
    camera: str
    x_m: float
    y_m: float
    yaw_rad: float
    side_px: float  # mean side length in the image: larger is more accurate


def make_detector() -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 5
    # window relative to the marker cell: 0.5 halves the corner error on ~30 px markers
    params.relativeCornerRefinmentWinSize = 0.5
    params.cornerRefinementMaxIterations = 30
    params.cornerRefinementMinAccuracy = 0.01
    # one adaptive-threshold pass (window ~ a marker's side) and the perimeter range of the
    # grid's markers (robots ~30 px, references ~36 px at 1280x720): 3-10x faster than defaults
    params.adaptiveThreshWinSizeMin = params.adaptiveThreshWinSizeMax = 13
    params.minMarkerPerimeterRate = 0.05
    params.maxMarkerPerimeterRate = 0.3
    dictionary = cv2.aruco.getPredefinedDictionary(ARUCO_DICT)
    return cv2.aruco.ArucoDetector(dictionary, params)


def detect_corners(detector: cv2.aruco.ArucoDetector,
                   frame: np.ndarray) -> tuple[list[int], list[np.ndarray]]:
    """Marker ids and their image corners (4 x 2 each, ArUco order)."""
    if frame.ndim == 3:
        frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    corners, ids, _ = detector.detectMarkers(frame)
    if ids is None:
        return [], []
    return [int(i) for i in ids.ravel()], [c.reshape(4, 2) for c in corners]


def pose_from_corners(world: np.ndarray) -> tuple[float, float, float]:
    """(x, y, yaw) of a square from its four world corners in ArUco order."""
    c0, c1, c2, c3 = world[:, :2]
    forward = (c0 + c1 - c2 - c3) / 2
    right = (c1 + c2 - c0 - c3) / 2
    heading = forward + np.array([-right[1], right[0]])  # right turned +90 deg
    centre = world[:, :2].mean(axis=0)
    return float(centre[0]), float(centre[1]), math.atan2(heading[1], heading[0])


def map_detections(camera: Camera, ids: list[int], corners: list[np.ndarray],
                   height_m: float, keep: set[int] | None = None) -> list[Detection]:
    """Detections of markers ``keep`` (all when None) on the plane ``z = height_m``."""
    chosen = [(i, c) for i, c in zip(ids, corners, strict=True) if keep is None or i in keep]
    if not chosen:
        return []
    world = camera.to_plane(np.concatenate([c for _, c in chosen]), height_m)
    out = []
    for k, (marker_id, c) in enumerate(chosen):
        x, y, yaw = pose_from_corners(world[4 * k:4 * k + 4])
        side = float(np.mean(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)))
        out.append(Detection(marker_id, camera.name, x, y, yaw, side))
    return out
