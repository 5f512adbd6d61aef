"""Partitions: how soon the world sees a host whose link is cut, over many cuts.

Network namespaces as in tests/test_multihost.py (its ``Hosts``): router and world
on host r, agent r1 on host a, r2 and r3 on host b. A realtime game of A at a
slow ``--speed`` runs while one host's link is cut ``--cuts`` times: each time the
script waits for the world's ``robot_lost`` Event for a robot of that host (at
most ``--hold`` s),
restores the link, waits for ``robot_found``, and goes on. Prints each delay and
how many were seen within 1.5 s. Needs root and iproute2.

    sudo python bench/partition.py [--cuts 20] [--hold 6] [--host a|b] [--speed 0.1]
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from conftest import Listener, stop_process  # noqa: E402
from test_multihost import PORT, Hosts, _netns_available  # noqa: E402

from swarm import bus, messages  # noqa: E402


def _wait_event(listen: Listener, kind: str, robot: str, since: float,
                timeout: float) -> float | None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for t, e in listen.timed(messages.Event):
            if t > since and e.kind == kind and robot in e.robots:
                return t
        time.sleep(0.01)
    return None


def run(cuts: int, hold: float, host: str, speed: float, tmp: Path) -> list[float | None]:
    hosts = Hosts()
    procs = []
    delays: list[float | None] = []
    try:
        hosts.build()
        endpoint = f"tcp/127.0.0.1:{PORT}"
        procs.append(hosts.run("r", "router", "--listen", f"tcp/0.0.0.0:{PORT}",
                               log=tmp / "router.log"))
        time.sleep(1.5)
        procs.append(hosts.run("r", "world", "--config", "A", "--mode", "realtime",
                               "--speed", str(speed), "--max-sim-time", "600",
                               "--connect", endpoint, log=tmp / "world.log"))
        for where, rid in (("a", "r1"), ("b", "r2"), ("b", "r3")):
            procs.append(hosts.run(where, "agent", "--id", rid, "--config", "A", "--policy",
                                   "fixed", "--connect", f"tcp/{hosts.addr(where, 1)}:{PORT}",
                                   log=tmp / f"{rid}.log"))
        robot = "r1" if host == "a" else "r2"
        with bus.open_session(bus.BusOptions(
                connect=(f"tcp/{hosts.addr('t', 1)}:{PORT}",))) as session:
            listen = Listener(session, bus.Keys(), ["event", "clock"])
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not listen.of(messages.Tick):
                time.sleep(0.05)
            if not listen.of(messages.Tick):
                raise TimeoutError("the game across hosts did not start in 60 s")
            for i in range(cuts):
                time.sleep(1.0)
                hosts.set_link(host, up=False)
                cut = time.monotonic()
                lost = _wait_event(listen, "robot_lost", robot, cut, hold)
                hosts.set_link(host, up=True)
                restored = time.monotonic()
                delays.append(None if lost is None else lost - cut)
                found = _wait_event(listen, "robot_found", robot, restored - 0.001, 15)
                shown = "not seen" if lost is None else f"{lost - cut:.2f} s"
                print(f"cut {i + 1:>2}: lost after {shown}; back "
                      f"{'never' if found is None else f'{found - restored:.2f} s'} after the "
                      f"link returned", flush=True)
            listen.close()
    finally:
        for p in reversed(procs):
            stop_process(p)
        hosts.destroy()
    return delays


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cuts", type=int, default=20)
    parser.add_argument("--hold", type=float, default=6.0, help="seconds a cut lasts at most")
    parser.add_argument("--host", choices=["a", "b"], default="a",
                        help="the host cut: a (agent r1) or b (agents r2 and r3)")
    parser.add_argument("--speed", type=float, default=0.1,
                        help="realtime game speed (slow, so the game outlasts the cuts)")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    why = _netns_available()
    if why:
        print(f"partition bench skipped: {why}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        delays = run(args.cuts, args.hold, args.host, args.speed, Path(tmp))
    seen = sorted(d for d in delays if d is not None)
    within = sum(d < 1.5 for d in seen)
    print(f"seen lost within 1.5 s: {within} of {len(delays)} cuts; seen at all within "
          f"{args.hold:g} s: {len(seen)}; delays " + ", ".join(f"{d:.2f}" for d in seen))
    return 0


if __name__ == "__main__":
    sys.exit(main())
