"""Simulation speed: real-time factor of lockstep games by team size, against a
bare lockstep exchange run side by side.

For 3, 6 and 12 robots (one process each, through a Python router) it plays
configuration A with ``--policy none`` and prints sim seconds per wall second
and ticks per second; the baseline is the same topology with no game logic
(world publishes Tick, every agent answers with a RobotState, next tick), so
the ratio says how much of the bare exchange the game logic leaves.

    python bench/sim_speed.py [--ticks 1000] [--sizes 3,6,12]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import threading
import time

from swarm import bus
from swarm.launch import Children, PlayOptions, free_port, play, wait_port
from swarm.messages import RobotState, Tick, decode, encode


def _bare_agent(endpoint: str, robot: str, ready) -> None:
    with bus.open_session(bus.BusOptions(connect=(endpoint,))) as session:
        keys = bus.Keys("bench")
        pub = session.declare_publisher(keys.robot(robot, "state"))
        done = mp.Event()

        def on_tick(sample) -> None:
            tick = decode(Tick, sample.payload.to_bytes())
            if tick.seq < 0:
                done.set()
                return
            pub.put(encode(RobotState(robot=robot, seq=tick.seq, t_s=tick.t_s, mode="moving",
                                      paused_by="", policy="none", goal="p1", remaining_m=1.0)))

        sub = session.declare_subscriber(keys.clock, on_tick)
        ready.set()
        done.wait(120)
        del sub


def bare_ticks_per_s(n: int, ticks: int) -> float:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    children = Children()
    ctx = mp.get_context("spawn")
    procs = []
    try:
        children.start("router", "router", ["router", "--listen", endpoint])
        wait_port(port)
        readies = []
        for i in range(n):
            ready = ctx.Event()
            p = ctx.Process(target=_bare_agent, args=(endpoint, f"r{i + 1}", ready))
            p.start()
            procs.append(p)
            readies.append(ready)
        for r in readies:
            r.wait(30)
        with bus.open_session(bus.BusOptions(connect=(endpoint,))) as session:
            keys = bus.Keys("bench")
            got: dict[int, int] = {}


            cond = threading.Condition()

            def on_state(sample) -> None:
                s = decode(RobotState, sample.payload.to_bytes())
                with cond:
                    got[s.seq] = got.get(s.seq, 0) + 1
                    cond.notify()

            sub = session.declare_subscriber(keys.robot("*", "state"), on_state)
            time.sleep(0.5)
            pub = session.declare_publisher(keys.clock)
            start = time.perf_counter()
            for k in range(ticks):
                pub.put(encode(Tick(seq=k, t_s=k * 0.1, dt_s=0.1, mode="lockstep")))
                with cond:
                    cond.wait_for(lambda k=k: got.get(k, 0) >= n, timeout=5)
            elapsed = time.perf_counter() - start
            pub.put(encode(Tick(seq=-1, t_s=0.0, dt_s=0.1, mode="lockstep")))
            del sub
        return ticks / elapsed
    finally:
        for p in procs:
            p.join(5)
            if p.is_alive():
                p.kill()
        children.stop()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=1000, help="ticks of the bare baseline")
    parser.add_argument("--sizes", default="3,6,12")
    args = parser.parse_args()
    print(f"{'robots':>6} {'game ticks/s':>13} {'real-time x':>12} {'bare ticks/s':>13} "
          f"{'game/bare':>10}")
    for n in (int(s) for s in args.sizes.split(",")):
        s = play(PlayOptions(config="A", robots=n, policy="none", seed=1))
        game_tps = s["sim_time_s"] / 0.1 / s["wall_time_s"]
        bare = bare_ticks_per_s(n, args.ticks)
        print(f"{n:>6} {game_tps:>13.0f} {s['realtime_factor']:>12.1f} {bare:>13.0f} "
              f"{game_tps / bare:>10.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
