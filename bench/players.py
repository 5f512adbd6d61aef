"""Many players on one ``clickswarm serve``: one Chromium, a page per player, each a
series of realtime games, played by a script in the page.

Starts ``clickswarm serve`` with ``--players N`` made-up players (``--max-games N``: all
at once), opens one headless Chromium with a page per player, and runs in each page a
player (``PAGE_PLAYER``) that presses start for each game and clicks the robot of the
closest pair when the pair closes in, and again once they are apart, by dispatching
clicks on the canvas where the robot is drawn; it logs each click's robot, the sim time
the page showed (the Command's ``view_t_s``) and the wall time (``performance
.timeOrigin + now()``, ms since the epoch). While a game runs the bench listens on its
bus (the admin page gives its endpoint) for ``robot/*/cmd``, stamping each Command as
it arrives. Printed per game:

- completion: mission complete or not, sim s, wall s of the game (first to last tick);
- clicks, and lost ones: page clicks that are no Command in that player's recording
  (matched by robot and ``view_t_s``);
- late ticks: the world's ticks sent more than half a period after due, % of its ticks;
- click to Command latency, p50 and p99, ms: the page's timestamp to the Command's
  arrival on the game's bus (the page, the WebSocket, the server's loop, zenoh);
- CPU (s, and % of one core over the game's life) and peak memory (PSS, MB: shared
  pages split among the processes that map them) of the
  game's processes: the game's process and play's children (world, agents, recorder),
  sampled every ``SAMPLE_S`` (a process's CPU as last sampled, so a little under);

and the same for the browser (every Chromium process) and the server over the run,
then the CPU of every process sampled by what it is (play, world, agent, record, the
server, Chromium's browser, renderers and GPU process), where the machine's time goes.
On this 2-core machine (the browser on it too), 4 players meet every goal (docs/scale.md).

    python bench/players.py [--players 2] [--games 2] [--configs intersect,close]
                            [--speed 1] [--browser-nice 0] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

import psutil

HERE = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 # the pages are all on screen at once, as each player's is on theirs
                 "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
                 "--disable-backgrounding-occluded-windows"]
ADMIN = "bench-admin-token-0123456789"
SAMPLE_S = 1.0  # PSS costs ~3 ms a process to read
POLL_S = 0.25
DT_S = 0.1  # the world's tick (swarm.options.DT)

# the player in the page: start each game, pause the robot of the closest pair when the
# two close in, resume it when they are apart (or after HOLD_S); every click logged
PAGE_PLAYER = """({near, apart, hold}) => {
  const cs = window.clickswarm;
  const canvas = document.getElementById("arena");
  const start = document.getElementById("start");
  window.benchClicks = [];
  let paused = null, since = 0, lastD = Infinity;
  function clickRobot(id) {
    const xy = cs.robotClientXY(id);
    if (!xy) return false;
    window.benchClicks.push({ k: cs.study().game, robot: id, view_t_s: cs.game.t_s,
                              t_ms: performance.timeOrigin + performance.now() });
    canvas.dispatchEvent(new MouseEvent("click", { clientX: xy.x, clientY: xy.y,
                                                   bubbles: true }));
    return true;
  }
  function closest() {
    const ids = Object.keys(cs.game.poses).sort();
    let best = null;
    for (let i = 0; i < ids.length; i++) for (let j = i + 1; j < ids.length; j++) {
      const a = cs.game.poses[ids[i]], b = cs.game.poses[ids[j]];
      const d = Math.hypot(a.x_m - b.x_m, a.y_m - b.y_m);
      if (!best || d < best.d) best = { d, a: ids[i] };
    }
    return best;
  }
  setInterval(() => {
    const s = cs.study();
    if (!s) return;
    if (s.state === "ready" && !start.hidden) { start.click(); return; }
    if (s.state !== "playing" || cs.game.over || !cs.ready()) {
      paused = null; lastD = Infinity; return;
    }
    const pair = closest();
    if (!pair) return;
    const moving = cs.game.states[pair.a] && cs.game.states[pair.a].mode === "moving";
    if (paused === null && pair.d < near && pair.d < lastD && moving) {
      if (clickRobot(pair.a)) { paused = pair.a; since = performance.now(); }
    } else if (paused !== null && ((pair.d > apart && pair.d > lastD)
                                   || performance.now() - since > hold * 1000)) {
      clickRobot(paused);
      paused = null;
    }
    lastD = pair.d;
  }, 40);
}"""
NEAR_M, APART_M, HOLD_S = 0.35, 0.40, 2.0


@dataclass
class Usage:
    """CPU and peak memory of a process tree, sampled."""

    root: int
    cpu_s: dict[int, float] = field(default_factory=dict)  # per pid, as last sampled
    roles: dict[int, str] = field(default_factory=dict)  # per pid: what it is (role())
    peak_pss: int = 0  # proportional set size: shared pages split among their users
    started: float = field(default_factory=time.monotonic)
    ended: float | None = None

    def sample(self, pids: list[int]) -> None:
        pss = 0
        for pid in pids:
            try:
                p = psutil.Process(pid)
                times, mem = p.cpu_times(), p.memory_full_info()
            except psutil.Error:
                continue
            self.cpu_s[pid] = times.user + times.system
            # as last known: a child names itself once up; an exiting one says nothing
            if (what := role(p)) != "?" or pid not in self.roles:
                self.roles[pid] = what
            pss += mem.pss
        self.peak_pss = max(self.peak_pss, pss)

    def figures(self) -> dict[str, float]:
        wall = (self.ended or time.monotonic()) - self.started
        cpu = sum(self.cpu_s.values())
        return {"cpu_s": round(cpu, 2), "cpu_pct": round(100 * cpu / wall, 1) if wall else 0,
                "pss_mb": round(self.peak_pss / 2**20, 1)}


    def by_role(self) -> dict[str, tuple[float, int]]:
        """CPU seconds and processes per role."""
        out: dict[str, tuple[float, int]] = {}
        for pid, cpu in self.cpu_s.items():
            total, count = out.get(self.roles.get(pid, "?"), (0.0, 0))
            out[self.roles.get(pid, "?")] = (total + cpu, count + 1)
        return out


def role(p: psutil.Process) -> str:
    """What a process is: a Chromium process's type (browser, renderer, gpu-process,
    utility), a game's process's role (game, world, agent, recorder), a clickswarm
    command's subcommand (serve), or its name."""
    try:
        argv = p.cmdline()
    except psutil.Error:
        return "?"
    if "chrom" in p.name().lower():
        kinds = [a.split("=", 1)[1] for a in argv if a.startswith("--type=")]
        return f"chromium {kinds[0] if kinds else 'browser'}"
    name = p.name()  # a game's processes are named by clickswarm: "agent-r1", "game-p1-2"
    if not name.startswith("python"):
        return name.split("-", 1)[0]
    words = [a for a in argv if not a.startswith("-")]
    for i, word in enumerate(words[:-1]):
        if word.endswith("clickswarm"):
            return words[i + 1]
    return name


