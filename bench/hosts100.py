"""A hundred robots across four hosts, in real time: the game, and what each agent costs.

Network namespaces (:mod:`swarm.netns`'s ``Hosts``, a router per host as the README
recommends): the main router and the world on host r, ``--robots`` agents spread
in equal blocks over ``--hosts`` hosts (r1..r25 on a, r26..r50 on b, ...), each
host's agents connected to that host's router. Once every agent's liveliness
token is up, the world plays a realtime game (``--speed``: sim seconds per wall
second) of ``--config`` with ``--policy fixed``. Every 0.5 s the script reads
each process's /proc/PID/stat (CPU time), /proc/PID/status (VmRSS, RssAnon) and
/proc/PID/smaps_rollup (Pss). Prints the world's summary figures (mission
complete, collisions, late ticks, worst tick lateness), then CPU (share of one
core over the game) and memory (the most seen) per agent, min / median / max,
and for the world and the routers. Needs root and iproute2; every namespace and
process it made is removed on exit, Ctrl-C and SIGTERM included.

    sudo python bench/hosts100.py [--robots 100] [--hosts 4] [--speed 1] [--json FILE]
    clickswarm make-game --robots 100 --rooms 14x10 --points-per-robot 20 --seed 1 \
        --out g100.toml  # every robot has 20 points: 129 sim s
    sudo python bench/hosts100.py --config g100.toml --speed 0.25 --max-sim-time 250
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import zenoh  # noqa: E402

from swarm import bus  # noqa: E402
from swarm.arena import ConfigError, load_game  # noqa: E402
from swarm.netns import PORT, Hosts, ready_for_hosts  # noqa: E402

HOST_NAMES = "abcdefgh"
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
SAMPLE_S = 0.5
MB = 1024 * 1024


@dataclass
class Usage:
    """What /proc says of one process over the game: CPU seconds at the first and last
    samples, and the most resident / proportional / anonymous memory seen."""

    first_cpu_s: float | None = None
    last_cpu_s: float = 0.0
    rss_b: int = 0
    pss_b: int = 0
    anon_b: int = 0
    samples: int = 0

    def sample(self, pid: int) -> None:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            if stat[0] == "Z":
                return
            status = _kb_fields(Path(f"/proc/{pid}/status").read_text())
            rollup = _kb_fields(Path(f"/proc/{pid}/smaps_rollup").read_text())
        except (OSError, IndexError):  # gone between two reads
            return
        cpu_s = (int(stat[11]) + int(stat[12])) / CLOCK_TICKS
        if self.first_cpu_s is None:
            self.first_cpu_s = cpu_s
        self.last_cpu_s = cpu_s
        self.rss_b = max(self.rss_b, status.get("VmRSS", 0))
        self.anon_b = max(self.anon_b, status.get("RssAnon", 0))
        self.pss_b = max(self.pss_b, rollup.get("Pss", 0))
        self.samples += 1

    def cpu_s(self) -> float:
        return 0.0 if self.first_cpu_s is None else self.last_cpu_s - self.first_cpu_s


def _kb_fields(text: str) -> dict[str, int]:
    """``Name:   1234 kB`` lines of /proc -> {name: bytes}."""
    out = {}
    for line in text.splitlines():
        name, _, value = line.partition(":")
        parts = value.split()
        if len(parts) == 2 and parts[1] == "kB" and parts[0].isdigit():
            out[name] = int(parts[0]) * 1024
    return out


def placement(robots: int, hosts: int) -> dict[str, str]:
    """Robot id -> host name, in equal contiguous blocks (r1.. on a, then b, ...)."""
    names = HOST_NAMES[:hosts]
    return {f"r{i + 1}": names[i * hosts // robots] for i in range(robots)}


def _wait_agents(session: zenoh.Session, keys: bus.Keys, robots: int, timeout: float) -> float:
    """Seconds until the liveliness tokens of ``robots`` agents are up (a liveliness
    subscriber, the tokens up already coming first as its history)."""
    started = time.monotonic()
    up: set[str] = set()
    changed = threading.Condition()

    def on_token(sample: zenoh.Sample) -> None:
        with changed:
            if sample.kind == zenoh.SampleKind.PUT:
                up.add(str(sample.key_expr))
            else:
                up.discard(str(sample.key_expr))
            changed.notify_all()

    sub = session.liveliness().declare_subscriber(keys.alive("agent"), on_token, history=True)
    try:
        with changed:
            if not changed.wait_for(lambda: len(up) >= robots, timeout):
                raise TimeoutError(f"{len(up)} of {robots} agents up after {timeout:.0f} s")
    finally:
        sub.undeclare()
    return time.monotonic() - started


def run(args: argparse.Namespace, tmp: Path) -> dict:
    where = placement(args.robots, args.hosts)
    points = len(load_game(args.config, args.robots).points)
    hosts = Hosts(tuple(HOST_NAMES[:args.hosts]), per_host=True)
    try:
        hosts.build()
        hosts.start_routers(tmp)
        routers = dict(zip(("r", *hosts.far), hosts.procs))
        agents = {rid: hosts.run(h, "agent", "--id", rid, "--config", args.config, "--robots",
                                 str(args.robots), "--policy", "fixed",
                                 "--connect", hosts.endpoint(h), log=tmp / f"{rid}.log")
                  for rid, h in where.items()}
        keys = bus.Keys()
        with bus.open_session(bus.BusOptions(
                connect=(f"tcp/{hosts.addr('t', 1)}:{PORT}",))) as session:
            startup_s = _wait_agents(session, keys, args.robots, args.startup_timeout)
        logging.info("%d agents up in %.1f s; the game starts", args.robots, startup_s)
        summary_file = tmp / "summary.json"
        world = hosts.run("r", "world", "--config", args.config, "--robots", str(args.robots),
                          "--mode", "realtime", "--speed", str(args.speed), "--max-sim-time",
                          str(args.max_sim_time), "--summary", str(summary_file),
                          "--connect", hosts.endpoint("r"), log=tmp / "world.log")
        watched = {**{f"agent {r}": p for r, p in agents.items()}, "world": world,
                   **{f"router {h}": p for h, p in routers.items()}}
        usage = {name: Usage() for name in watched}
        started = time.monotonic()
        deadline = started + args.max_sim_time / args.speed + 120
        while world.poll() is None and time.monotonic() < deadline:
            for name, proc in watched.items():
                usage[name].sample(proc.pid)
            time.sleep(SAMPLE_S)
        game_wall_s = time.monotonic() - started
        if world.poll() is None:
            raise TimeoutError(f"the world did not end within {deadline - started:.0f} s")
        if not summary_file.exists():
            raise RuntimeError(f"the world wrote no summary: "
                               f"{(tmp / 'world.log').read_text()[-800:]}")
        summary = json.loads(summary_file.read_text())
    finally:
        hosts.destroy()
    return report(args, summary, usage, startup_s, game_wall_s, where, points)


def report(args, summary: dict, usage: dict[str, Usage], startup_s: float, wall_s: float,
           where: dict[str, str], points: int) -> dict:
    def figures(u: Usage) -> dict:
        return {"cpu_s": round(u.cpu_s(), 2), "cpu_share": round(u.cpu_s() / wall_s, 3),
                "rss_mb": round(u.rss_b / MB, 1), "pss_mb": round(u.pss_b / MB, 1),
                "anon_mb": round(u.anon_b / MB, 1), "samples": u.samples}

    procs = {name: figures(u) for name, u in usage.items()}
    agents = [v for k, v in procs.items() if k.startswith("agent ")]
    spread = {k: {"min": min(a[k] for a in agents),
                  "median": round(statistics.median(a[k] for a in agents), 3),
                  "max": max(a[k] for a in agents)}
              for k in ("cpu_share", "rss_mb", "pss_mb", "anon_mb")}
    return {
        "robots": args.robots, "hosts": args.hosts, "speed": args.speed, "config": args.config,
        "placement": where, "agents_up_s": round(startup_s, 1), "game_wall_s": round(wall_s, 1),
        "game": {k: summary.get(k) for k in (
            "mission_complete", "collisions", "late_ticks", "max_tick_lateness_s", "sim_time_s",
            "wall_time_s", "realtime_factor", "min_pair_distance_m")},
        "ticks": round(summary["sim_time_s"] / 0.1) + 1,
        "lost": sorted(r for r, s in summary["robots"].items() if s["lost"]),
        "visited": sorted({p for s in summary["robots"].values() for p in s["visited"]}),
        "points": points,
        "pause_s": round(sum(s["pause_time_s"] for s in summary["robots"].values()), 1),
        "moved": sum(s["path_length_m"] > 0 for s in summary["robots"].values()),
        "agents": spread, "processes": procs}


def show(r: dict) -> str:
    g = r["game"]
    lines = [
        f"{r['robots']} robots on {r['hosts']} hosts, config {r['config']}, realtime x"
        f"{r['speed']:g}, policy fixed; agents up in {r['agents_up_s']} s",
        f"game: mission complete {g['mission_complete']}; collisions {g['collisions']}; "
        f"late ticks {g['late_ticks']} of {r['ticks']}; max tick lateness "
        f"{g['max_tick_lateness_s']} s; {g['sim_time_s']} sim s in {g['wall_time_s']} wall s "
        f"(x{g['realtime_factor']}); closest pair {g['min_pair_distance_m']} m; "
        f"robots lost {len(r['lost'])}",
        f"points visited {len(r['visited'])} of {r['points']}; {r['moved']} robots moved; "
        f"{r['pause_s']} robot-seconds paused",
        "per agent          min   median      max"]
    for key, label in (("cpu_share", "CPU (cores)"), ("rss_mb", "RSS MB"),
                       ("pss_mb", "PSS MB"), ("anon_mb", "anon MB")):
        s = r["agents"][key]
        lines.append(f"  {label:<12} {s['min']:>8} {s['median']:>8} {s['max']:>8}")
    agents_cpu = sum(v["cpu_share"] for k, v in r["processes"].items() if k.startswith("agent"))
    lines.append(f"  all agents together: {agents_cpu:.2f} cores")
    for name, v in r["processes"].items():
        if not name.startswith("agent "):
            lines.append(f"{name:<10} CPU {v['cpu_share']:.2f} cores, RSS {v['rss_mb']} MB, "
                         f"PSS {v['pss_mb']} MB")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=100)
    parser.add_argument("--hosts", type=int, default=4, help=f"1 to {len(HOST_NAMES)}")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="realtime: sim seconds per wall second")
    parser.add_argument("--config", default="A")
    parser.add_argument("--max-sim-time", type=float, default=300.0)
    parser.add_argument("--startup-timeout", type=float, default=300.0,
                        help="seconds to wait for every agent to be up")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args()
    if not 1 <= args.hosts <= len(HOST_NAMES) or args.robots < args.hosts:
        parser.error(f"--hosts {args.hosts} --robots {args.robots}: expected 1 to "
                     f"{len(HOST_NAMES)} hosts and at least one robot per host")
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(message)s")
    if not ready_for_hosts("hosts bench"):
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        try:
            result = run(args, Path(tmp))
        except (ConfigError, TimeoutError, RuntimeError, subprocess.SubprocessError) as exc:
            print(f"hosts bench failed: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:  # namespaces and processes are gone already
            print("hosts bench interrupted", file=sys.stderr)
            return 130
    print(show(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
