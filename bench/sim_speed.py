"""Simulation speed: real-time factor of lockstep games by team size, against two
baselines run in the same invocation.

For each size (default 3, 12, 24 and 48 robots, one process each, the world
their router, as ``clickswarm play`` runs them) it plays a game (``--config A
--policy none`` unless told otherwise) and prints game ticks per second and sim
seconds per wall second; then the same game one tick at a time (``--lookahead
1``: the world sends no window of ticks to robots that cannot meet), whose
summary must be the same (column ``same``). The 3-robot row is the game
tests/test_game.py plays (A, none, seed 1): its "game xRT" (sim seconds per wall
second) is the speed the suite once asserted (at least 20; 166 on 2 shared cores at
load 3), measured here beside its baselines instead.

In configuration A most of a grown team stands still (8 points). ``--make-game K``
plays instead, for each size, a generated game (:mod:`swarm.makegame`: a room of the
paper's for every two robots, K points per robot, ``--seed``), in which every robot
has work; column ``moved`` says how many robots did move.
Baselines:

- bare: the same topology and the one-tick message pattern without the game's
  logic: the world publishes Tick k and each robot's ``robot/<id>/@tick``
  (``World.relay``: the states of the robots within its reach) and waits for
  every robot's RobotState of tick k; every bare agent subscribes to what an agent
  subscribes to (``agent.bus_keys``) and answers each tick with its state (its
  pose: its start place in the game), through the same ``bus.Reactor`` and
  ``bus.Publishers``. 1-tick/bare says how much of the exchange the logic leaves.
- IR-SIM (``ir-sim``, a one-process Python multi-robot simulator: differential
  drive, its RVO behaviour, no walls or planner) with as many robots on a circle in a
  world of the game's arena's size, dt 0.1 s, top speed 0.12 m/s, headless. It is an
  optional bench dependency (``pip install 'clickswarm[bench]'``); without it that
  column says so.

    python bench/sim_speed.py [--sizes 3,12,24,48] [--ticks 300] [--config A] [--policy none]
    python bench/sim_speed.py --sizes 12,24,48 --make-game 2 --policy orca
    python bench/sim_speed.py --sizes 12,24,48,100 --make-game 3 --policy fixed,orca
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from swarm import bus  # noqa: E402
from swarm.agent import bus_keys  # noqa: E402
from swarm.arena import load_game  # noqa: E402
from swarm.localhost import free_port, wait_port  # noqa: E402
from swarm.makegame import rooms_for, write_game  # noqa: E402
from swarm.messages import Pose, RobotState, RobotTick, Tick, decode, encode  # noqa: E402
from swarm.world import World, WorldOptions  # noqa: E402
from swarm_launch.launch import Children, PlayOptions, comparable, play  # noqa: E402

SESSION = "bench"
DT_S = 0.1
TOP_SPEED_MPS = 0.12


def _bare_agent(endpoint: str, robot: str, config: str, n: int, ready, stop) -> None:
    keys = bus.Keys(SESSION)
    publishes, subscribes = bus_keys(keys, robot)
    start = load_game(config, n).start(robot)
    with bus.open_session(bus.BusOptions(connect=(endpoint,), session=SESSION)) as session:
        pubs = bus.Publishers(session, publishes)

        def react(kind: str, key: str, payload: bytes) -> None:  # as an agent does
            if not key.endswith(bus.RELAY):
                return
            tick = decode(RobotTick, payload).tick
            pose = Pose(robot=robot, seq=tick.seq, t_s=tick.t_s, x_m=start.x_m, y_m=start.y_m,
                        yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, source="sim")
            pubs.put(keys.robot(robot, "state"), encode(RobotState(
                robot=robot, seq=tick.seq, t_s=tick.t_s, mode="moving", paused_by="",
                policy="none", goal="p1", remaining_m=1.0, pose=pose, reach_m=0.5)))

        reactor = bus.Reactor(session, react, stop)
        for key in subscribes:
            reactor.subscribe(key)
        token = session.liveliness().declare_token(keys.alive("agent", robot))
        ready.set()
        while not reactor.wait(0.2):
            pass
        token.undeclare()


def bare_ticks_per_s(n: int, ticks: int, config: str = "A") -> float:
    """Ticks per second of the bare lockstep exchange with ``n`` agent processes, the
    bare world their router (as ``clickswarm play`` runs the world)."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    procs = []
    keys = bus.Keys(SESSION)
    options = bus.BusOptions(listen=(endpoint,), session=SESSION)
    try:
        with bus.open_session(options, mode="router") as session:
            readies = []
            for i in range(n):
                ready = ctx.Event()
                p = ctx.Process(target=_bare_agent,
                                args=(endpoint, f"r{i + 1}", config, n, ready, stop))
                p.start()
                procs.append(p)
                readies.append(ready)
            for r in readies:
                if not r.wait(60):
                    raise TimeoutError("a bare agent did not come up in 60 s")
            inbox = bus.Inbox(session)
            inbox.subscribe(keys.robot("*", "state"))
            game = load_game(config, n)
            pubs = bus.Publishers(session, [keys.clock, *(keys.relay(r.id)
                                                          for r in game.robots)])
            world = World(WorldOptions(config, n), game, keys, lambda k, m: pubs.put(
                k, m if isinstance(m, bytes) else encode(m)), inbox)
            deadline = time.monotonic() + 60  # as the world: wait for every agent's token
            while len(bus.alive_ids(session, keys, "agent", 1.0)) < n:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"fewer than {n} bare agents alive after 60 s")
            start = time.perf_counter()
            for k in range(ticks):
                tick = Tick(seq=k, t_s=k * DT_S, dt_s=DT_S, mode="lockstep")
                pubs.put(keys.clock, encode(tick))
                world.relay(tick)
                states = 0
                while states < n:
                    item = inbox.get(timeout=5.0)
                    if item is None:
                        raise TimeoutError(f"tick {k}: {states} of {n} states in 5 s")
                    if item[1].endswith("/state"):
                        world.handle(*item)
                        states += decode(RobotState, item[2]).seq == k
            return ticks / (time.perf_counter() - start)
    finally:
        stop.set()
        for p in procs:
            p.join(5)
            if p.is_alive():
                p.kill()
                p.join(1)