def add_roles(usages: list[Usage]) -> dict[str, tuple[float, int]]:
    """The CPU seconds and processes per role of many process trees."""
    out: dict[str, tuple[float, int]] = {}
    for usage in usages:
        for name, (cpu, count) in usage.by_role().items():
            total, n = out.get(name, (0.0, 0))
            out[name] = (total + cpu, n + count)
    return out


def tree(pid: int) -> list[int]:
    try:
        return [pid, *(p.pid for p in psutil.Process(pid).children(recursive=True))]
    except psutil.Error:
        return []


class Watcher:
    """The server's stderr (which game process started with which pid) and a sampler of
    every game's processes, the browser's and the server's."""

    def __init__(self, server: subprocess.Popen) -> None:
        self.server = server
        self.games: dict[tuple[str, int], Usage] = {}
        self.browser = Usage(0)
        self.serve = Usage(server.pid)
        self.bench = Usage(os.getpid())  # this process and Playwright's driver
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=self._sample, daemon=True).start()

    def _read(self) -> None:
        assert self.server.stderr is not None
        for line in self.server.stderr:
            self.lines.append(line.rstrip())
            found = re.search(r"started game (\w+)-(\d+) pid (\d+)", line)
            if found:
                with self.lock:
                    self.games[(found[1], int(found[2]))] = Usage(int(found[3]))

    def _sample(self) -> None:
        while not self.stop.wait(SAMPLE_S):
            with self.lock:
                for usage in self.games.values():
                    if usage.ended is None:
                        pids = tree(usage.root)
                        usage.sample(pids)
                        if not pids:
                            usage.ended = time.monotonic()
            self.serve.sample([self.server.pid])
            chromium = chromium_pids()
            self.browser.sample(chromium)
            self.bench.sample([os.getpid(), *(p.pid for p in psutil.Process().children()
                                              if p.pid != self.server.pid
                                              and p.pid not in chromium)])


def renice(pid: int, nice: int) -> None:
    """Every thread of a process at ``nice`` (Linux's niceness is a thread's own; the
    threads it starts later inherit it from the one that starts them), and its autogroup:
    with ``kernel.sched_autogroup_enabled`` each session shares the CPU equally with the
    others whatever its threads' niceness, and Playwright starts Chromium in a session of
    its own, so without this the browser takes half of the machine however nice it is."""
    try:
        for thread in psutil.Process(pid).threads():
            os.setpriority(os.PRIO_PROCESS, thread.id, nice)
        Path(f"/proc/{pid}/autogroup").write_text(str(nice))
    except (psutil.Error, OSError):
        pass


