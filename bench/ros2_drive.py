"""The ROS 2 path: what a message costs, and whether a team of ROS 2 robots holds its rate.

1. Encode + decode per message, side by side in one process: clickswarm's JSON Pose
   (``swarm.messages``) against the ROS 2 wire's Twist and TwistStamped (CDR + rmw_zenoh
   attachment; the TwistStamped stamped with the wall time, as a Jazzy ros2_control base
   takes it) and Odometry (CDR), all through rosbags, as the agent and the stand-in base
   use them; the TwistStamped's cost also as a ratio to the Twist's.
2. A realtime game of N stand-in bases and N agents over the rmw_zenoh wire
   (``clickswarm play --drive ros2``): mission, collisions, late ticks (sent more than
   half a period after due), the realtime factor against the asked speed.

    python bench/ros2_drive.py [--robots 12] [--speed 1] [--config D] [--skip-game]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

from swarm import ros2
from swarm.messages import Pose, decode, encode


def per_message_us(fn: Callable[[], object], n: int, repeats: int = 5) -> float:
    best = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(best)


def codec_figures(n: int) -> None:
    pose = Pose(robot="r1", seq=123, t_s=12.3, x_m=1.234, y_m=2.345, yaw_rad=0.5,
                vx_mps=0.1, vy_mps=0.02, source="sim")
    gid = ros2.gid("@ros2_lv/0/abc/0/1/MP/%/%tb1/n/%tb1%cmd_vel/t/h/::,10:,:,:,,")

    def json_pose() -> object:
        return decode(Pose, encode(pose))

    def cdr_command(msgtype: str) -> Callable[[], object]:
        def one() -> object:  # what the drive sends (ros2.command) and the base reads
            raw = ros2.encode(ros2.command(msgtype, 0.12, 0.3), msgtype)
            att = ros2.attachment(7, time.time_ns(), gid)
            ros2.parse_attachment(att)
            return ros2.twist_values(ros2.decode(raw, msgtype))
        return one

    def cdr_odometry() -> object:
        raw = ros2.encode(ros2.odometry(time.time_ns(), 1.0, 2.0, 0.5, 0.1, 0.2), ros2.ODOMETRY)
        return ros2.odometry_values(ros2.decode(raw, ros2.ODOMETRY))

    base = per_message_us(json_pose, n)
    print(f"encode+decode per message, median of 5 x {n}:")
    print(f"  {'clickswarm JSON Pose':31} {base:8.1f} us   1.00x")
    costs = {}
    for name, fn in (("ROS 2 Twist + attachment", cdr_command(ros2.TWIST)),
                     ("ROS 2 TwistStamped + attachment", cdr_command(ros2.TWIST_STAMPED)),
                     ("ROS 2 Odometry", cdr_odometry)):
        costs[name] = us = per_message_us(fn, n)
        print(f"  {name:31} {us:8.1f} us  {us / base:5.2f}x")
    ratio = costs["ROS 2 TwistStamped + attachment"] / costs["ROS 2 Twist + attachment"]
    print(f"  the drive's command: TwistStamped costs {ratio:.2f}x a Twist")
    sizes = (len(encode(pose)), len(ros2.encode(ros2.twist(0.1, 0.2), ros2.TWIST)) + 33,
             len(ros2.encode(ros2.command(ros2.TWIST_STAMPED, 0.1, 0.2),
                             ros2.TWIST_STAMPED)) + 33,
             len(ros2.encode(ros2.odometry(0, 1, 2, 0.5, 0.1, 0.2), ros2.ODOMETRY)))
    print(f"  bytes on the wire: Pose {sizes[0]}, Twist+attachment {sizes[1]}, "
          f"TwistStamped+attachment {sizes[2]}, Odometry {sizes[3]}")


def game_figures(robots: int, speed: float, config: str) -> None:
    from swarm_launch.launch import PlayOptions, play

    t0 = time.monotonic()
    s = play(PlayOptions(config=config, robots=robots, policy="fixed", mode="realtime",
                         speed=speed, drive="ros2", max_sim_time_s=300.0))
    wall = time.monotonic() - t0
    print(f"realtime game, {robots} stand-in bases + {robots} agents (rmw_zenoh), config "
          f"{config}, policy fixed, speed {speed}:")
    print(f"  mission {'complete' if s['mission_complete'] else 'NOT complete'} in "
          f"{s['sim_time_s']} sim s; collisions {s['collisions']} (referee {s['referee']})")
    print(f"  late ticks {s['late_ticks']} (most late {s['max_tick_lateness_s'] * 1000:.1f} ms); "
          f"realtime factor {s['realtime_factor']} for speed {speed} "
          f"({s['realtime_factor'] / speed:.3f} of asked); {wall:.0f} s with start-up")
    dropped = sum(r["dropped"] for r in s["robots"].values())
    print(f"  robots lost {sum(r['lost'] for r in s['robots'].values())}, "
          f"malformed dropped {dropped}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robots", type=int, default=12)
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--config", default="D")
    p.add_argument("--messages", type=int, default=2000)
    p.add_argument("--skip-game", action="store_true")
    a = p.parse_args()
    codec_figures(a.messages)
    if not a.skip_game:
        game_figures(a.robots, a.speed, a.config)


if __name__ == "__main__":
    main()