IRSIM_WORLD = """\
world:
  height: {h}
  width: {w}
  step_time: {dt}
  sample_time: {dt}
  collision_mode: 'unobstructed'
  control_mode: 'auto'
robot:
  - number: {n}
    distribution: {{name: 'circle', radius: {r}, center: [{cx}, {cy}]}}
    kinematics: {{name: 'diff'}}
    shape: {{name: 'circle', radius: 0.06}}
    behavior: {{name: 'rvo', vxmax: {v}, vymax: {v}, acce: 1.0, factor: 1.0}}
    vel_min: [-{v}, -1.0]
    vel_max: [{v}, 1.0]
"""


def irsim_steps_per_s(n: int, steps: int, size_m: tuple[float, float] = (4.8, 3.2)
                      ) -> tuple[float, int] | None:
    """IR-SIM steps per second with ``n`` robots on a circle in a world of ``size_m``, each
    bound for the point across (its ``circle`` distribution's goals), and how many of them
    moved (None when ir-sim is not installed)."""
    try:
        import irsim
    except ImportError:
        return None
    logging.getLogger("irsim").setLevel(logging.ERROR)
    with tempfile.TemporaryDirectory() as tmp:
        world = Path(tmp) / "world.yaml"
        w, h = size_m
        world.write_text(IRSIM_WORLD.format(n=n, dt=DT_S, v=TOP_SPEED_MPS, w=w, h=h,
                                            cx=w / 2, cy=h / 2, r=min(w, h) / 2 - 0.2))
        env = irsim.make(str(world), headless=True, log_level="ERROR")
        try:
            if len(env.robot_list) != n:
                raise RuntimeError(f"IR-SIM made {len(env.robot_list)} robots, not {n}")
            first = [np.array(r.state[:2]).ravel() for r in env.robot_list]
            start = time.perf_counter()
            for _ in range(steps):
                env.step()
            rate = steps / (time.perf_counter() - start)
            moved = sum(float(np.hypot(*(np.array(r.state[:2]).ravel() - a))) > 1e-6
                        for r, a in zip(env.robot_list, first, strict=True))
            return rate, moved
        finally:
            env.end()


