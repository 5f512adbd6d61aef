"""How long the auction of a game's interest points takes, in one process, no bus.

The world's :class:`swarm.auction.Auctioneer` runs its rounds against the game's real
:class:`swarm.agent.Agent` objects: each announce and award goes to every agent's
``handle`` as the bytes the bus would carry, and each bid an agent puts out goes to the
auctioneer. So every robot prices its bids with its own planner and its own cache, as
its process would, and the time is the bidding's alone (no zenoh, no scheduling of a
hundred processes): from the first announce to the last award.

    .venv/bin/python bench/auction_speed.py --config A
    .venv/bin/python bench/auction_speed.py --config games/big.toml --profile 25

It prints one JSON line: the game, its robots and points, the seconds (wall and CPU,
and the host's load), and (``--show``) which robot got which points, in order.
``allocation()`` is what ``tests/test_allocation.py`` compares to its golden.

``--play POLICY`` times the real thing instead: a lockstep game of processes, a router,
one agent per robot and the world (started once every agent is up: a hundred agents
take longer to start on a loaded two-core host than the world waits), with a listener
on its bus from the world's first announce to the award of its last point; it prints
that time, and what the game's summary says of the team (robots that moved, points
visited, collisions, late inputs).

    .venv/bin/python bench/auction_speed.py --config games/big.toml --play fixed
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import json
import os
import pstats
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh  # noqa: E402

from swarm import bus  # noqa: E402
from swarm.agent import Agent, AgentOptions  # noqa: E402
from swarm.arena import GameConfig, load_game  # noqa: E402
from swarm.auction import Auctioneer  # noqa: E402
from swarm.localhost import die_with_parent, free_port, stop_process, wait_port  # noqa: E402
from swarm.messages import Announce, Award, Bid, Message, encode  # noqa: E402


def allocation(game: GameConfig, seed: int) -> dict[str, list[str]]:
    """Which robot the auction gives which points, in the order awarded (the robots'
    start noise is the seed's, as in a game)."""
    keys = bus.Keys()
    agents = [Agent(AgentOptions(r.id, game.name, seed=seed), game, keys) for r in game.robots]
    got: dict[str, list[str]] = {a.id: [] for a in agents}
    auctioneer: Auctioneer

    def deliver(topic: str, msg: Message) -> None:
        payload = encode(msg)
        for agent in agents:
            agent.handle("data", keys.auction(topic), payload)
            for _, out in agent.out:
                if isinstance(out, Bid):
                    auctioneer.take(out)
            agent.out.clear()

    def award(msg: Award) -> None:
        got[msg.robot].append(msg.point)
        deliver("award", msg)

    def announce(msg: Announce) -> None:
        deliver("announce", msg)

    auctioneer = Auctioneer(announce, award, lambda until, timeout_s: until(),
                            lambda: [a.id for a in agents])
    auctioneer.allocate(game.points)
    return got


class AuctionClock:
    """On a game's bus: when the first announce came, and when the award of the last of
    ``points`` auctioned points did."""

    def __init__(self, endpoint: str, session: str, points: int) -> None:
        self.points, self.awards = points, 0
        self.first: float | None = None
        self.last: float | None = None
        self.times: list[float] = []  # of each award
        self.done = threading.Event()
        keys = bus.Keys(session)
        self._session = bus.open_session(bus.BusOptions(connect=(endpoint,), session=session))
        self._session.__enter__()
        self._subs = [self._session.declare_subscriber(keys.auction(topic), callback)
                      for topic, callback in (("announce", self._announce),
                                              ("award", self._award))]

    def _announce(self, sample: Any) -> None:
        if self.first is None:
            self.first = time.monotonic()

    def _award(self, sample: Any) -> None:
        self.awards += 1
        if self.awards <= self.points:  # not those of re-auctions in the game
            self.times.append(time.monotonic())
        if self.awards == self.points:
            self.last = time.monotonic()
            self.done.set()

    def seconds(self) -> float | None:
        return None if self.first is None or self.last is None else self.last - self.first

    def rounds_ms(self) -> dict[str, float]:
        """The time between two of the first awards (a round), median and slowest, ms."""
        gaps = sorted(b - a for a, b in zip(self.times, self.times[1:])) or [0.0]
        return {"median": round(1e3 * gaps[len(gaps) // 2], 1), "max": round(1e3 * gaps[-1], 1)}

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._session.__exit__(None, None, None)


def _wait_agents(endpoint: str, robots: int, timeout_s: float,
                 agents: dict[str, subprocess.Popen]) -> float:
    """Seconds until ``robots`` agents' liveliness tokens are up (as bench/hosts100.py);
    RuntimeError as soon as one of ``agents`` has exited instead."""
    started = time.monotonic()
    up: set[str] = set()
    changed = threading.Condition()

    def on_token(sample: Any) -> None:
        with changed:
            (up.add if sample.kind == zenoh.SampleKind.PUT else up.discard)(
                str(sample.key_expr))
            changed.notify_all()

    with bus.open_session(bus.BusOptions(connect=(endpoint,))) as session:
        sub = session.liveliness().declare_subscriber(bus.Keys().alive("agent"), on_token,
                                                      history=True)
        deadline = time.monotonic() + timeout_s
        with changed:
            while not changed.wait_for(lambda: len(up) >= robots, 1.0):
                gone = [r for r, a in agents.items() if a.poll() is not None]
                if gone:
                    raise RuntimeError(f"agent {gone[0]} exited before the game (see its "
                                       "log); a loaded host may refuse a session in time")
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{len(up)} of {robots} agents up after "
                                       f"{timeout_s:.0f} s")
        sub.undeclare()
    return time.monotonic() - started


def play(config: str, robots: int | None, seed: int, policy: str) -> int:
    """A lockstep game as ``play`` runs it, but the agents started and up before the world
    (a hundred of them take longer than the world waits on a loaded two-core host, as in
    bench/hosts100.py); its auction timed on its bus, its summary read."""
    game = load_game(config, robots)
    size = ["--robots", str(robots)] if robots else []
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    cli = [sys.executable, "-m", "clickswarm"]
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # stop every child, below
    procs = [subprocess.Popen([*cli, "router", "--listen", endpoint],
                              preexec_fn=die_with_parent)]
    folder = Path(tempfile.mkdtemp(prefix="auction_speed."))
    t0 = time.monotonic()
    clock: AuctionClock | None = None
    try:
        wait_port(port)
        with open(folder / "agents.log", "w") as agents_log:
            agents = {r.id: subprocess.Popen(
                [*cli, "-q", "agent", "--id", r.id, "--config", config, *size, "--policy",
                 policy, "--seed", str(seed), "--connect", endpoint], stderr=agents_log,
                preexec_fn=die_with_parent) for r in game.robots}
        procs += agents.values()
        up_s = _wait_agents(endpoint, len(game.robots), 1800.0, agents)
        clock = AuctionClock(endpoint, "default", sum(p.robot is None for p in game.points))
        world = subprocess.Popen([*cli, "-q", "world", "--config", config, *size, "--seed",
                                  str(seed), "--mode", "lockstep", "--summary",
                                  str(folder / "summary.json"), "--connect", endpoint],
                                 stdout=subprocess.DEVNULL, preexec_fn=die_with_parent)
        procs.append(world)
        status = world.wait()
        if status != 0:
            print(json.dumps({"config": config, "policy": policy, "world_status": status}))
            return 1
        summary = json.loads((folder / "summary.json").read_text())
    finally:
        if clock is not None:  # its session, before the router goes
            clock.close()
        for proc in reversed(procs):
            stop_process(proc)
    assert clock is not None
    team = summary["robots"].values()
    print(json.dumps({
        "config": config, "policy": policy, "seed": seed, "robots": len(game.robots),
        "points": len(game.points), "agents_up_s": round(up_s, 1),
        "allocation_s": round(clock.seconds() or -1.0, 3), "round_ms": clock.rounds_ms(),
        "moved": sum(r["path_length_m"] > 0 for r in team),
        "shortest_path_m": min(r["path_length_m"] for r in team),
        "visited": sum(len(r["visited"]) for r in team),
        "mission_complete": summary["mission_complete"], "collisions": summary["collisions"],
        "sim_time_s": summary["sim_time_s"], "game_wall_s": summary["wall_time_s"],
        "late_inputs": sum(r["late_inputs"] for r in team),
        "min_pair_distance_m": summary["min_pair_distance_m"],
        "lost": sum(r["lost"] for r in team), "summary": str(folder / "summary.json"),
        "summary_sha1": hashlib.sha1(json.dumps(
            {k: v for k, v in summary.items() if k not in ("wall_time_s", "realtime_factor")},
            sort_keys=True).encode()).hexdigest()[:12],
        "total_wall_s": round(time.monotonic() - t0, 1),
        "load_1min": round(os.getloadavg()[0], 1)}))
    return 0


def main(config: str, robots: int | None, seed: int, show: bool, profile: int) -> int:
    game = load_game(config, robots)
    game.grid  # noqa: B018 - built once per process, as an agent's is, before the clock starts
    profiler = cProfile.Profile() if profile else None
    t0, cpu0 = time.perf_counter(), time.process_time()
    if profiler:
        profiler.enable()
    got = allocation(game, seed)
    if profiler:
        profiler.disable()
    took, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    row: dict[str, object] = {"config": config, "robots": len(game.robots),
                              "points": len(game.points), "seed": seed,
                              "allocation_s": round(took, 3), "cpu_s": round(cpu, 3),
                              "load_1min": round(os.getloadavg()[0], 1)}
    if show:
        row["allocation"] = got
    print(json.dumps(row))
    if profiler:
        pstats.Stats(profiler, stream=sys.stderr).sort_stats("cumulative").print_stats(profile)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="A", help="game: name or TOML file")
    p.add_argument("--robots", type=int, help="number of robots (default: the game's)")
    p.add_argument("--seed", type=int, default=7, help="the robots' start noise")
    p.add_argument("--show", action="store_true", help="print the allocation too")
    p.add_argument("--profile", type=int, default=0, metavar="N",
                   help="cProfile the allocation; print its N costliest lines to stderr")
    p.add_argument("--play", metavar="POLICY",
                   help="time the auction of a lockstep play of the game with this policy")
    a = p.parse_args()
    sys.exit(play(a.config, a.robots, a.seed, a.play) if a.play else
             main(a.config, a.robots, a.seed, a.show, a.profile))
