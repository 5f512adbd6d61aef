"""Synthetic overhead camera frames: what each camera of a grid sees of the arena.

Rendering goes through the real camera model, so detection plus the inverse
mapping is a true test of the tracker:

- background (once per camera): every pixel's floor point is found by inverting
  the lens model (``cv2.undistortPoints`` on a coarse grid, interpolated with
  ``cv2.remap``) and the floor texture sampled there; walls are boxes whose
  edges are projected with ``cv2.projectPoints`` (distortion included) and
  painted far to near (painter's algorithm); uneven light is a vignette times a
  soft bright spot; a Gaussian blur models defocus;
- per frame: each robot (a disc of radius 0.06 m, top plate at the grid's plate
  height) is drawn in a small region at 4x supersampling: body hull, plate, and
  its ArUco DICT_4X4_50 marker (id = robot number, top edge towards the
  heading) warped by the homography of its four exactly projected corners,
  then area-averaged down, lit and blurred like the background; an occasional
  occluder (a bar, e.g. an arm or a cable) hides a marker; sensor noise is
  Gaussian, drawn from a per-camera bank at a random offset.

Everything random comes from ``numpy.random.default_rng([seed, frame, ...])``,
so a frame is a pure function of (grid, arena, seed, frame index, poses).
Walls are drawn under the robots: with the robots' 0.10 m wall clearance and
0.15 m walls, no camera of the default grid has a wall between it and a marker.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from swarm.arena import ROBOT_RADIUS_M, Arena
from tracker.camera import Camera, Grid

ARUCO_DICT = cv2.aruco.DICT_4X4_50
WALL_HEIGHT_M = 0.15
SUPERSAMPLE = 4
MARKER_CELL_PX = 16  # source pixels per marker cell
MARKER_CELLS = 6     # 4 x 4 bits plus a one-cell black border
BLACK, WHITE, PLATE, BODY = 25, 225, 225, 60

TruthPose = tuple[int, float, float, float]
"""(robot number, x_m, y_m, yaw_rad) in the arena frame."""


@dataclass(frozen=True)
class RenderOptions:
    noise_sigma: float = 2.0       # sensor noise, grey levels
    blur_sigma_px: float = 0.7     # defocus
    occlusion_prob: float = 0.02   # per camera and robot and frame
    light_min: float = 0.65        # darkest corner's gain

    def __post_init__(self) -> None:
        if self.noise_sigma < 0 or self.blur_sigma_px < 0 or not 0 <= self.occlusion_prob <= 1:
            raise ValueError(f"render options {self}: noise, blur >= 0; occlusion in 0..1")


def marker_corners(x: float, y: float, yaw: float, size: float, z: float) -> np.ndarray:
    """World corners (4 x 3) of a marker centred at (x, y, z), top edge towards ``yaw``,
    in ArUco order (top-left, top-right, bottom-right, bottom-left seen from above)."""
    h = size / 2
    local = np.array([[h, h], [h, -h], [-h, -h], [-h, h]])  # (forward, left)
    c, s = math.cos(yaw), math.sin(yaw)
    xy = local @ np.array([[c, s], [-s, c]]) + (x, y)
    return np.column_stack([xy, np.full(4, z)])


class _MarkerBank:
    """Padded marker images (marker plus a plate-coloured margin), built on demand."""

    PAD = MARKER_CELL_PX

    def __init__(self) -> None:
        self.dictionary = cv2.aruco.getPredefinedDictionary(ARUCO_DICT)
        self._images: dict[int, np.ndarray] = {}

    def image(self, marker_id: int) -> np.ndarray:
        img = self._images.get(marker_id)
        if img is None:
            side = MARKER_CELL_PX * MARKER_CELLS
            raw = cv2.aruco.generateImageMarker(self.dictionary, marker_id, side)
            raw = np.where(raw > 127, WHITE, BLACK).astype(np.uint8)
            img = cv2.copyMakeBorder(raw, self.PAD, self.PAD, self.PAD, self.PAD,
                                     cv2.BORDER_CONSTANT, value=PLATE)
            self._images[marker_id] = img
        return img

    def source_corners(self) -> np.ndarray:
        a = self.PAD - 0.5
        b = self.PAD + MARKER_CELL_PX * MARKER_CELLS - 0.5
        return np.array([[a, a], [b, a], [b, b], [a, b]], dtype=np.float32)


def _floor_texture(arena: Arena, rng: np.random.Generator, mm_per_px: float = 4.0) -> np.ndarray:
    """Grey floor with low-frequency mottling and 0.5 m tile seams, arena frame (row 0: y=0)."""
    w, h = int(arena.width_m * 1000 / mm_per_px), int(arena.height_m * 1000 / mm_per_px)
    coarse = rng.normal(0.0, 1.0, (h // 40 + 2, w // 40 + 2)).astype(np.float32)
    tex = 150 + 10 * cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    tex += rng.normal(0.0, 4.0, (h, w)).astype(np.float32)
    step = int(500 / mm_per_px)
    tex[::step, :] -= 25
    tex[:, ::step] -= 25
    return np.clip(tex, 0, 255).astype(np.float32)


def _floor_map(cam: Camera, arena: Arena, mm_per_px: float) -> tuple[np.ndarray, np.ndarray]:
    """For every pixel, the floor texture coordinates it sees (remap maps)."""
    step = 16
    us = np.arange(0, cam.width_px + step, step, dtype=np.float64)
    vs = np.arange(0, cam.height_px + step, step, dtype=np.float64)
    gu, gv = np.meshgrid(us, vs)
    floor = cam.to_plane(np.column_stack([gu.ravel(), gv.ravel()]), 0.0)
    tx = (floor[:, 0] * 1000 / mm_per_px).reshape(gu.shape).astype(np.float32)
    ty = (floor[:, 1] * 1000 / mm_per_px).reshape(gu.shape).astype(np.float32)
    pu, pv = np.meshgrid(np.arange(cam.width_px, dtype=np.float32) / step,
                         np.arange(cam.height_px, dtype=np.float32) / step)
    mx = cv2.remap(tx, pu, pv, cv2.INTER_LINEAR)
    my = cv2.remap(ty, pu, pv, cv2.INTER_LINEAR)
    return mx, my


def _polyline(cam: Camera, corners: np.ndarray, samples: int = 12) -> np.ndarray | None:
    """A projected closed polygon, each edge sampled so distortion bends it; None if behind."""
    pts = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        t = np.linspace(0.0, 1.0, samples, endpoint=False)[:, None]
        pts.append(a + t * (b - a))
    world = np.concatenate(pts)
    if np.any(cam.depth(world) <= 0.05):
        return None
    return cam.project(world)


def _gain_field(cam: Camera, rng: np.random.Generator, light_min: float) -> np.ndarray:
    h, w = cam.height_px, cam.width_px
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    sx, sy = rng.uniform(0.2, 0.8) * w, rng.uniform(0.2, 0.8) * h
    spot = np.exp(-((xx - sx) ** 2 + (yy - sy) ** 2) / (2 * (0.35 * w) ** 2))
    gain = (1.0 - (1.0 - light_min) * r2) * (0.85 + 0.2 * spot)
    return gain.astype(np.float32)


class Renderer:
    """Renders grey frames (uint8, H x W) of every camera of ``grid`` for truth poses."""

    def __init__(self, grid: Grid, arena: Arena, seed: int = 0,
                 options: RenderOptions | None = None) -> None:
        self.grid, self.arena, self.seed = grid, arena, seed
        self.options = options or RenderOptions()
        self.markers = _MarkerBank()
        rng = np.random.default_rng([seed, 7])
        mm_per_px = 4.0
        texture = _floor_texture(arena, rng, mm_per_px)
        self._gains: list[np.ndarray] = []
        self._backgrounds: list[np.ndarray] = []
        self._noise: list[tuple[np.ndarray, np.ndarray]] = []
        for i, cam in enumerate(grid.cameras):
            crng = np.random.default_rng([seed, 11, i])
            mx, my = _floor_map(cam, arena, mm_per_px)
            img = cv2.remap(texture, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=90)
            self._draw_walls(cam, img)
            gain = _gain_field(cam, crng, self.options.light_min)
            img = self._finish(img * gain)
            self._gains.append(gain)
            self._backgrounds.append(img)
            n = crng.normal(0.0, self.options.noise_sigma, (cam.height_px + 32, cam.width_px + 32))
            n = np.round(n)
            self._noise.append((np.clip(n, 0, 255).astype(np.uint8),
                                np.clip(-n, 0, 255).astype(np.uint8)))

    def _finish(self, img: np.ndarray) -> np.ndarray:
        s = self.options.blur_sigma_px
        if s > 0:
            img = cv2.GaussianBlur(img, (0, 0), s)
        return np.clip(img, 0, 255).astype(np.uint8)

    def _draw_walls(self, cam: Camera, img: np.ndarray) -> None:
        half = self.arena.wall_thickness_m / 2
        faces = []
        for wall in self.arena.walls:
            a, b = np.array([wall.x0, wall.y0]), np.array([wall.x1, wall.y1])
            d = (b - a) / np.linalg.norm(b - a)
            n = np.array([-d[1], d[0]]) * half
            a, b = a - d * half, b + d * half
            quad = np.array([a + n, b + n, b - n, a - n])
            top = np.column_stack([quad, np.full(4, WALL_HEIGHT_M)])
            base = np.column_stack([quad, np.zeros(4)])
            for k in range(4):
                side = np.array([base[k], base[(k + 1) % 4], top[(k + 1) % 4], top[k]])
                faces.append((side, 95.0))
            faces.append((top, 205.0))
        centre = cam.centre_m
        faces.sort(key=lambda f: -np.linalg.norm(f[0].mean(axis=0) - centre))
        for corners, shade in faces:
            poly = _polyline(cam, corners)
            if poly is not None:
                cv2.fillPoly(img, [np.round(poly * 16).astype(np.int32)], shade,
                             lineType=cv2.LINE_AA, shift=4)

    def render(self, poses: Sequence[TruthPose], frame: int = 0,
               references: bool = False) -> list[np.ndarray]:
        """One frame per camera for robots at ``poses``; ``references`` adds the floor markers."""
        return [self.render_camera(i, poses, frame, references)
                for i in range(len(self.grid.cameras))]

    def render_camera(self, index: int, poses: Sequence[TruthPose], frame: int = 0,
                      references: bool = False) -> np.ndarray:
        cam = self.grid.cameras[index]
        rng = np.random.default_rng([self.seed, frame, index])
        img = self._backgrounds[index].copy()
        things: list[tuple[int, np.ndarray, float]] = []
        if references:
            things += [(r.id, marker_corners(r.x_m, r.y_m, r.yaw_rad, r.size_m, 0.0), 0.0)
                       for r in self.grid.references]
        for number, x, y, yaw in poses:
            corners = marker_corners(x, y, yaw, self.grid.marker_size_m, self.grid.plate_height_m)
            things.append((int(number), corners, ROBOT_RADIUS_M))
        centre = cam.centre_m
        things.sort(key=lambda t: -np.linalg.norm(t[1].mean(axis=0) - centre))
        for marker_id, corners, radius in things:
            occlude = rng.random() < self.options.occlusion_prob
            self._draw_thing(index, img, marker_id, corners, radius, occlude, rng)
        pos, neg = self._noise[index]
        oy, ox = rng.integers(0, 32, 2)
        h, w = img.shape
        cv2.add(img, pos[oy:oy + h, ox:ox + w], dst=img)
        cv2.subtract(img, neg[oy:oy + h, ox:ox + w], dst=img)
        return img

    def _draw_thing(self, index: int, img: np.ndarray, marker_id: int, corners: np.ndarray,
                    radius: float, occlude: bool, rng: np.random.Generator) -> None:
        """Draws a marker (with a robot body when ``radius`` > 0) into ``img`` in place."""
        cam = self.grid.cameras[index]
        centre = corners.mean(axis=0)
        outline = [corners]
        if radius > 0:
            a = np.linspace(0, 2 * math.pi, 32, endpoint=False)
            ring = np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)])
            plate = np.column_stack([ring, np.full(len(a), centre[2])])
            base = np.column_stack([ring, np.zeros(len(a))])
            outline += [plate, base]
        world = np.concatenate(outline)
        if np.any(cam.depth(world) <= 0.05):
            return
        px = cam.project(world)
        h, w = img.shape
        margin = 4
        x0, y0 = np.floor(px.min(axis=0)).astype(int) - margin
        x1, y1 = np.ceil(px.max(axis=0)).astype(int) + margin
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if x1 - x0 < 2 * margin or y1 - y0 < 2 * margin:
            return
        S = SUPERSAMPLE
        # hi-res canvas: pixel centre of low-res (u, v) is at ((u - x0 + .5) S - .5, ...)
        to_hi = lambda p: (p - (x0, y0) + 0.5) * S - 0.5  # noqa: E731
        roi = self._backgrounds[index][y0:y1, x0:x1]
        gain = self._gains[index][y0:y1, x0:x1]
        canvas = cv2.resize((roi / gain).astype(np.float32), None, fx=S, fy=S,
                            interpolation=cv2.INTER_LINEAR)
        if radius > 0:
            body = cv2.convexHull(to_hi(px[4:]).astype(np.float32))
            cv2.fillPoly(canvas, [np.round(body * 16).astype(np.int32)], BODY,
                         lineType=cv2.LINE_AA, shift=4)
            plate_px = to_hi(px[4:36])
            cv2.fillPoly(canvas, [np.round(plate_px * 16).astype(np.int32)], PLATE,
                         lineType=cv2.LINE_AA, shift=4)
        H = cv2.getPerspectiveTransform(self.markers.source_corners(),
                                        to_hi(px[:4]).astype(np.float32))
        src = self.markers.image(marker_id).astype(np.float32)
        cv2.warpPerspective(src, H, (canvas.shape[1], canvas.shape[0]), dst=canvas,
                            flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
        if occlude:
            c = to_hi(px[:4]).mean(axis=0)
            ang = rng.uniform(0, math.pi)
            d = np.array([math.cos(ang), math.sin(ang)]) * canvas.shape[1]
            width = max(2, int(0.4 * np.linalg.norm(to_hi(px[0]) - to_hi(px[1]))))
            cv2.line(canvas, tuple(np.round(c - d).astype(int)), tuple(np.round(c + d).astype(int)),
                     40.0, width)
        small = cv2.resize(canvas, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
        lit = small * gain
        s = self.options.blur_sigma_px
        if s > 0:
            lit = cv2.GaussianBlur(lit, (0, 0), s)
        # keep the background at the region's rim (the blur there saw the region's edge)
        k = 2
        img[y0 + k:y1 - k, x0 + k:x1 - k] = np.clip(lit[k:-k, k:-k], 0, 255).astype(np.uint8)