def agent_memory_mb() -> tuple[float, float]:
    """Resident and proportional memory (MB) of one ``clickswarm agent`` process, up on
    the bus and waiting for its game (the same imports as in a game)."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    children = Children()
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), str(root / "operator")]))
    agent = None
    try:
        children.start("router", "router", ["router", "--listen", endpoint])
        wait_port(port)
        agent = subprocess.Popen([sys.executable, "-m", "clickswarm", "agent", "--id", "r1",
                                  "--connect", endpoint, "--session", SESSION], env=env, cwd=root)
        keys = bus.Keys(SESSION)
        with bus.open_session(bus.BusOptions(connect=(endpoint,), session=SESSION)) as session:
            deadline = time.monotonic() + 60
            while not bus.alive_ids(session, keys, "agent", 0.5):
                if time.monotonic() > deadline:
                    raise TimeoutError("the agent did not come up in 60 s")
            time.sleep(0.5)
        fields = {}
        for line in Path(f"/proc/{agent.pid}/smaps_rollup").read_text().splitlines()[1:]:
            name, value = line.split(":", 1)
            fields[name] = float(value.split()[0]) / 1024
        return fields["Rss"], fields["Pss"]
    finally:
        if agent is not None:
            agent.terminate()
            try:
                agent.wait(10)
            except subprocess.TimeoutExpired:
                agent.kill()
                agent.wait(5)
        children.stop()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="3,12,24,48", help="team sizes, comma separated")
    parser.add_argument("--ticks", type=int, default=300, help="ticks of each baseline")
    parser.add_argument("--config", default="A", help="game configuration")
    parser.add_argument("--policy", default="none",
                        help="policy of every robot; several, comma separated (fixed,orca): "
                        "a row for each at every size, against the same IR-SIM run")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--make-game", type=int, metavar="K",
                        help="play a generated game per size, K points per robot, in place "
                        "of --config")
    parser.add_argument("--no-memory", action="store_true",
                        help="do not measure an agent process's memory")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    if not args.no_memory:
        rss, pss = agent_memory_mb()
        print(f"one agent process: resident {rss:.1f} MB, proportional {pss:.1f} MB")
    sizes = [int(s) for s in args.sizes.split(",")]
    game_is = f"make-game --points-per-robot {args.make_game}" if args.make_game else \
        f"--config {args.config}"
    policies = [p.strip() for p in args.policy.split(",") if p.strip()]
    print(f"game: {game_is} --policy {args.policy} --seed {args.seed}, lockstep, "
          f"dt {DT_S} s; baselines {args.ticks} ticks each")
    try:
        import irsim  # noqa: F401
    except ImportError:
        print("IR-SIM is not installed (an optional bench dependency: "
              "pip install 'clickswarm[bench]'); its columns are skipped")
    print(f"{'robots':>6} {'policy':>7} {'game t/s':>9} {'game xRT':>9} {'1-tick t/s':>10} "
          f"{'bare t/s':>9} "
          f"{'1-tick/bare':>11} {'IR-SIM t/s':>11} {'IR-SIM xRT':>11} {'game/IR-SIM':>12} "
          f"{'late':>5} {'same':>5} {'moved':>7} {'IR moved':>8}")
    made = Path(tempfile.mkdtemp(prefix="sim_speed."))
    for n in sizes:
        config: str = args.config
        robots: int | None = n
        if args.make_game:
            config, robots = str(made / f"made{n}.toml"), None
            write_game(Path(config), n, *rooms_for(n), args.make_game, args.seed)
        game = load_game(config, robots)
        bare = bare_ticks_per_s(n, args.ticks, config)
        irsim = irsim_steps_per_s(n, args.ticks, (game.arena.width_m, game.arena.height_m))
        for policy in policies:
            options = PlayOptions(config=config, robots=robots, policy=policy, seed=args.seed)
            s = play(options)
            one = play(dataclasses.replace(options, lookahead=1))  # the same game, tick by tick
            game_tps, one_tps = (x["sim_time_s"] / DT_S / x["wall_time_s"] for x in (s, one))
            late = sum(r["late_inputs"] for x in (s, one) for r in x["robots"].values())
            moved = sum(r["path_length_m"] > 0 for r in s["robots"].values())
            ir = ("-", "-", "-", "-") if irsim is None else (
                f"{irsim[0]:.0f}", f"{irsim[0] * DT_S:.1f}", f"{game_tps / irsim[0]:.2f}",
                f"{irsim[1]}/{n}")
            print(f"{n:>6} {policy:>7} {game_tps:>9.0f} {game_tps * DT_S:>9.1f} "
                  f"{one_tps:>10.0f} {bare:>9.0f} {one_tps / bare:>11.2f} {ir[0]:>11} "
                  f"{ir[1]:>11} {ir[2]:>12} {late:>5} "
                  f"{'yes' if comparable(s) == comparable(one) else 'NO':>5} "
                  f"{f'{moved}/{n}':>7} {ir[3]:>8}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
