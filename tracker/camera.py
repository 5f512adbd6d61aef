"""Pinhole cameras with Brown-Conrady lens distortion, and the camera grid file.

A camera is OpenCV's model (Zhang 2000; Brown 1966 radial/tangential
distortion ``k1 k2 p1 p2 k3``): a world point ``X`` (arena frame, metres, z up)
goes to the camera frame as ``R X + t`` and is projected with
``cv2.projectPoints``. The inverse map (:meth:`Camera.to_plane`) undistorts
pixels with ``cv2.undistortPoints`` and intersects the viewing ray with the
horizontal plane ``z = h`` (the robots' marker plane, or the floor).

A grid file (TOML, ``tracker/data/grid.toml``) lists the cameras (intrinsics,
distortion, pose as position plus yaw/pitch/roll of a downward-looking camera)
and the reference floor markers used by calibration. It loads into frozen
dataclasses that check themselves and name the file and field on error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from swarm.datafile import read_toml

DEFAULT_GRID = "default"

# a camera looking straight down: image x = arena x, image y = -arena y, optical axis = -z
_R_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


class GridError(ValueError):
    """A grid file that is missing or not what it should be."""


def rotation_down(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """World-to-camera rotation of a downward camera turned by yaw (about world z),
    then tilted by pitch (about the image x axis) and roll (about the image y axis)."""
    y, p, r = (math.radians(a) for a in (yaw_deg, pitch_deg, roll_deg))
    rz = np.array([[math.cos(y), -math.sin(y), 0.0], [math.sin(y), math.cos(y), 0.0],
                   [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(p), -math.sin(p)],
                   [0.0, math.sin(p), math.cos(p)]])
    ry = np.array([[math.cos(r), 0.0, math.sin(r)], [0.0, 1.0, 0.0],
                   [-math.sin(r), 0.0, math.cos(r)]])
    return ry @ rx @ _R_DOWN @ rz.T


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    """A 3-vector (any shape with three elements) as a tuple of Python floats."""
    x, y, z = (float(a) for a in np.ravel(v))
    return x, y, z


@dataclass(frozen=True)
class Camera:
    """One camera: name, image size, intrinsics, distortion and world-to-camera pose."""

    name: str
    width_px: int
    height_px: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, float, float, float, float]
    rvec: tuple[float, float, float]
    tvec: tuple[float, float, float]
    K: np.ndarray = field(init=False, repr=False, compare=False)
    D: np.ndarray = field(init=False, repr=False, compare=False)
    R: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        K = np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])
        R, _ = cv2.Rodrigues(np.asarray(self.rvec, dtype=np.float64))
        for name, value in (("K", K), ("D", np.asarray(self.dist, dtype=np.float64)), ("R", R)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def from_pose(cls, name: str, size: tuple[int, int], intrinsics: tuple[float, ...],
                  dist: tuple[float, ...], position_m: tuple[float, float, float],
                  yaw_deg: float, pitch_deg: float, roll_deg: float) -> Camera:
        R = rotation_down(yaw_deg, pitch_deg, roll_deg)
        t = -R @ np.asarray(position_m, dtype=np.float64)
        rvec, _ = cv2.Rodrigues(R)
        fx, fy, cx, cy = intrinsics
        k1, k2, p1, p2, k3 = dist
        return cls(name, size[0], size[1], fx, fy, cx, cy, (k1, k2, p1, p2, k3),
                   _vec3(rvec), _vec3(t))

    @property
    def centre_m(self) -> np.ndarray:
        """The camera's optical centre in the arena frame."""
        return -self.R.T @ np.asarray(self.tvec)

    def with_pose(self, rvec: np.ndarray, tvec: np.ndarray) -> Camera:
        return replace(self, rvec=_vec3(rvec), tvec=_vec3(tvec))

    def scaled(self, factor: float) -> Camera:
        """The same camera with the image resampled by ``factor`` (pixel centres kept)."""
        if factor == 1.0:
            return self
        c = lambda v: (v + 0.5) * factor - 0.5  # noqa: E731
        return replace(self, width_px=round(self.width_px * factor),
                       height_px=round(self.height_px * factor), fx=self.fx * factor,
                       fy=self.fy * factor, cx=c(self.cx), cy=c(self.cy))

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Pixels (N x 2) of world points (N x 3), through the lens distortion."""
        pts = np.ascontiguousarray(points_m, dtype=np.float64).reshape(-1, 1, 3)
        px, _ = cv2.projectPoints(pts, np.asarray(self.rvec), np.asarray(self.tvec), self.K,
                                  self.D)
        return px.reshape(-1, 2)

    def depth(self, points_m: np.ndarray) -> np.ndarray:
        """Distance along the optical axis (negative: behind the camera)."""
        return (np.asarray(points_m) @ self.R.T + np.asarray(self.tvec))[:, 2]

    def to_plane(self, pixels: np.ndarray, height_m: float) -> np.ndarray:
        """World points (N x 3) on the plane ``z = height_m`` seen at ``pixels`` (N x 2)."""
        px = np.ascontiguousarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        norm = cv2.undistortPoints(px, self.K, self.D).reshape(-1, 2)
        rays = np.column_stack([norm, np.ones(len(norm))]) @ self.R  # R^T r, row-wise
        centre = self.centre_m
        s = (height_m - centre[2]) / rays[:, 2]
        return centre + s[:, None] * rays


@dataclass(frozen=True)
class Reference:
    """A reference marker lying flat on the floor, for calibration (id, centre, size)."""

    id: int
    x_m: float
    y_m: float
    size_m: float
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Grid:
    """The camera grid and the marker geometry the tracker assumes."""

    cameras: tuple[Camera, ...]
    marker_size_m: float
    plate_height_m: float
    references: tuple[Reference, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        where = f"grid {self.source or '(in memory)'}"
        names = [c.name for c in self.cameras]
        if not names or len(set(names)) != len(names):
            raise GridError(f"{where}: cameras: expected at least one, with unique names")
        if not 0.0 < self.marker_size_m < 0.12:
            raise GridError(f"{where}: marker_size_m {self.marker_size_m}: expected 0..0.12 "
                            "(it must fit on the robot's top plate)")
        if not 0.0 <= self.plate_height_m < 1.0:
            raise GridError(f"{where}: plate_height_m {self.plate_height_m}: expected 0..1")
        ids = [r.id for r in self.references]
        if len(set(ids)) != len(ids):
            raise GridError(f"{where}: reference: marker ids must be unique")

    def scaled(self, factor: float) -> Grid:
        return replace(self, cameras=tuple(c.scaled(factor) for c in self.cameras))


def _grid_path(name: str) -> Path:
    path = Path(name)
    if path.suffix == ".toml" or path.exists():
        return path
    stem = "grid" if name == DEFAULT_GRID else name
    return Path(str(resources.files("tracker") / "data" / f"{stem}.toml"))


def _num(table: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise GridError(f"{where}: {key!r} must be a number, got {value!r}")
    return float(value)


def _nums(table: dict[str, Any], key: str, where: str, n: int,
          default: list[float] | None = None) -> tuple[float, ...]:
    value = table.get(key, default)
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and math.isfinite(v) for v in value)):
        raise GridError(f"{where}: {key!r} must be a list of {n} numbers, got {value!r}")
    return tuple(float(v) for v in value)


def _camera(table: dict[str, Any], index: int, defaults: dict[str, Any], where: str) -> Camera:
    merged = {**defaults, **table}
    here = f"{where}: camera[{index}] {table.get('name', '?')!r}"
    name = merged.get("name")
    if not isinstance(name, str) or not name:
        raise GridError(f"{here}: 'name' must be a non-empty string")
    size = _nums(merged, "size_px", here, 2)
    if not all(s >= 16 and s == int(s) for s in size):
        raise GridError(f"{here}: 'size_px' must be two integers >= 16, got {size}")
    fx, fy, cx, cy = _nums(merged, "intrinsics", here, 4)
    if fx <= 0 or fy <= 0:
        raise GridError(f"{here}: 'intrinsics' fx, fy must be positive")
    dist = _nums(merged, "distortion", here, 5, [0.0] * 5)
    if "rvec" in merged or "tvec" in merged:
        return Camera(name, int(size[0]), int(size[1]), fx, fy, cx, cy,
                      dist, _nums(merged, "rvec", here, 3),  # type: ignore[arg-type]
                      _nums(merged, "tvec", here, 3))  # type: ignore[arg-type]
    pos = _nums(merged, "position_m", here, 3)
    if pos[2] <= 0.3:
        raise GridError(f"{here}: 'position_m' z {pos[2]} m: expected the camera above 0.3 m")
    return Camera.from_pose(name, (int(size[0]), int(size[1])), (fx, fy, cx, cy), dist,
                            pos, _num(merged, "yaw_deg", here, 0.0),  # type: ignore[arg-type]
                            _num(merged, "pitch_deg", here, 0.0),
                            _num(merged, "roll_deg", here, 0.0))


def load_grid(name: str = DEFAULT_GRID) -> Grid:
    """A grid by name (``default``) or path."""
    path = _grid_path(name)
    where = f"grid {path}"
    data = read_toml(path, where, GridError)
    defaults = data.get("camera_defaults", {})
    cams = data.get("camera")
    if not isinstance(cams, list) or not all(isinstance(c, dict) for c in cams):
        raise GridError(f"{where}: expected [[camera]] tables")
    cameras = tuple(_camera(c, i, defaults, where) for i, c in enumerate(cams))
    refs = []
    for i, r in enumerate(data.get("reference", [])):
        here = f"{where}: reference[{i}]"
        rid = r.get("id")
        if not isinstance(rid, int) or isinstance(rid, bool) or not 0 <= rid < 50:
            raise GridError(f"{here}: 'id' must be a DICT_4X4_50 id 0..49, got {rid!r}")
        refs.append(Reference(rid, _num(r, "x_m", here), _num(r, "y_m", here),
                              _num(r, "size_m", here, data.get("reference_size_m", 0.1)),
                              _num(r, "yaw_rad", here, 0.0)))
    return Grid(cameras, _num(data, "marker_size_m", where), _num(data, "plate_height_m", where),
                tuple(refs), str(path))


def grid_toml(grid: Grid, comment: str = "") -> str:
    """The grid as TOML, cameras as rvec/tvec (what calibration writes)."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += [f"marker_size_m = {grid.marker_size_m!r}",
              f"plate_height_m = {grid.plate_height_m!r}", ""]
    for c in grid.cameras:
        lines += ["[[camera]]", f'name = "{c.name}"', f"size_px = [{c.width_px}, {c.height_px}]",
                  f"intrinsics = [{c.fx!r}, {c.fy!r}, {c.cx!r}, {c.cy!r}]",
                  "distortion = [" + ", ".join(repr(v) for v in c.dist) + "]",
                  "rvec = [" + ", ".join(repr(v) for v in c.rvec) + "]",
                  "tvec = [" + ", ".join(repr(v) for v in c.tvec) + "]", ""]
    for r in grid.references:
        lines += ["[[reference]]", f"id = {r.id}", f"x_m = {r.x_m!r}", f"y_m = {r.y_m!r}",
                  f"size_m = {r.size_m!r}", f"yaw_rad = {r.yaw_rad!r}", ""]
    return "\n".join(lines)
