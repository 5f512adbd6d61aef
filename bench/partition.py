"""Partitions: how soon the world sees a host whose link is cut, over many cuts.

Network namespaces (:mod:`swarm.netns`'s ``Hosts``): the main router and the world on
host r, agent r1 on host a, r2 and r3 on host b; ``--routers per-host`` (the
default, the README's recommendation) gives hosts a and b a router of their own,
``--routers one`` has every process connect to r's router across its link. A
realtime game of A at a slow ``--speed`` runs while one host's link is cut
``--cuts`` times: each time the script waits for the world's ``robot_lost`` Event
for a robot of that host (at most ``--hold`` s), restores the link, waits for
``robot_found``, and goes on. Prints each delay, the longest gap between ticks
during the cut (the rest of the team going on) and how many were seen within
1.5 s. Needs root and iproute2.

    sudo python bench/partition.py [--cuts 20] [--hold 6] [--host a|b] [--routers per-host|one]
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from swarm import bus, messages  # noqa: E402
from swarm.netns import PORT, Hosts, ready_for_hosts  # noqa: E402


class Timeline:
    """When (monotonic time) each Event and each Tick of the clock reached this process."""

    def __init__(self, session, keys: bus.Keys) -> None:
        self.events: list[tuple[float, messages.Event]] = []
        self.ticks: list[float] = []
        self.changed = threading.Condition()
        self.subs = [session.declare_subscriber(keys.event, self._on_event),
                     session.declare_subscriber(keys.clock, self._on_tick)]

    def _on_event(self, sample) -> None:
        event = messages.decode(messages.Event, sample.payload.to_bytes())
        with self.changed:
            self.events.append((time.monotonic(), event))
            self.changed.notify_all()

    def _on_tick(self, sample) -> None:
        with self.changed:
            self.ticks.append(time.monotonic())
            self.changed.notify_all()

    def wait(self, found: Callable[[], float | None], timeout: float) -> float | None:
        """What ``found()`` gives once it is not None (it is called as messages come, under
        the timeline's lock), or None after ``timeout`` s."""
        with self.changed:
            return self.changed.wait_for(found, timeout)

    def event(self, kind: str, robot: str, since: float, timeout: float) -> float | None:
        """When the first Event ``kind`` about ``robot`` after ``since`` came (or None)."""
        return self.wait(lambda: next((t for t, e in self.events if t > since
                                       and e.kind == kind and robot in e.robots), None),
                         timeout)

    def longest_tick_gap(self, start: float, end: float) -> float:
        with self.changed:
            times = [start, *(t for t in self.ticks if start < t < end), end]
        return max(b - a for a, b in zip(times, times[1:]))

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()


def run(cuts: int, hold: float, host: str, speed: float, per_host: bool,
        tmp: Path) -> list[tuple[float | None, float]]:
    """(delay until seen lost or None, longest tick gap during the cut) per cut."""
    hosts = Hosts(("a", "b"), per_host=per_host)
    found_all: list[tuple[float | None, float]] = []
    try:
        hosts.build()
        hosts.start_routers(tmp)
        hosts.run("r", "world", "--config", "A", "--mode", "realtime", "--speed", str(speed),
                  "--max-sim-time", "600", "--connect", hosts.endpoint("r"),
                  log=tmp / "world.log")
        for where, rid in (("a", "r1"), ("b", "r2"), ("b", "r3")):
            hosts.run(where, "agent", "--id", rid, "--config", "A", "--policy", "fixed",
                      "--connect", hosts.endpoint(where), log=tmp / f"{rid}.log")
        robot = "r1" if host == "a" else "r2"
        with bus.open_session(bus.BusOptions(
                connect=(f"tcp/{hosts.addr('t', 1)}:{PORT}",))) as session:
            timeline = Timeline(session, bus.Keys())
            if timeline.wait(lambda: timeline.ticks[0] if timeline.ticks else None, 60) is None:
                raise TimeoutError("the game across hosts did not start in 60 s")
            for i in range(cuts):
                time.sleep(1.0)  # pacing: a second of the whole team's game between cuts
                hosts.set_link(host, up=False)
                cut = time.monotonic()
                lost = timeline.event("robot_lost", robot, cut, hold)
                hosts.set_link(host, up=True)
                restored = time.monotonic()
                gap = timeline.longest_tick_gap(cut, restored)
                found_all.append((None if lost is None else lost - cut, gap))
                found = timeline.event("robot_found", robot, restored - 0.001, 15)
                shown = "not seen" if lost is None else f"{lost - cut:.2f} s"
                print(f"cut {i + 1:>2}: lost after {shown}; longest tick gap {gap:.2f} s; back "
                      f"{'never' if found is None else f'{found - restored:.2f} s'} after the "
                      f"link returned", flush=True)
            timeline.close()
    finally:
        hosts.destroy()
    return found_all


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cuts", type=int, default=20)
    parser.add_argument("--hold", type=float, default=6.0, help="seconds a cut lasts at most")
    parser.add_argument("--host", choices=["a", "b"], default="b",
                        help="the host cut: a (agent r1) or b (agents r2 and r3)")
    parser.add_argument("--routers", choices=["per-host", "one"], default="per-host",
                        help="a router on every host (default), or one router for all")
    parser.add_argument("--speed", type=float, default=0.25,
                        help="realtime game speed (slow, so the game outlasts the cuts)")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    if not ready_for_hosts("partition bench"):
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        cuts = run(args.cuts, args.hold, args.host, args.speed, args.routers == "per-host",
                   Path(tmp))
    seen = sorted(d for d, _ in cuts if d is not None)
    within = sum(d < 1.5 for d in seen)
    gaps = sorted(g for _, g in cuts)
    print(f"routers {args.routers}, host {args.host} cut: seen lost within 1.5 s: {within} of "
          f"{len(cuts)} cuts; seen at all within {args.hold:g} s: {len(seen)}; delays "
          + ", ".join(f"{d:.2f}" for d in seen)
          + f"; longest tick gap during a cut: median {gaps[len(gaps) // 2]:.2f} s, "
            f"max {gaps[-1]:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