def chromium_pids() -> list[int]:
    pids = []
    for p in psutil.Process().children(recursive=True):
        try:
            if "chrom" in p.name().lower():
                pids.append(p.pid)
        except psutil.Error:
            pass
    return pids


class BusEar:
    """Commands as they arrive on each running game's bus: (player, k) -> list of
    (robot, view_t_s, arrival epoch s)."""

    def __init__(self) -> None:
        self.heard: dict[tuple[str, int], list[tuple[str, float, float]]] = {}
        self.sessions: dict[tuple[str, int], object] = {}

    def follow(self, running: list[dict]) -> None:
        """Join the games that started, leave those that ended."""
        now = {(g["player"], g["game"]): g for g in running if g["bus"]}  # its bus is up
        for game in set(self.sessions) - set(now):
            self.sessions.pop(game).close()  # type: ignore[attr-defined]
        for game in set(now) - set(self.sessions):
            self.sessions[game] = self._join(game, now[game]["bus"], now[game]["session"])

    def _join(self, game: tuple[str, int], endpoint: str, session_name: str) -> object:
        from swarm import bus
        from swarm.messages import Command, decode

        heard = self.heard.setdefault(game, [])
        session = bus.open_session(bus.BusOptions(connect=(endpoint,), session=session_name))

        def on_sample(sample) -> None:
            arrived = time.time()
            cmd = decode(Command, sample.payload.to_bytes())
            heard.append((cmd.robot, round(cmd.view_t_s or 0.0, 3), arrived))

        session.declare_subscriber(bus.Keys(session_name).robot("*", "cmd"), on_sample)
        return session

    def close(self) -> None:
        for session in self.sessions.values():
            session.close()  # type: ignore[attr-defined]


def start_server(out: Path, players: int, args: argparse.Namespace) -> tuple[
        subprocess.Popen, str, dict[str, str]]:
    tokens = {f"p{i}": f"bench-player-{i}-0123456789" for i in range(1, players + 1)}
    players_file = out / "players.toml"
    players_file.write_text("".join(f'[players.{n}]\ntoken = "{t}"\n'
                                    for n, t in tokens.items()))
    from swarm.localhost import free_port

    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "clickswarm", "serve", "--players", str(players_file), "--port",
         str(port), "--admin-token", ADMIN, "--out", str(out), "--games", str(args.games),
         "--configs", args.configs, "--speed", str(args.speed), "--max-sim-time",
         str(args.max_sim_time), "--max-games", str(players)],
        env=dict(os.environ, PYTHONUNBUFFERED="1"), cwd=HERE, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    for line in server.stdout:  # type: ignore[union-attr]
        if "admin page" in line:
            break
    threading.Thread(target=drain, args=(server.stdout,), daemon=True).start()
    return server, f"http://127.0.0.1:{port}", tokens


def drain(pipe) -> None:
    """Read a pipe to its end (the server's lines, so that it never blocks on them)."""
    for _ in pipe:
        pass


def status(url: str) -> dict:
    with urllib.request.urlopen(f"{url}/admin/status?token={ADMIN}", timeout=5) as reply:
        return json.loads(reply.read())


