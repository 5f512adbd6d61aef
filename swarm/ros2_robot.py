"""``clickswarm ros2-robot``: a stand-in ROS 2 differential-drive base.

It knows nothing of clickswarm: it speaks only the ROS 2 wire (:mod:`swarm.ros2`), as a
TurtleBot's or any ros2_control base's driver does. It takes commands of one type,
``--cmd-type twist`` (``geometry_msgs/msg/Twist``, a Humble base) or ``twist_stamped``
(``TwistStamped``, ros2_control's diff_drive_controller on Jazzy), on ``--cmd-topic``
(default ``<ns>/cmd_vel``), and declares that type in its subscription token, as
rmw_zenoh does, so an agent on ``--cmd-type auto`` finds it. It follows them under
acceleration limits (a unicycle: forward speed and turn rate), publishes
``nav_msgs/Odometry`` on ``--odom-topic`` (default ``<ns>/odom``) at 30 Hz in its
``odom`` frame (zero where it started), and stops at once when no command came for 0.5 s
(the usual base watchdog), so a robot whose agent died does not drive on.

Commands of the other type it counts and never acts on, as a real base would not hear
them: on rmw_zenoh they are on another data key (type and hash are in it), which it
listens to without a token, so the ROS graph shows only the type it takes; on the bridge
wire both types share one key, and one of the other type fails to decode as its own and
is counted with the malformed (a DDS reader behind the bridge drops it too). At exit it
logs its counts (INFO) and, with ``--stats FILE``, writes them as JSON: a contract for
tests and launchers, where the log line is worded for people and hidden at the default
log level.

It runs on wall time; ``--speed S`` runs its clock S times faster, to match a world
played at ``--speed S``. The game configuration and robot id give its limits and, for
the log, where in the arena it stands; it reads nothing else of the game.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarm import bus, commandline, ros2
from swarm.arena import TOP_SPEED_MPS, load_game
from swarm.drive import MAX_TURN_RADPS, wrap
from swarm.options import CONFIG, ROBOTS, SPEED, add_arguments, check_speed, from_args, opt, shared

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
    """The stand-in base's flags (:mod:`swarm.options`)."""

    namespace: str = opt("/tb1", "the robot's ROS namespace")
    config: str = shared(CONFIG, help="game configuration (for its start place and limits)")
    robot: str = opt("r1", "which robot of the configuration it is", flag="--id",
                     aliases=("--robot",))
    robots: int | None = shared(ROBOTS)
    ros2_wire: str = opt("rmw_zenoh", "ROS 2 on zenoh: rmw_zenoh's keys, or "
                         "zenoh-bridge-ros2dds's", choices=ros2.WIRES)
    ros2_domain: int | None = opt(None, "ROS domain id (default: ROS_DOMAIN_ID, else 0)",
                                  metavar="ID")
    speed: float = shared(SPEED, help="run the base's clock this many times faster than the "
                          "wall (0 < S <= 100; a world played at --speed S)")
    cmd_topic: str = opt("cmd_vel", "its command topic, relative to the namespace or absolute "
                         "(diff_drive_controller/cmd_vel as ros2_control has it)",
                         metavar="TOPIC")
    odom_topic: str = opt("odom", "its odometry topic, as --cmd-topic", metavar="TOPIC")
    cmd_type: str = opt("twist", "the one command type it takes: Twist (a Humble base) or "
                        "TwistStamped (ros2_control's diff_drive_controller on Jazzy)",
                        metavar="twist|twist_stamped")
    stats: str | None = opt(None, "write its counts (commands, of another type, dropped, "
                            "watchdog stops) and final pose as JSON at exit", metavar="FILE")

    def __post_init__(self) -> None:
        check_speed(self.speed)
        ros2.topic_name(self.cmd_topic, "--cmd-topic")
        ros2.topic_name(self.odom_topic, "--odom-topic")
        ros2.check_cmd_type(self.cmd_type, "--cmd-type", tuple(ros2.COMMAND_TYPES))
        if self.stats is not None and not Path(self.stats).parent.is_dir():
            raise ValueError(f"--stats {self.stats}: no such directory "
                             f"{Path(self.stats).parent}")


