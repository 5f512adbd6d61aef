"""``clickswarm ros2-robot``: a stand-in ROS 2 differential-drive base.

It knows nothing of clickswarm: it speaks only the ROS 2 wire (:mod:`swarm.ros2`), as a
TurtleBot's or any ros2_control base's driver does. It takes ``geometry_msgs/Twist`` on
``<ns>/cmd_vel``, follows it under acceleration limits (a unicycle: forward speed and
turn rate), publishes ``nav_msgs/Odometry`` on ``<ns>/odom`` at 30 Hz in its ``odom``
frame (zero where it started), and stops at once when no ``cmd_vel`` came for 0.5 s
(the usual base watchdog), so a robot whose agent died does not drive on.

It runs on wall time; ``--speed S`` runs its clock S times faster, to match a world
played at ``--speed S``. The game configuration and robot id give its limits and, for
the log, where in the arena it stands; it reads nothing else of the game.
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Any

from swarm import bus, ros2
from swarm.arena import TOP_SPEED_MPS, load_game
from swarm.drive import MAX_TURN_RADPS, wrap

log = logging.getLogger(__name__)

ODOM_HZ = 30.0
WATCHDOG_S = 0.5
ACCEL_MPS2 = 1.0
TURN_ACCEL_RADPS2 = 8.0


@dataclass
class DiffDriveBase:
    """The base's kinematics, free of the wire: commands in, pose and velocity out."""

    max_speed_mps: float = TOP_SPEED_MPS
    max_turn_radps: float = MAX_TURN_RADPS
    accel_mps2: float = ACCEL_MPS2
    turn_accel_radps2: float = TURN_ACCEL_RADPS2
    watchdog_s: float = WATCHDOG_S
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    v_mps: float = 0.0
    w_radps: float = 0.0
    target: tuple[float, float] = (0.0, 0.0)
    commanded_at_s: float = -math.inf
    watchdog_stops: int = 0

    def command(self, v_mps: float, w_radps: float, now_s: float) -> None:
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            raise ValueError(f"cmd_vel ({v_mps}, {w_radps}): not finite")
        self.target = (max(-self.max_speed_mps, min(self.max_speed_mps, v_mps)),
                       max(-self.max_turn_radps, min(self.max_turn_radps, w_radps)))
        self.commanded_at_s = now_s

    def step(self, dt_s: float, now_s: float) -> None:
        """Advance ``dt_s`` (its own clock); ``now_s`` is the wall time, for the watchdog."""
        if now_s - self.commanded_at_s > self.watchdog_s:
            if (self.v_mps, self.w_radps, self.target) != (0.0, 0.0, (0.0, 0.0)):
                self.watchdog_stops += 1
            self.v_mps = self.w_radps = 0.0  # stop at once: no command is no permission
            self.target = (0.0, 0.0)
            return

        def toward(value: float, goal: float, rate: float) -> float:
            return value + max(-rate * dt_s, min(rate * dt_s, goal - value))

        self.v_mps = toward(self.v_mps, self.target[0], self.accel_mps2)
        self.w_radps = toward(self.w_radps, self.target[1], self.turn_accel_radps2)
        mid = self.yaw_rad + 0.5 * self.w_radps * dt_s
        self.x_m += self.v_mps * dt_s * math.cos(mid)
        self.y_m += self.v_mps * dt_s * math.sin(mid)
        self.yaw_rad = wrap(self.yaw_rad + self.w_radps * dt_s)


@dataclass(frozen=True)
class RobotOptions:
    namespace: str = "/tb1"
    config: str = "A"
    robot: str = "r1"
    robots: int | None = None
    wire: str = "rmw_zenoh"
    domain: int | None = None
    speed: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.speed <= 100.0:
            raise ValueError(f"--speed {self.speed}: expected 0 < speed <= 100")


def main(options: RobotOptions, bus_options: bus.BusOptions,
         stop: threading.Event | None = None) -> int:
    game = load_game(options.config, options.robots)
    start = game.start(options.robot, "--robot")
    wire = ros2.Wire(options.wire, options.domain, options.namespace)
    base = DiffDriveBase()
    lock = threading.Lock()
    counts = {"cmd_vel": 0, "dropped": 0}
    stop = bus.stop_on_signals(stop)

    def on_cmd_vel(msg: Any) -> None:
        try:
            v, w = ros2.twist_values(msg)
            with lock:
                base.command(v, w, time.monotonic())
                counts["cmd_vel"] += 1
        except ValueError as exc:
            on_malformed(str(exc))

    def on_malformed(reason: str) -> None:
        with lock:
            counts["dropped"] += 1
        log.debug("ros2-robot %s: dropped a cmd_vel: %s", wire.namespace, reason)

    with bus.open_session(bus_options) as session:
        node = ros2.Node(session, wire, "diff_drive_base")
        odom = node.publisher("odom", ros2.ODOMETRY)
        node.subscribe("cmd_vel", ros2.TWIST, on_cmd_vel, on_malformed)
        log.info("ros2-robot %s up (%s, domain %d) at %s's start place (%.2f, %.2f) of %s",
                 wire.namespace, wire.kind, wire.domain, options.robot, start.x_m, start.y_m,
                 game.name)
        period = 1.0 / ODOM_HZ
        last = next_at = time.monotonic()
        try:
            while not stop.is_set():
                now = time.monotonic()
                with lock:
                    base.step((now - last) * options.speed, now)
                    snapshot = (base.x_m, base.y_m, base.yaw_rad, base.v_mps, base.w_radps)
                last = now
                odom.put(ros2.odometry(time.time_ns(), *snapshot))
                next_at += period
                stop.wait(max(0.0, next_at - time.monotonic()))
        finally:
            node.close()
    log.info("ros2-robot %s: %d cmd_vel, %d dropped, %d watchdog stops", wire.namespace,
             counts["cmd_vel"], counts["dropped"], base.watchdog_stops)
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ros2-robot", help="a stand-in ROS 2 differential-drive base "
                       "(Twist on cmd_vel in, Odometry on odom out)")
    p.add_argument("--namespace", default="/tb1", help="the robot's ROS namespace")
    p.add_argument("--config", default="A", help="game configuration (for its start place "
                   "and limits)")
    p.add_argument("--robot", default="r1", help="which robot of the configuration it is")
    p.add_argument("--robots", type=int, help="number of robots (default: the configuration's)")
    ros2.add_wire_arguments(p)
    p.add_argument("--speed", type=float, default=1.0,
                   help="run the base's clock this many times faster than the wall")
    bus.add_bus_arguments(p)
    p.set_defaults(func=lambda a: main(
        RobotOptions(a.namespace, a.config, a.robot, a.robots, a.ros2_wire, a.ros2_domain,
                     a.speed), bus.BusOptions.from_args(a)))