def play(url: str, tokens: dict[str, str], args: argparse.Namespace, ear: BusEar) -> tuple[
        dict, dict[str, list[dict]]]:
    """Every page plays its series to the end; the last status and each page's clicks."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            pages = {}
            for name, token in tokens.items():
                page = pages[name] = browser.new_page(viewport={"width": 1200, "height": 760})
                page.goto(f"{url}/?token={token}")
                page.wait_for_function("window.clickswarm && clickswarm.study()")
                page.evaluate(PAGE_PLAYER, {"near": NEAR_M, "apart": APART_M, "hold": HOLD_S})
            for pid in chromium_pids() if args.browser_nice else ():
                renice(pid, args.browser_nice)  # players' browsers are on machines of their own
            deadline = time.monotonic() + args.timeout
            while True:
                now = status(url)
                ear.follow(now["running"])
                if all(pl["state"] == "done" for pl in now["players"]):
                    break
                if time.monotonic() > deadline:
                    raise SystemExit(f"bench: the series did not end within {args.timeout} s")
                next(iter(pages.values())).wait_for_timeout(POLL_S * 1000)
            clicks = {name: page.evaluate("window.benchClicks") for name, page in pages.items()}
        finally:
            browser.close()
    return now, clicks


def game_rows(final: dict, clicks: dict[str, list[dict]], ear: BusEar,
              watcher: Watcher) -> list[dict]:
    from swarm.messages import Command
    from swarm.recording import reader

    rows = []
    for player in final["players"]:
        for result in player["results"]:
            key = (player["player"], result["game"])
            page = [c for c in clicks[key[0]] if c["k"] == result["game"]]
            recorded = {(m.robot, round(m.view_t_s or 0.0, 3)) for _, m in
                        reader.read_messages(result["recording"]) if isinstance(m, Command)}
            arrived = {(r, v): t for r, v, t in ear.heard.get(key, [])}
            latency = sorted(1000 * arrived[(c["robot"], round(c["view_t_s"], 3))]
                             - c["t_ms"] for c in page
                             if (c["robot"], round(c["view_t_s"], 3)) in arrived)
            s = result["summary"]
            ticks = max(1, round(s["sim_time_s"] / DT_S))
            usage = watcher.games.get(key)
            rows.append({
                "player": key[0], "game": key[1], "config": result["config"],
                "complete": s["mission_complete"], "sim_s": s["sim_time_s"],
                "wall_s": s["wall_time_s"], "collisions": s["collisions"],
                "clicks": len(page), "lost": sum((c["robot"], round(c["view_t_s"], 3))
                                                 not in recorded for c in page),
                "late_pct": round(100 * s.get("late_ticks", 0) / ticks, 1),
                "latency_p50_ms": round(statistics.median(latency), 1) if latency else None,
                "latency_p99_ms": round(percentile(latency, 99), 1) if latency else None,
                **(usage.figures() if usage else {})})
    return rows


def print_rows(rows: list[dict], watcher: Watcher) -> None:
    print(f"{'player':6} {'game':>4} {'config':9} {'done':>4} {'sim s':>6} {'wall s':>6} "
          f"{'coll':>4} {'clicks':>6} {'lost':>4} {'late %':>6} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'cpu s':>6} {'cpu %':>6} {'pss MB':>7}")
    for r in rows:
        lat = [f"{v:7.1f}" if v is not None else f"{'-':>7}"
               for v in (r["latency_p50_ms"], r["latency_p99_ms"])]
        done = "yes" if r["complete"] else "no"
        print(f"{r['player']:6} {r['game']:>4} {r['config']:9} {done:>4} {r['sim_s']:6.1f} "
              f"{r['wall_s']:6.1f} {r['collisions']:>4} {r['clicks']:>6} {r['lost']:>4} "
              f"{r['late_pct']:6.1f} {lat[0]} {lat[1]} {r.get('cpu_s', 0):6.1f} "
              f"{r.get('cpu_pct', 0):6.1f} {r.get('pss_mb', 0):7.1f}")
    for name, usage in (("browser", watcher.browser), ("server", watcher.serve),
                        ("bench (this process, Playwright's driver)", watcher.bench)):
        f = usage.figures()
        print(f"{name}: cpu {f['cpu_s']} s ({f['cpu_pct']} % of a core over the run), "
              f"peak pss {f['pss_mb']} MB")
    print("cpu s by process (processes), games, server and browser together:")
    roles = add_roles([*watcher.games.values(), watcher.serve, watcher.browser])
    for name, (cpu, count) in sorted(roles.items(), key=lambda kv: -kv[1][0]):
        print(f"  {name:24} {cpu:8.2f} ({count})")


def percentile(values: list[float], pct: float) -> float:
    """The ``pct`` percentile of sorted ``values`` (nearest rank)."""
    return values[min(len(values) - 1, max(0, round(pct / 100 * len(values) + 0.5) - 1))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--players", type=int, default=2,
                        help="made-up players, all playing at once, a page each")
    parser.add_argument("--games", type=int, default=2, help="games in each one's series")
    parser.add_argument("--configs", default="intersect,close",
                        help="the series' configurations, in turn")
    parser.add_argument("--speed", type=float, default=1.0, help="the games' realtime speed")
    parser.add_argument("--max-sim-time", type=float, default=120.0,
                        help="a game's end, sim s, if its mission is not complete before")
    parser.add_argument("--timeout", type=float, default=600.0, help="wall s for the series")
    parser.add_argument("--browser-nice", type=int, default=0, metavar="N",
                        help="run Chromium at niceness N (19: the server's CPU goes to the "
                             "games first, as when each player's browser is on their own "
                             "machine)")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    sys.path.insert(0, str(HERE))
    with tempfile.TemporaryDirectory(prefix="bench-players-") as tmp:
        server, url, tokens = start_server(Path(tmp), args.players, args)
        watcher, ear = Watcher(server), BusEar()
        try:
            final, clicks = play(url, tokens, args, ear)
            rows = game_rows(final, clicks, ear, watcher)
        finally:
            ear.close()
            watcher.stop.set()
            server.send_signal(signal.SIGTERM)
            server.wait(30)
    print_rows(rows, watcher)
    if args.json:
        roles = add_roles([*watcher.games.values(), watcher.serve, watcher.browser])
        args.json.write_text(json.dumps({"games": rows, "browser": watcher.browser.figures(),
                                         "server": watcher.serve.figures(),
                                         "cpu_s_by_role": roles}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
