"""The paper's state vector (section 3.2), one definition for miner and agents.

For a robot and one other robot: ``<range_cm, theta_rad, vx_cmps, vy_cmps,
hx_cm, hy_cm>``: the distance to the other robot, the bearing to it in the
arena frame, the robot's own velocity, and its own vector to its next waypoint.
The miner adds the label ``clicked``.
"""

from __future__ import annotations

import math

FEATURES = ("range_cm", "theta_rad", "vx_cmps", "vy_cmps", "hx_cm", "hy_cm")


def state_vector(x_m: float, y_m: float, vx_mps: float, vy_mps: float,
                 wp: tuple[float, float] | None, other_x_m: float,
                 other_y_m: float) -> tuple[float, float, float, float, float, float]:
    dx, dy = other_x_m - x_m, other_y_m - y_m
    hx, hy = (0.0, 0.0) if wp is None else (wp[0] - x_m, wp[1] - y_m)
    return (100.0 * math.hypot(dx, dy), math.atan2(dy, dx), 100.0 * vx_mps, 100.0 * vy_mps,
            100.0 * hx, 100.0 * hy)
