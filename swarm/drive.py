"""Drives and the waypoint controller: a simulated body or a ROS 2 robot.

An agent never asks whether it drives a simulated or a real robot (the
Robotarium's rule): it computes a command ``(v, w)`` from its pose estimate
with :func:`turn_then_drive` (toward its next waypoint) or :func:`follow_velocity`
(a velocity its policy chose) and hands it to a :class:`Drive`, which also reports
where the body is (:meth:`Drive.state`, arena frame).

- ``SimDrive`` is an ideal unicycle integrated exactly over one tick; it is also the
  ground truth the referee and the synthetic camera renderer use.
- ``Ros2Drive`` is a ROS 2 differential base seen through two functions, one that
  sends a command (a Twist or TwistStamped, whichever the base takes) and one that is
  called with each Odometry (the wire is :mod:`swarm.ros2`). Odometry is in the robot's
  ``odom`` frame, whose origin in the arena (:class:`OdomFrame`) is the robot's start
  place. Safety as ROS bases expect: commands clamped to the game's speed and turn rate,
  a zero command on stop (pause, game end, agent exit), and the command re-sent every
  ``REPUBLISH_S`` while moving, so a base's 0.5 s cmd_vel watchdog never fires while its
  agent lives.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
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


@dataclass(frozen=True)
class DriveState:
    """Where a drive's body is, arena frame: pose and velocity."""

    x_m: float
    y_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float


class Drive(Protocol):
    simulated: bool  # its state is the ground truth (a simulation), not a robot's report
    travelled_m: float
    dropped: int  # malformed reports from the body, dropped

    def apply(self, v_mps: float, w_radps: float, dt_s: float) -> None:
        """Command (v, w) for the next ``dt_s``."""

    def state(self) -> DriveState | None:
        """The latest pose and velocity (None while the body has not reported yet)."""

    def keepalive(self) -> None:
        """Called between ticks: re-send what the body needs to keep its command."""

    def stop(self) -> None:
        """Zero speed now."""

    def wait_ready(self, timeout_s: float) -> bool:
        """Block until the body has reported its state (False after ``timeout_s``)."""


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

    simulated = True
    dropped = 0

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

    def state(self) -> DriveState:
        return DriveState(self.x, self.y, self.yaw, self.vx, self.vy)

    def keepalive(self) -> None:
        pass

    def stop(self) -> None:
        self.vx = self.vy = 0.0

    def wait_ready(self, timeout_s: float) -> bool:
        return True


@dataclass(frozen=True)
class OdomFrame:
    """The arena pose of a robot's ``odom`` frame origin (where its odometry reads 0)."""

    x_m: float
    y_m: float
    yaw_rad: float

    @classmethod
    def parse(cls, spec: str) -> OdomFrame:
        """``X,Y,YAW`` (m, m, rad), as ``--odom-origin`` takes it."""
        try:
            x, y, yaw = (float(v) for v in spec.split(","))
        except ValueError:
            raise ValueError(f"--odom-origin {spec!r}: expected X,Y,YAW in m, m, rad") from None
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise ValueError(f"--odom-origin {spec!r}: expected finite numbers")
        return cls(x, y, yaw)

    def to_arena(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return self.x_m + c * x - s * y, self.y_m + s * x + c * y, wrap(self.yaw_rad + yaw)


REPUBLISH_S = 0.05  # 20 Hz: twice what a base's 0.5 s watchdog and ROS habit (10 Hz) want
ZERO_REPEAT_S = 0.5  # after a stop, the zero Twist goes on this long, then the wire is quiet


class Ros2Drive:
    """A ROS 2 differential base: ``send(v, w)`` puts a command on its command topic;
    :meth:`on_odometry` takes each Odometry (odom frame; called on the wire's thread)."""

    simulated = False

    def __init__(self, send: Callable[[float, float], None], origin: OdomFrame,
                 max_speed_mps: float = TOP_SPEED_MPS, max_turn_radps: float = MAX_TURN_RADPS,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._send, self.origin = send, origin
        self.max_speed, self.max_turn = max_speed_mps, max_turn_radps
        self._clock = clock
        self._command = (0.0, 0.0)
        self._sent_at = -math.inf
        self._zero_since = -math.inf
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._state: DriveState | None = None
        self.travelled_m = 0.0
        self.dropped = 0
        self.reports = 0

    def apply(self, v_mps: float, w_radps: float, dt_s: float) -> None:
        v = max(-self.max_speed, min(self.max_speed, v_mps))
        w = max(-self.max_turn, min(self.max_turn, w_radps))
        if (v, w) == (0.0, 0.0) and self._command != (0.0, 0.0):
            self._zero_since = self._clock()
        self._command = (v, w)
        self._put()

    def stop(self) -> None:
        self.apply(0.0, 0.0, 0.0)

    def keepalive(self) -> None:
        now = self._clock()
        if now - self._sent_at < REPUBLISH_S:
            return
        if self._command != (0.0, 0.0) or now - self._zero_since < ZERO_REPEAT_S:
            self._put()

    def _put(self) -> None:
        self._sent_at = self._clock()
        self._send(*self._command)

    def on_odometry(self, x: float, y: float, yaw: float, v: float, w: float) -> None:
        ax, ay, ayaw = self.origin.to_arena(x, y, yaw)
        with self._lock:
            if self._state is not None:
                self.travelled_m += math.hypot(ax - self._state.x_m, ay - self._state.y_m)
            self._state = DriveState(ax, ay, ayaw, v * math.cos(ayaw), v * math.sin(ayaw))
            self.reports += 1
        self._ready.set()

    def on_malformed(self, reason: str) -> None:
        with self._lock:
            self.dropped += 1

    def state(self) -> DriveState | None:
        with self._lock:
            return self._state

    def wait_ready(self, timeout_s: float) -> bool:
        return self._ready.wait(timeout_s)
