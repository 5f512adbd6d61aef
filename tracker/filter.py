"""Per-robot filter: constant-velocity Kalman filter for position, alpha-beta for heading.

Position and velocity ``[x, y, vx, vy]`` follow the discrete white-noise
acceleration model (Bar-Shalom, Li & Kirubarajan 2001, "Estimation with
Applications to Tracking and Navigation", section 6.3.2): ``F = [[I, dt I],
[0, I]]``, ``Q = sigma_a^2 [[dt^4/4 I, dt^3/2 I], [dt^3/2 I, dt^2 I]]``,
measurement ``H = [I 0]`` with noise ``sigma_z^2 I``. Heading and turn rate use
an alpha-beta filter on the wrapped innovation (Kalata 1984). A track that is
not measured for ``timeout_s`` or jumps farther than ``jump_m`` restarts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class FilterConfig:
    sigma_a_mps2: float = 1.0     # white acceleration noise
    sigma_z_m: float = 0.001      # measurement noise (fused marker centre)
    alpha: float = 0.95           # heading gain (the fused heading is good to ~0.2 deg)
    beta: float = 0.4             # turn-rate gain
    timeout_s: float = 1.0
    jump_m: float = 0.3


@dataclass
class Track:
    """The filter state of one robot."""

    config: FilterConfig
    t_s: float
    x: np.ndarray                 # [x, y, vx, vy]
    P: np.ndarray
    yaw: float
    yaw_rate: float = 0.0
    last_seen_s: float = field(default=0.0)

    @classmethod
    def start(cls, config: FilterConfig, t_s: float, x: float, y: float, yaw: float) -> Track:
        P = np.diag([config.sigma_z_m ** 2] * 2 + [0.2 ** 2] * 2)
        return cls(config, t_s, np.array([x, y, 0.0, 0.0]), P, yaw, 0.0, t_s)

    def predicted(self, t_s: float) -> tuple[float, float]:
        dt = max(t_s - self.t_s, 0.0)
        return float(self.x[0] + dt * self.x[2]), float(self.x[1] + dt * self.x[3])

    def update(self, t_s: float, x: float, y: float, yaw: float) -> None:
        dt = t_s - self.t_s
        if dt > 0:
            F = np.eye(4)
            F[0, 2] = F[1, 3] = dt
            q = self.config.sigma_a_mps2 ** 2
            Q = q * np.array([[dt ** 4 / 4, 0, dt ** 3 / 2, 0], [0, dt ** 4 / 4, 0, dt ** 3 / 2],
                              [dt ** 3 / 2, 0, dt ** 2, 0], [0, dt ** 3 / 2, 0, dt ** 2]])
            self.x = F @ self.x
            self.P = F @ self.P @ F.T + Q
            self.yaw = wrap(self.yaw + dt * self.yaw_rate)
        r = self.config.sigma_z_m ** 2
        S = self.P[:2, :2] + r * np.eye(2)
        K = self.P[:, :2] @ np.linalg.inv(S)
        self.x = self.x + K @ (np.array([x, y]) - self.x[:2])
        self.P = (np.eye(4) - K[:, :2] @ np.eye(2, 4)) @ self.P
        innovation = wrap(yaw - self.yaw)
        self.yaw = wrap(self.yaw + self.config.alpha * innovation)
        if dt > 0:
            self.yaw_rate += self.config.beta * innovation / dt
        self.t_s = max(self.t_s, t_s)
        self.last_seen_s = t_s


class Filters:
    """Tracks of every robot, keyed by marker id."""

    def __init__(self, config: FilterConfig | None = None) -> None:
        self.config = config or FilterConfig()
        self.tracks: dict[int, Track] = {}

    def predictions(self, t_s: float) -> dict[int, tuple[float, float]]:
        return {k: tr.predicted(t_s) for k, tr in self.tracks.items()
                if t_s - tr.last_seen_s <= self.config.timeout_s}

    def update(self, marker_id: int, t_s: float, x: float, y: float, yaw: float) -> Track:
        tr = self.tracks.get(marker_id)
        stale = (tr is None or t_s < tr.t_s or t_s - tr.last_seen_s > self.config.timeout_s
                 or math.hypot(*np.subtract(tr.predicted(t_s), (x, y))) > self.config.jump_m)
        if stale:
            tr = self.tracks[marker_id] = Track.start(self.config, t_s, x, y, yaw)
        else:
            assert tr is not None
            tr.update(t_s, x, y, yaw)
        return tr