def write_stats(path: str, stats: dict[str, Any]) -> None:
    """Whole or not at all: a reader never sees half a file."""
    tmp = Path(f"{path}.tmp")
    tmp.write_text(json.dumps(stats) + "\n")
    os.replace(tmp, path)


def main(options: RobotOptions, bus_options: bus.BusOptions,
         stop: threading.Event | None = None) -> int:
    game = load_game(options.config, options.robots)
    start = game.start(options.robot, "--robot")
    wire = ros2.Wire(options.ros2_wire, options.ros2_domain, options.namespace)
    ros2.BaseTopics(options.cmd_topic, options.odom_topic).check_distinct(wire)
    msgtype = ros2.COMMAND_TYPES[options.cmd_type]
    (other,) = set(ros2.COMMAND_TYPES.values()) - {msgtype}
    short = msgtype.rsplit("/", 1)[1]
    base = DiffDriveBase()
    lock = threading.Lock()
    counts = {"commands": 0, "other_type": 0, "dropped": 0}
    stop = bus.stop_on_signals(stop)

    def on_command(msg: Any) -> None:
        try:
            v, w = ros2.twist_values(msg)
            with lock:
                base.command(v, w, time.monotonic())
                counts["commands"] += 1
        except ValueError as exc:
            on_malformed(str(exc))

    def on_other_type(msg: Any) -> None:  # counted, never acted on
        with lock:
            counts["other_type"] += 1

    def on_malformed(reason: str) -> None:
        with lock:
            counts["dropped"] += 1
        log.debug("ros2-robot %s: dropped a command: %s", wire.namespace, reason)

    with bus.open_session(bus_options) as session:
        node = ros2.Node(session, wire, "diff_drive_base")
        odom = node.publisher(options.odom_topic, ros2.ODOMETRY)
        node.subscribe(options.cmd_topic, msgtype, on_command, on_malformed)
        if wire.kind == "rmw_zenoh":  # another key: heard, not advertised
            node.subscribe(options.cmd_topic, other, on_other_type, on_malformed,
                           advertise=False)
        log.info("ros2-robot %s up (%s, domain %d): %s on %s, odometry on %s, at %s's start "
                 "place (%.2f, %.2f) of %s", wire.namespace, wire.kind, wire.domain, short,
                 wire.topic(options.cmd_topic), wire.topic(options.odom_topic), options.robot,
                 start.x_m, start.y_m, game.name)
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
    log.info("ros2-robot %s: %d %s (%s), %d of another type ignored, %d dropped, "
             "%d watchdog stops", wire.namespace, counts["commands"], options.cmd_topic, short,
             counts["other_type"], counts["dropped"], base.watchdog_stops)
    if options.stats:
        write_stats(options.stats, {
            "namespace": wire.namespace, "wire": wire.kind,
            "cmd_topic": wire.topic(options.cmd_topic), "cmd_type": msgtype,
            "odom_topic": wire.topic(options.odom_topic), **counts,
            "watchdog_stops": base.watchdog_stops,
            "x_m": base.x_m, "y_m": base.y_m, "yaw_rad": base.yaw_rad})
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "ros2-robot", """
            a stand-in ROS 2 base: Twist on cmd_vel in, Odometry on odom out

            A differential-drive base that speaks only the ROS 2 wire, as a TurtleBot's driver
            does: it takes commands of one type (--cmd-type) on --cmd-topic, follows them under
            acceleration limits, publishes nav_msgs/Odometry on --odom-topic at 30 Hz and stops
            when no command came for 0.5 s. clickswarm play --drive ros2 starts one per robot.""",
        examples=["clickswarm ros2-robot --namespace /tb1 --id r1 --config A",
                  "clickswarm ros2-robot --namespace /tb2 --id r2 --cmd-type twist_stamped"],
        func=lambda a: main(from_args(RobotOptions, a), bus.BusOptions.from_args(a)))
    add_arguments(p, RobotOptions)
    bus.add_bus_arguments(p)
