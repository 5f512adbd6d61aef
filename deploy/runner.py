"""Where an experiment's games are played: one after another, ``--jobs N`` at once on
this host, or as tasks of a Dask cluster (``--dask ADDRESS``).

A game is a :class:`GameTask` (what :func:`swarm_launch.launch.play` needs, and the name of its
recording), and comes back as a :class:`Played` in the order games finish. A lockstep
game is fixed by its seed, so where it was played does not change its summary; one in
which a robot was lost (a host too busy to keep a process's link) is played again
(:func:`replaying_lost`).

- Sequential: :func:`play_local` in this process.
- ``--jobs N``: a process pool (``spawn``, each worker dying with this process,
  ``PR_SET_PDEATHSIG``), each worker calling :func:`play_local` on its main thread. Not
  threads: ``play`` sets a SIGTERM handler (only the main thread may) and each game
  captures the launcher's stderr (one per process). Each game picks a free loopback
  port for its bus (:func:`swarm_launch.launch.own_bus`) and has a session of its own, so two
  games never hear each other even if a port were reused between them.
- ``--dask ADDRESS``: each game a task (:func:`play_remote`) that runs ``clickswarm play``
  as a subprocess on the worker's host (a Dask worker runs tasks on threads, in a
  daemonic process: neither may start ``play``'s processes), with the mined policy files
  sent along, and sends back the summary and the recording's bytes, which are written
  under ``--out`` here: the workers need clickswarm, not this host's files.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import logging
import multiprocessing as mp
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

GAME_TIMEOUT_S = 3600.0  # a remote game's subprocess is killed after this (wall time)
# a lockstep game in which a robot was lost is played again at most this many times
LOST_REPLAYS = 2

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GameTask:
    """One game to play (picklable: it travels to a pool worker or a Dask worker)."""

    label: str  # the condition's
    config: str
    seed: int
    team: str  # as play --policy takes it
    persona: str | None  # a scripted player clicks
    max_sim_time_s: float
    session: str  # the game's own bus session
    rrd: str | None  # record to OUT/rrd/<this>
    files: tuple[tuple[str, bytes], ...] = ()  # mined policy files, for a remote worker
    speed: float | None = None  # realtime at this many times real time; None: lockstep

    def mode(self) -> str:
        return "lockstep" if self.speed is None else "realtime"


@dataclass(frozen=True)
class Played:
    task: GameTask
    summary: dict[str, Any] | None
    error: str = ""  # one line, when summary is None
    said: str = ""  # the launcher's lines, for a failed game
    rrd_bytes: bytes | None = None  # a remote game's recording


def replaying_lost(play_once: Callable[[GameTask], Played], task: GameTask) -> Played:
    """The game played by ``play_once``; a lockstep one again (at most ``LOST_REPLAYS``
    times) while a robot was lost in it. A lockstep game is fixed by its seed only while
    every robot answers every tick: a robot is lost when its process or link stalls
    (a host too busy to keep its zenoh lease), which is the host's doing, not the
    policy's. The last game is kept, with a warning, if every try lost one."""
    played = play_once(task)
    for attempt in range(LOST_REPLAYS + 1):
        lost = _lost(played)
        if not lost or task.speed is not None:
            break
        again = attempt < LOST_REPLAYS
        log.warning("%s %s seed %d: robot(s) %s lost (a stalled process or link); %s",
                    task.label, task.config, task.seed, ",".join(lost),
                    "playing it again" if again else "kept as it is")
        if again:
            played = play_once(task)
    return played


def _lost(played: Played) -> list[str]:
    robots = (played.summary or {}).get("robots", {})
    return [r for r, s in robots.items() if s.get("lost")]


def play_local(task: GameTask, out: Path) -> Played:
    """Play the game in this process, recording to ``out/rrd``."""
    return replaying_lost(functools.partial(_play_here, out=out), task)


def _play_here(task: GameTask, out: Path) -> Played:
    from swarm_launch.launch import PlayOptions, play

    rrd = out / "rrd" / task.rrd if task.rrd else None
    if rrd is not None:
        rrd.parent.mkdir(parents=True, exist_ok=True)
    launcher_lines = io.StringIO()
    try:
        with contextlib.redirect_stderr(launcher_lines):
            summary = play(PlayOptions(
                config=task.config, policy=task.team, seed=task.seed, mode=task.mode(),
                speed=task.speed or 1.0, max_sim_time_s=task.max_sim_time_s,
                session=task.session,
                record=str(rrd) if rrd else None,
                operator=f"scripted:{task.persona}" if task.persona else None))
    except (RuntimeError, TimeoutError) as exc:
        return Played(task, None, one_line(str(exc)), launcher_lines.getvalue())
    return Played(task, summary)


def one_line(text: str) -> str:
    return " / ".join(ln.strip() for ln in text.strip().splitlines() if ln.strip()) or "?"


def _repoint(team: str, paths: dict[str, str]) -> str:
    """The team spec with each mined policy file ``paths`` names at its new path."""
    from swarm.policies import is_team

    def one(spec: str) -> str:
        if not spec.startswith("mined:"):
            return spec
        path, at, mode = spec.removeprefix("mined:").partition("@")
        return f"mined:{paths.get(path, path)}{at}{mode}"

    if not is_team(team):
        return one(team)
    return ",".join(f"{r}={one(p)}" for r, _, p in (part.partition("=")
                                                     for part in team.split(",")))


