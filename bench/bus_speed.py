"""Bus speed: a typed Pose round trip through clickswarm's bus against raw zenoh ping-pong.

A router on a free loopback port, a pong process and this process as the ping,
both zenoh clients of the router with the same configuration (``bus.make_config``):

- raw: zenoh-python's own ``z_ping``/``z_pong`` shape: bytes put on a publisher,
  the pong's callback puts them back, the ping blocks in ``recv()`` of a default
  subscriber;
- clickswarm: a :class:`swarm.messages.Pose` encoded, put through
  :class:`swarm.bus.Publishers`, received through a :class:`swarm.bus.Inbox` (the
  ping, as the world receives states) and decoded strictly; the pong answers with
  a new Pose from a :class:`swarm.bus.Reactor`, as an agent answers its tick.

Blocks of the two alternate, so both see the same machine load: 40 blocks of 100
by default, because the load changes on the scale of a block of 500 (the ratio
of 4 runs spread over 1.20-1.38 with 8 blocks, 1.24-1.26 with 40). Prints the round
trip p50 and p99 of each, side by side, and clickswarm/raw.

    python bench/bus_speed.py [--samples 4000] [--blocks 40]
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing as mp
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh  # noqa: E402

from swarm import bus  # noqa: E402
from swarm.localhost import free_port, wait_port  # noqa: E402
from swarm.messages import Pose, decode, encode  # noqa: E402
from swarm_launch.launch import Children  # noqa: E402

SESSION = "bench"
RAW_PING, RAW_PONG = "bench/raw/ping", "bench/raw/pong"


def _pose(robot: str, seq: int) -> Pose:
    return Pose(robot=robot, seq=seq, t_s=seq * 0.1, x_m=1.234567, y_m=2.345678,
                yaw_rad=0.785398, vx_mps=0.084853, vy_mps=0.084853, source="sim")


def _pong(endpoint: str, ready, stop) -> None:
    """Both pongs: raw (a callback puts the bytes back) and clickswarm (an agent's loop)."""
    options = bus.BusOptions(connect=(endpoint,), session=SESSION)
    keys = bus.Keys(SESSION)
    with zenoh.open(bus.make_config(options)) as session:
        raw_pub = session.declare_publisher(RAW_PONG)
        raw_sub = session.declare_subscriber(RAW_PING, lambda s: raw_pub.put(s.payload))
        pubs = bus.Publishers(session, [keys.robot("pong", "pose")])

        def react(kind: str, key: str, payload: bytes) -> None:
            ping = decode(Pose, payload)
            pubs.put(keys.robot("pong", "pose"), encode(_pose("pong", ping.seq)))

        reactor = bus.Reactor(session, react, stop)
        reactor.subscribe(keys.robot("ping", "pose"))
        ready.set()
        while not reactor.wait(0.2):
            pass
        del raw_sub


def _raw_block(session: zenoh.Session, n: int) -> list[float]:
    pub = session.declare_publisher(RAW_PING)
    sub = session.declare_subscriber(RAW_PONG)
    data = encode(_pose("ping", 0))  # the same bytes on the wire as the typed run
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        pub.put(data)
        sub.recv()
        out.append(time.perf_counter() - t0)
    sub.undeclare()
    pub.undeclare()
    return out


def _typed_block(inbox: bus.Inbox, pubs: bus.Publishers, keys: bus.Keys, n: int,
                 start: int) -> list[float]:
    key = keys.robot("ping", "pose")
    out = []
    for seq in range(start, start + n):
        t0 = time.perf_counter()
        pubs.put(key, encode(_pose("ping", seq)))
        while True:
            item = inbox.get(timeout=5.0)
            if item is None:
                raise TimeoutError(f"no pong for ping {seq} in 5 s")
            if decode(Pose, item[2]).seq == seq:
                break
        out.append(time.perf_counter() - t0)
    return out


def quantile(values: list[float], q: float) -> float:
    return statistics.quantiles(values, n=100, method="inclusive")[int(q * 100) - 1]


def run(samples: int, blocks: int) -> dict[str, list[float]]:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    children = Children()
    ctx = mp.get_context("spawn")
    ready, stop = ctx.Event(), ctx.Event()
    pong = None
    times: dict[str, list[float]] = {"raw": [], "clickswarm": []}
    try:
        children.start("router", "router", ["router", "--listen", endpoint, "--session", SESSION])
        wait_port(port)
        pong = ctx.Process(target=_pong, args=(endpoint, ready, stop))
        pong.start()
        if not ready.wait(30):
            raise TimeoutError("the pong process did not come up in 30 s")
        keys = bus.Keys(SESSION)
        options = bus.BusOptions(connect=(endpoint,), session=SESSION)
        with zenoh.open(bus.make_config(options)) as session:
            inbox = bus.Inbox(session)
            inbox.subscribe(keys.robot("pong", "pose"))
            pubs = bus.Publishers(session, [keys.robot("ping", "pose")])
            time.sleep(0.5)  # declarations reach the router and the pong
            per_block = max(1, samples // blocks)
            _raw_block(session, 200)  # warm up both paths
            _typed_block(inbox, pubs, keys, 200, 0)
            for b in range(blocks):
                times["raw"] += _raw_block(session, per_block)
                times["clickswarm"] += _typed_block(inbox, pubs, keys, per_block,
                                                    1000 + b * per_block)
    finally:
        stop.set()
        if pong is not None:
            pong.join(5)
            if pong.is_alive():
                pong.kill()
                pong.join(1)
        children.stop()
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=4000, help="round trips of each kind")
    parser.add_argument("--blocks", type=int, default=40, help="alternating blocks of each kind")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    times = run(args.samples, args.blocks)
    size = len(encode(_pose("ping", 1000)))
    print(f"round trip of a {size} B Pose through a router on loopback, "
          f"{len(times['raw'])} of each, in {args.blocks} alternating blocks")
    print(f"{'':12}{'p50 us':>9}{'p99 us':>9}")
    stats = {k: (quantile(v, 0.5) * 1e6, quantile(v, 0.99) * 1e6) for k, v in times.items()}
    for k, (p50, p99) in stats.items():
        print(f"{k:12}{p50:>9.1f}{p99:>9.1f}")
    ratio50 = stats["clickswarm"][0] / stats["raw"][0]
    ratio99 = stats["clickswarm"][1] / stats["raw"][1]
    print(f"{'ratio':12}{ratio50:>9.2f}{ratio99:>9.2f}   (clickswarm/raw)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
