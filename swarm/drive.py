"""Drives and the waypoint controller: sim today, hardware later.

An agent never asks whether it drives a simulated or a real robot (the
Robotarium's rule): it computes a command ``(v, w)`` from its pose estimate
with :func:`turn_then_drive` (toward its next waypoint) or :func:`follow_velocity`
(a velocity its policy chose) and hands it to a :class:`Drive`. ``SimDrive`` is
an ideal unicycle integrated exactly over one tick; it is also the ground truth
the referee and the synthetic camera renderer use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from swarm.arena import TOP_SPEED_MPS

MAX_TURN_RADPS = 1.5
HEADING_TOLERANCE_RAD = 0.08
FOLLOW_TOLERANCE_RAD = math.pi / 6  # follow_velocity drives while turning below this error


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class PoseEstimate:
    x_m: float
    y_m: float
    yaw_rad: float


class Drive(Protocol):
    def apply(self, v_mps: float, w_radps: float, dt_s: float) -> None: ...
    def truth(self) -> tuple[float, float, float, float, float]: ...


def turn_then_drive(pose: PoseEstimate, target: tuple[float, float], dt_s: float,
                    max_speed: float = TOP_SPEED_MPS) -> tuple[float, float]:
    """Turn in place until facing the target, then drive straight at it.

    Returns (v_mps, w_radps) such that one tick never overshoots the target."""
    dx, dy = target[0] - pose.x_m, target[1] - pose.y_m
    dist = math.hypot(dx, dy)
    if dist < 1e-6:
        return 0.0, 0.0
    err = wrap(math.atan2(dy, dx) - pose.yaw_rad)
    w = max(-MAX_TURN_RADPS, min(MAX_TURN_RADPS, err / dt_s))
    if abs(err) > HEADING_TOLERANCE_RAD:
        return 0.0, w
    return min(max_speed, dist / dt_s), w


def follow_velocity(pose: PoseEstimate, velocity: tuple[float, float], dt_s: float,
                    max_speed: float = TOP_SPEED_MPS) -> tuple[float, float]:
    """Track a velocity (m/s, arena frame) with the unicycle: turn toward it and,
    once the heading is within ``FOLLOW_TOLERANCE_RAD`` of it, drive at its speed
    projected on the heading (the part of it the unicycle can do now).

    Returns (v_mps, w_radps). Below the tolerance the displacement of a tick differs
    from ``velocity * dt_s`` by at most ``speed * dt_s * sin(FOLLOW_TOLERANCE_RAD)``."""
    speed = min(math.hypot(*velocity), max_speed)
    if speed < 1e-6:
        return 0.0, 0.0
    err = wrap(math.atan2(velocity[1], velocity[0]) - pose.yaw_rad)
    w = max(-MAX_TURN_RADPS, min(MAX_TURN_RADPS, err / dt_s))
    if abs(err) > FOLLOW_TOLERANCE_RAD:
        return 0.0, w
    return speed * math.cos(err), w


class SimDrive:
    """An ideal unicycle: exact integration of (v, w) over each tick."""

    def __init__(self, x_m: float, y_m: float, yaw_rad: float) -> None:
        self.x, self.y, self.yaw = x_m, y_m, yaw_rad
        self.vx = self.vy = 0.0
        self.travelled_m = 0.0

    def apply(self, v_mps: float, w_radps: float, dt_s: float) -> None:
        x0, y0 = self.x, self.y
        if abs(w_radps) < 1e-9:
            self.x += v_mps * dt_s * math.cos(self.yaw)
            self.y += v_mps * dt_s * math.sin(self.yaw)
        else:
            r = v_mps / w_radps
            yaw1 = self.yaw + w_radps * dt_s
            self.x += r * (math.sin(yaw1) - math.sin(self.yaw))
            self.y -= r * (math.cos(yaw1) - math.cos(self.yaw))
        self.yaw = wrap(self.yaw + w_radps * dt_s)
        self.vx, self.vy = (self.x - x0) / dt_s, (self.y - y0) / dt_s
        self.travelled_m += math.hypot(self.x - x0, self.y - y0)

    def truth(self) -> tuple[float, float, float, float, float]:
        return self.x, self.y, self.yaw, self.vx, self.vy
