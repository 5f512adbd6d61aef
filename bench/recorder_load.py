"""Recorder under realtime load: 24 robots at 20 Hz (Pose + RobotState each), about 10 s;
and a lockstep game recorded against the same game unrecorded.

Starts a router and ``clickswarm record`` as child processes on a free loopback
port, publishes from 24 client sessions (one per fake robot) plus a 20 Hz clock,
ends with Event ``game_end``, then reads the file back. Prints published vs
received-in-file counts (they must be equal: zero drops) and the recorder's CPU
use (user+system seconds per wall second, from /proc), against the publishers'
own CPU in this process as the baseline.

    python bench/recorder_load.py [--robots 24] [--hz 20] [--seconds 10]
    python bench/recorder_load.py --lockstep A [--games 3]

``--lockstep CONFIG`` plays that game (seed 1, policy none) alternately without
and with ``--record``, and prints each real-time factor and recorded/unrecorded
(the world stays within 0.9 sim s of what the recorder has on disk, so a slow
recorder slows the game); the file must hold every tick of the game.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from contextlib import ExitStack
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from swarm import bus  # noqa: E402
from swarm import messages as m  # noqa: E402
from swarm.localhost import free_port, listens  # noqa: E402
from swarm.recording import reader  # noqa: E402
from swarm.world import LOOKAHEAD_TICKS  # noqa: E402

log = logging.getLogger("recorder_load")
SESSION = "bench"


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "clickswarm", *args],
                            cwd=Path(__file__).resolve().parents[1])


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise TimeoutError(f"{what} after {timeout} s")


def run(robots: int, hz: float, seconds: float, out: Path) -> int:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    options = bus.BusOptions(connect=(endpoint,), session=SESSION)
    keys = bus.Keys(SESSION)
    procs: list[subprocess.Popen] = []
    try:
        procs.append(start("router", "--listen", endpoint))
        wait_for(lambda: listens(port), 10, "no router")
        recorder = start("record", "--out", str(out), "--connect", endpoint,
                         "--session", SESSION)
        procs.append(recorder)
        with ExitStack() as stack:
            sessions = [stack.enter_context(bus.open_session(options)) for _ in range(robots)]
            clock = stack.enter_context(bus.open_session(options))
            wait_for(lambda: bool(bus.alive_ids(clock, keys, "recorder", 0.5)), 15,
                     "no recorder liveliness token")
            pubs = [bus.Publishers(s) for s in sessions]
            clock_pub = bus.Publishers(clock)
            published: Counter[str] = Counter()
            steps = int(seconds * hz)
            cpu0, own0, t0 = cpu_s(recorder.pid), time.process_time(), time.monotonic()
            late = 0
            for k in range(1, steps + 1):
                t_s = k / hz
                clock_pub.put(keys.clock, m.encode(m.Tick(seq=k, t_s=t_s, dt_s=1 / hz,
                                                          mode="realtime")))
                published["clock"] += 1
                for i, pub in enumerate(pubs):
                    r = f"r{i + 1}"
                    a = 0.1 * t_s + i
                    pub.put(keys.robot(r, "pose"), m.encode(m.Pose(
                        robot=r, seq=k, t_s=t_s, x_m=2.4 + math.cos(a), y_m=1.6 + math.sin(a),
                        yaw_rad=a, vx_mps=0.1, vy_mps=0.0, source="sim")))
                    pub.put(keys.robot(r, "state"), m.encode(m.RobotState(
                        robot=r, seq=k, t_s=t_s, mode="moving", paused_by="", policy="none",
                        goal="p1", remaining_m=1.0)))
                    published["robot/*/pose"] += 1
                    published["robot/*/state"] += 1
                delay = t0 + k / hz - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    late += 1
            wall = time.monotonic() - t0
            cpu = cpu_s(recorder.pid) - cpu0
            own = time.process_time() - own0
            clock_pub.put(keys.event, m.encode(m.Event(kind="game_end", t_s=seconds)))
            published["event"] += 1
            recorder.wait(30)
    finally:
        for proc in reversed(procs):
            stop(proc)
    received: Counter[str] = Counter()
    for key, _ in reader.read_messages(out):
        parts = key.split("/")
        received["robot/*/" + parts[2] if parts[0] == "robot" else key] += 1
    total_pub, total_rec = sum(published.values()), sum(received.values())
    print(f"recorder load: {robots} robots x {hz:g} Hz x {seconds:g} s realtime "
          f"({total_pub / wall:.0f} msg/s), file {out.stat().st_size / 1e6:.1f} MB")
    print(f"{'key':<16}{'published':>10}{'in file':>10}")
    for key in sorted(published):
        print(f"{key:<16}{published[key]:>10}{received[key]:>10}")
    print(f"{'total':<16}{total_pub:>10}{total_rec:>10}   dropped {total_pub - total_rec}")
    print(f"recorder CPU: {cpu:.2f} s over {wall:.1f} s wall = {100 * cpu / wall:.0f} % of a core "
          f"({1e6 * cpu / total_pub:.0f} us/msg); publishers (this process): "
          f"{100 * own / wall:.0f} %; ratio {cpu / own if own else float('inf'):.2f}; "
          f"late steps {late}/{steps}")
    return 0 if received == published else 1


def lockstep(config: str, games: int, tmp: Path, lookahead: int = LOOKAHEAD_TICKS) -> int:
    from swarm_launch.launch import PlayOptions, play

    ratios = []
    for i in range(games):
        bare = play(PlayOptions(config=config, seed=1, lookahead=lookahead))
        out = tmp / f"game{i}.rrd"
        recorded = play(PlayOptions(config=config, seed=1, record=str(out), lookahead=lookahead))
        ticks = sum(1 for key, _ in reader.read_messages(out) if key == "clock")
        ratio = recorded["realtime_factor"] / bare["realtime_factor"]
        ratios.append(ratio)
        print(f"game {config}: unrecorded x{bare['realtime_factor']:.1f}, recorded "
              f"x{recorded['realtime_factor']:.1f}, recorded/unrecorded {ratio:.2f}; "
              f"ticks in file {ticks} of {round(recorded['sim_time_s'] / 0.1) + 1}", flush=True)
    ratios.sort()
    print(f"recorded/unrecorded: median {ratios[len(ratios) // 2]:.2f} of {games} pairs")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=24)
    parser.add_argument("--hz", type=float, default=20.0)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--out", help="keep the recording here (default: a temporary file)")
    parser.add_argument("--lockstep", metavar="CONFIG",
                        help="instead: a lockstep game of CONFIG recorded and not")
    parser.add_argument("--games", type=int, default=3, help="with --lockstep: pairs of games")
    parser.add_argument("--lookahead", type=int, default=LOOKAHEAD_TICKS,
                        help="with --lockstep: the world's --lookahead (1: one tick at a time)")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    if args.lockstep:
        with tempfile.TemporaryDirectory() as tmp:
            return lockstep(args.lockstep, args.games, Path(tmp), args.lookahead)
    if args.out:
        return run(args.robots, args.hz, args.seconds, Path(args.out))
    with tempfile.TemporaryDirectory() as tmp:
        return run(args.robots, args.hz, args.seconds, Path(tmp) / "load.rrd")


if __name__ == "__main__":
    sys.exit(main())