def play_remote(task: GameTask) -> Played:
    """A Dask task: ``clickswarm play`` on this host in a subprocess, the policy files
    written to a folder of its own; the summary names them as the client did."""
    return replaying_lost(_play_subprocess, task)


def _play_subprocess(task: GameTask) -> Played:
    with tempfile.TemporaryDirectory(prefix="clickswarm-task-") as tmp:
        paths = {}
        for i, (path, content) in enumerate(task.files):
            paths[path] = str(Path(tmp) / f"policy{i}_{Path(path).name}")
            Path(paths[path]).write_bytes(content)
        rrd = Path(tmp) / "game.rrd" if task.rrd else None
        argv = [sys.executable, "-m", "clickswarm", "-q", "play", "--config", task.config,
                "--policy", _repoint(task.team, paths), "--seed", str(task.seed),
                "--mode", task.mode(), *(["--speed", repr(task.speed)] if task.speed else []),
                "--max-sim-time", repr(task.max_sim_time_s),
                "--session", task.session, "--json",
                *(["--record", str(rrd)] if rrd else []),
                *(["--operator", f"scripted:{task.persona}"] if task.persona else [])]
        try:
            done = subprocess.run(argv, capture_output=True, text=True, check=False,
                                  timeout=GAME_TIMEOUT_S, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            return Played(task, None, f"no end after {GAME_TIMEOUT_S:g} s (wall time)")
        lines = done.stdout.strip().splitlines()
        if done.returncode != 0 or not lines:
            last = (done.stderr.strip().splitlines() or [f"status {done.returncode}"])[-1]
            return Played(task, None, last.removeprefix("clickswarm play: error: "),
                          done.stderr)
        summary = json.loads(lines[-1])
        back = {new: old for old, new in paths.items()}
        for robot in summary["robots"].values():
            robot["policy"] = _repoint(robot["policy"], back)
        return Played(task, summary, rrd_bytes=rrd.read_bytes() if rrd and rrd.exists()
                      else None)


def games(tasks: Sequence[GameTask], out: Path, jobs: int = 1,
          dask: str | None = None) -> Iterator[Played]:
    """Play every task; each game as it finishes (a game that fails is a Played with its
    error, and the others go on)."""
    if dask is not None:
        yield from _on_dask(tasks, out, dask)
    elif jobs > 1 and len(tasks) > 1:
        yield from _in_pool(tasks, out, jobs)
    else:
        for task in tasks:
            yield play_local(task, out)


def _in_pool(tasks: Sequence[GameTask], out: Path, jobs: int) -> Iterator[Played]:
    from swarm.localhost import die_with_parent

    pool = ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=mp.get_context("spawn"),
                               initializer=die_with_parent)
    try:
        futures = {pool.submit(play_local, t, out): t for t in tasks}
        for future in as_completed(futures):
            yield _result(future, futures[future])
    except BaseException:  # interrupted (or the consumer stopped): end the games in flight
        # the workers' own processes stop with them (play stops its children on SIGTERM)
        for proc in list(getattr(pool, "_processes", {}).values()):  # 3.14: terminate_workers
            proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _result(future: Future, task: GameTask) -> Played:
    try:
        played: Played = future.result()
        return played
    except Exception as exc:  # the worker died, or the task could not be sent
        return Played(task, None, one_line(f"{type(exc).__name__}: {exc}"))


def connect_dask(address: str) -> Any:
    """A client of the Dask scheduler at ``address``; ValueError (one line) when dask is not
    installed or no scheduler answers."""
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("--dask needs dask.distributed, which is not installed: pip install "
                         "'clickswarm[cluster]' (or 'dask[distributed]')") from None
    try:
        return Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ValueError(f"--dask {address}: no Dask scheduler answered "
                         f"({one_line(str(exc)) or type(exc).__name__})") from None


def with_files(task: GameTask) -> GameTask:
    """The task with the bytes of each mined policy file its team names."""
    from swarm.policies import is_team

    specs = [p.partition("=")[2] for p in task.team.split(",")] if is_team(task.team) \
        else [task.team]
    paths = sorted({s.removeprefix("mined:").partition("@")[0] for s in specs
                    if s.startswith("mined:")})
    return replace(task, files=tuple((p, Path(p).read_bytes()) for p in paths))


def _on_dask(tasks: Sequence[GameTask], out: Path, address: str) -> Iterator[Played]:
    from distributed import as_completed as dask_completed

    client = connect_dask(address)
    futures: dict[Any, GameTask] = {}
    try:
        for t in tasks:
            futures[client.submit(play_remote, with_files(t), pure=False,
                                  key=f"clickswarm-game-{t.session}")] = t
        for future in dask_completed(list(futures)):
            task = futures[future]
            try:
                played = future.result()
            except Exception as exc:  # the worker died, or clickswarm is not installed there
                played = Played(task, None, one_line(f"dask: {type(exc).__name__}: {exc}"))
            if played.rrd_bytes is not None and task.rrd:
                rrd = out / "rrd" / task.rrd
                rrd.parent.mkdir(parents=True, exist_ok=True)
                rrd.write_bytes(played.rrd_bytes)
                played = replace(played, rrd_bytes=None)
            yield played
    finally:
        client.cancel(list(futures))
        client.close()
