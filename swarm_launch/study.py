"""``clickswarm study``: a person's series of realtime console games, recorded and mined.

The paper's players (section 4) each played a series of games, the interest
points different in each; their clicks were mined into one policy per player.
Here a player plays ``--games N`` realtime games in the web console, one after
another, the configurations taken in turn from ``--configs``. One console stays
up at one URL for the whole series (the page never reloads): it shows the
player's name, "game k of N" and a start button, and each game starts when the
player presses it. Every Command carries the player's name in ``issued_by``.
Game k is played by the launcher (:func:`swarm_launch.launch.play`) on a router the
study keeps for all its games (or the one ``--connect`` names, joined with
``--zenoh-config`` as every process of the study is), and recorded to
``OUT/NAME/<config>-<k>.rrd``.
At the end the player's games are mined (``mine --by-operator``; a game without a click is
skipped and listed in the report)
into ``OUT/NAME/`` (report.md, policy.json, range.png, train.arff) and the
report's path is printed. Several players' studies mined together
(``clickswarm mine OUT/*/*.rrd --by-operator --out OUT``) give one policy per player.

Assisted (``--assist``; :mod:`deploy.learn`'s correction loop with a person for the
scripted expert): game 1 is free play (policy ``none``; ``--assist POLICY``: POLICY),
and after each game k the player's tree is mined from all their games so far
(:func:`miner.dagger.mine_round`, as ``clickswarm learn`` mines a round) into
``OUT/NAME/round-k/``; game k + 1 runs it (``mined:OUT/NAME/round-k/policy.json``).
The console marks each click as a correction: a click on a robot the policy lets go
pauses it, on one it holds releases it (a resume), each Command with ``intervention``
and ``policy_said`` (what the robot's state showed the policy had decided). Each
round's figures go to ``OUT/NAME/rounds.json`` (learn's records, one a game), shown on
the page; the last round's ``report.md`` is the series' report.

:class:`Study` is the series without I/O (which game is next, where it goes,
what the page shows); :func:`main` is the edge: router, console, games, miner.
``clickswarm serve`` (:mod:`swarm_launch.serve`) runs many players' series at once with
the same :class:`Study`, :func:`check`, :func:`game_of` and :func:`mine`.
"""

from __future__ import annotations

import argparse
import logging
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm import commandline
from swarm.localhost import wait_for

if TYPE_CHECKING:
    from swarm.bus import BusOptions
    from swarm_launch.launch import PlayOptions

log = logging.getLogger(__name__)

PLAYER_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]{0,31}$")
SESSION = "study"
GAMES = 5  # as each of the paper's players played


@dataclass(frozen=True)
class Played:
    """One game of the series, as it ended."""

    k: int
    config: str
    recording: Path
    clicks: int
    summary: dict[str, Any]
    policy: str = "none"  # what the robots ran
    wall_s: float = 0.0  # how long the game took

    def line(self, games: int) -> str:
        s = self.summary
        return (f"game {self.k} of {games} ({self.config}): mission "
                f"{'complete' if s['mission_complete'] else 'NOT complete'} in "
                f"{s['sim_time_s']} sim s, {s['collisions']} collisions, {self.clicks} clicks")


@dataclass
class Study:
    """A player's series of games: ready -> playing -> ready ... -> mining -> done; on a
    server with more players than games at once (``clickswarm serve``), ready -> queued
    (``place`` in the queue) -> playing."""

    player: str
    configs: tuple[str, ...]
    games: int
    out: Path
    state: str = "ready"
    played: list[Played] = field(default_factory=list)
    last: str = ""  # what the page says about the game before
    report: Path | None = None
    place: int = 0  # in the queue for a game, when queued (1: next)
    # assisted (--assist): None, not; "", game 1 is free play; else game 1's policy
    assist: str | None = None
    tree: str = ""  # the player's latest tree (policy.json), once one is mined
    trees: dict[str, int] = field(default_factory=dict)  # each tree's round (game mined after)
    rounds: list[dict[str, Any]] = field(default_factory=list)  # rounds.json's records

    def __post_init__(self) -> None:
        if not PLAYER_NAME.match(self.player):
            raise ValueError(f"--player {self.player!r}: expected a name of letters, digits, "
                             "'_' or '-', starting with a letter (at most 32)")
        if self.games < 1:
            raise ValueError(f"--games {self.games}: expected at least 1")
        if not self.configs or not all(self.configs):
            raise ValueError(f"--configs {','.join(self.configs)!r}: expected a list such as "
                             "A,C,D")

    @property
    def k(self) -> int:
        """The game being played, or the next one."""
        return min(len(self.played) + 1, self.games)

    def config(self, k: int) -> str:
        return self.configs[(k - 1) % len(self.configs)]

    def recording(self, k: int) -> Path:
        return self.folder / f"{self.config(k)}-{k}.rrd"

    @property
    def folder(self) -> Path:
        """Where the player's recordings (and an assisted series' rounds) go."""
        return self.out / self.player

    @property
    def assisted(self) -> bool:
        return self.assist is not None

    def policy(self, k: int | None = None) -> str:
        """The robots' policy in game k (default: the game being played, or the next):
        ``none``; assisted, the player's latest tree, or before there is one the first
        game's policy."""
        k = self.k if k is None else k
        if k <= len(self.played):
            return self.played[k - 1].policy
        if not self.assisted:
            return "none"
        return f"mined:{self.tree}" if self.tree else (self.assist or "none")

    def tree_round(self, k: int | None = None) -> int | None:
        """The round whose tree game k runs (None: no tree of the player's)."""
        return self.trees.get(self.policy(k).removeprefix("mined:"))

    def assist_text(self) -> str:
        """What the page says of the assistance in game k."""
        policy, k = self.policy(), self.tree_round()
        if k is not None:
            return (f"assisted: the robots run your tree of round {k} "
                    f"({Path(policy.removeprefix('mined:')).relative_to(self.folder)}); click "
                    "a robot it lets go to pause it, one it holds to release it")
        if policy == "none":
            return ("assisted series: the robots run no policy in this game (free play); "
                    "after it they run the tree mined from your clicks")
        return (f"assisted: the robots run {policy}; click a robot it lets go to pause it, "
                "one it holds to release it")

    def start(self) -> str:
        """The player pressed start (or, queued, their turn came)."""
        if self.state not in ("ready", "queued"):
            raise ValueError(f"game {self.k} cannot start: the study is {self.state}")
        self.state, self.place = "playing", 0
        return f"game {self.k} of {self.games} is starting"

    def queued(self, place: int) -> None:
        """The player pressed start and waits for a free game, at ``place`` in the queue."""
        if self.state not in ("ready", "queued"):
            raise ValueError(f"game {self.k} cannot wait: the study is {self.state}")
        self.state, self.place = "queued", place

    def finish(self, clicks: int, summary: dict[str, Any], wall_s: float = 0.0) -> Played:
        k = self.k
        played = Played(k, self.config(k), self.recording(k), clicks, summary,
                        self.policy(k), wall_s)
        self.played.append(played)
        self.last = played.line(self.games)
        self.state = ("mining" if len(self.played) >= self.games
                      else "training" if self.assisted else "ready")
        return played

    def trained(self, record: dict[str, Any] | None, tree: str, note: str) -> None:
        """An assisted series' tree of the game just played is mined (``tree``: its
        policy.json; "" and ``record`` None when there was nothing to mine): the next
        game runs it."""
        if record is not None:
            self.rounds.append(record)
        if tree:
            self.tree, self.trees[tree] = tree, len(self.played)
        if self.state == "training":
            self.last = f"{self.last}; {note}" if note else self.last
            self.state = "ready"
        elif self.state == "mining":  # the last game's: the series is done
            report = Path(self.tree).parent / "report.md" if self.tree else None
            rounds = self.folder / "rounds.json"
            self.mined(report, f"{note}; rounds: {rounds}" if report else
                       f"nothing mined: {note}")

    def failed(self, reason: str) -> None:
        """The game could not be played: the player may start it again."""
        self.last = f"game {self.k} failed ({reason}); start it again"
        self.state = "ready"

    def mined(self, report: Path | None, note: str = "") -> None:
        self.report, self.state = report, "done"
        self.last = note or self.last

    def to_mine(self) -> list[Path]:
        """Every game's recording (``mine`` skips, and lists, a game without a click)."""
        return [p.recording for p in self.played]

    def status(self) -> dict[str, Any]:
        """What the page shows."""
        return {"player": self.player, "game": self.k, "games": self.games,
                "config": self.config(self.k), "state": self.state, "last": self.last,
                "report": str(self.report) if self.report else None,
                **({"place": self.place} if self.state == "queued" else {}),
                **({"assist": {"policy": self.policy(), "round": self.tree_round(),
                               "text": self.assist_text()},
                    "rounds": self.rounds} if self.assisted else {})}


def check(study: Study, speed: float) -> None:
    """The series' games, checked before any starts: a bad configuration or speed fails
    here, not after a game."""
    from swarm import policies
    from swarm.arena import load_game

    for config in set(study.configs):
        game = load_game(config)
        if study.assist:
            try:
                policies.parse_team(study.assist, [r.id for r in game.robots])
            except (ValueError, OSError) as exc:
                raise ValueError(f"--assist {study.assist}: {exc}") from None
    if study.assisted:  # the trees' policy spec travels on the bus
        try:
            policies.check_length(f"mined:{study.folder / f'round-{study.games}' / 'policy.json'}")
        except ValueError as exc:
            raise ValueError(f"--out {study.out}: {exc}") from None
    if speed <= 0:
        raise ValueError(f"--speed {speed}: expected a positive number")


def game_of(study: Study, k: int, speed: float, max_sim_time_s: float, session: str,
            **bus: Any) -> PlayOptions:
    """Game k of the series as ``play`` runs it: realtime, no policy (keeping the robots
    apart is the player's job; assisted, the player's tree: :meth:`Study.policy`), seed
    k, recorded to its place in the study; ``bus`` holds the game's bus fields of
    :class:`PlayOptions` (connect or listen, zenoh_config)."""
    from swarm_launch.launch import PlayOptions

    return PlayOptions(config=study.config(k), policy=study.policy(k), seed=k, mode="realtime",
                       speed=speed, max_sim_time_s=max_sim_time_s, session=session,
                       record=str(study.recording(k)), **bus)


def train(study: Study) -> tuple[dict[str, Any] | None, str, str]:
    """An assisted series after game k: the tree of round k mined from all the player's
    games so far into ``OUT/NAME/round-k/`` (as ``clickswarm learn`` mines a round), and
    ``OUT/NAME/rounds.json`` written with its record; (the record, the tree's
    policy.json, what to say), (None, "", why) when there was nothing to mine."""
    from miner.dagger import GameResult, describe, mine_round, write_rounds
    from miner.mine import load_game

    results = []
    for p in study.played:
        game, source = load_game(p.recording)
        results.append(GameResult(p.config, p.k, p.summary, game, source))
    last = study.played[-1]
    k, folder = last.k, study.folder / f"round-{last.k}"
    try:
        record = mine_round(k, last.policy, results[-1:], results, folder, study.folder,
                            last.wall_s, study.player)
    except ValueError as exc:
        return None, "", f"no tree mined ({exc})"
    record = {"round": record.pop("round"), "config": last.config, **record}
    write_rounds(study.folder, [*study.rounds, record])
    return record, str(folder / "policy.json"), f"round {k}: {describe(record)}"


def mine(study: Study) -> tuple[Path | None, str]:
    """Mine the player's games into ``OUT/NAME/``; (report, what to say). (An assisted
    series is mined after every game instead: :func:`train`.)"""
    from miner.mine import mine_files

    files = study.to_mine()
    try:
        mined = mine_files(files, study.out, by_operator=True)
    except ValueError as exc:
        return None, f"nothing mined: {exc}"
    ours = {m.operator: m for m in mined}[study.player]
    cv = ours.doc["metrics"]["cross_validation"]
    used = len(files) - len(ours.doc.get("skipped", []))
    return ours.out / "report.md", (f"mined {used} game(s) of {study.player}: "
                                    f"{ours.doc['training']['instances']} instances, "
                                    f"cross-validation {cv['correct_pct']:.1f} % correct")


class _Console:
    """The console of the whole series, served on a thread of its own."""

    def __init__(self, study: Study, options: BusOptions, port: int) -> None:
        from swarm_operator import web

        from swarm import bus
        from swarm.arena import load_game

        self.study = study
        self.lock = threading.Lock()
        self.started = threading.Event()
        self.stop = threading.Event()
        self.url = ""
        self.error: BaseException | None = None
        self.games = [load_game(study.config(k)) for k in range(1, study.games + 1)]
        self.console = web.Console(self.games[0], bus.Keys(SESSION), issued_by=study.player,
                                   corrections=study.assisted)
        self.console.show_study(study.status())
        self.console.on_start = self._on_start
        robots = sorted({r.id for g in self.games for r in g.robots})
        self.thread = threading.Thread(target=self._serve, daemon=True,
                                       args=(web.serve, options, port, robots))

    def _serve(self, serve: Any, options: Any, port: int, robots: list[str]) -> None:
        try:
            serve(options, self.console, port=port, stop=self.stop, robots=robots,
                  announce=lambda url: setattr(self, "url", url))
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            self.error = exc

    def _on_start(self) -> str:  # on the server's loop
        with self.lock:
            try:
                text = self.study.start()
            except ValueError as exc:
                return str(exc)
            self.console.show_study(self.study.status())
        self.started.set()
        return text

    def open(self, timeout_s: float = 30.0) -> str:
        self.thread.start()
        wait_for(lambda: self.url, timeout_s, "the console did not listen", 0.05, self._check)
        return self.url

    def _check(self) -> None:
        if self.error is not None:
            raise self.error
        if self.url and not self.thread.is_alive():
            raise RuntimeError("the console stopped")

    def wait_start(self) -> None:
        while not self.started.wait(0.2):
            self._check()
        self.started.clear()
        k = self.study.k
        self.console.post(lambda: self.console.new_game(self.games[k - 1]))

    def update(self, change: Any) -> Any:
        """Apply ``change(study)`` and show the page the new status."""
        with self.lock:
            result = change(self.study)
            status = self.study.status()
        self.console.post(lambda: self.console.show_study(status))
        return result

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the console once the pages have the last status: the server runs what is
        posted at the start of a round, before that round's broadcasts, so an action
        posted from a posted action runs once the round that sent the status is over."""
        sent = threading.Event()
        self.console.post(lambda: self.console.post(sent.set))
        sent.wait(timeout_s)
        self.stop.set()
        self.thread.join(5.0)


def main(study: Study, speed: float = 1.0, port: int = 8080, max_sim_time_s: float = 600.0,
         verbose: int = 0, connect: str | None = None, zenoh_config: str | None = None) -> int:
    """Run the series: one router (its own, or the one at ``connect``) and one console for
    all games; mine at the end. Every process opens its session with ``zenoh_config``."""
    from swarm import bus
    from swarm_launch.launch import Children

    check(study, speed)
    if not 0 < port < 65536:
        raise ValueError(f"--port {port}: expected 1-65535")
    options = bus.BusOptions(connect=(connect,) if connect else (), zenoh_config=zenoh_config,
                             session=SESSION)
    bus.make_config(options)  # a bad --connect or --zenoh-config
    if connect:
        bus.probe_session(options)  # a router that refuses the study: one line, now
    (study.out / study.player).mkdir(parents=True, exist_ok=True)
    children = Children()
    previous = signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    console = None
    try:
        endpoint = connect or _own_router(children, zenoh_config, verbose)
        console = _Console(study, replace(options, connect=(endpoint,)), port)
        url = console.open()
        print(f"clickswarm study: player {study.player}, {study.games} game(s) of "
              f"{','.join(study.configs)}: open {url}", flush=True)
        while len(study.played) < study.games:
            console.wait_start()
            _play_next(study, console, game_of(study, study.k, speed, max_sim_time_s, SESSION,
                                               connect=endpoint, zenoh_config=zenoh_config),
                       verbose)
            if study.assisted and study.state in ("training", "mining"):
                _train_and_say(study, console)
        if study.assisted:
            return _said_done(study)
        return _mine_and_say(study, console)
    finally:
        if console is not None:
            console.close()
        children.stop()
        signal.signal(signal.SIGTERM, previous)


def _own_router(children: Any, zenoh_config: str | None, verbose: int) -> str:
    """Start the study's router on a free loopback port; its endpoint."""
    from swarm.localhost import free_port, wait_port

    router_port = free_port()
    endpoint = f"tcp/127.0.0.1:{router_port}"
    children.start("router", "router", [
        *["-v"] * verbose, "router", "--listen", endpoint, "--session", SESSION,
        *(["--zenoh-config", zenoh_config] if zenoh_config else [])])
    wait_port(router_port)
    return endpoint


def _play_next(study: Study, console: _Console, game: PlayOptions, verbose: int) -> None:
    """Play the game the player started; the page and the output say how it ended."""
    from swarm_launch.launch import play

    start = time.monotonic()
    try:
        summary = play(game, verbose)
    except (RuntimeError, TimeoutError, ConnectionError) as exc:
        log.warning("game %d: %s", study.k, exc)
        console.update(lambda s, why=str(exc): s.failed(why))
        return
    clicks, wall_s = console.console.clicks, time.monotonic() - start
    played = console.update(lambda s: s.finish(clicks, summary, wall_s))
    print(f"{played.line(study.games)} -> {played.recording}"
          + (f" (policy {played.policy})" if study.assisted else ""), flush=True)


def _train_and_say(study: Study, console: _Console) -> None:
    """An assisted series: the tree of the game just played, for the next one."""
    record, tree, note = train(study)
    console.update(lambda s: s.trained(record, tree, note))
    print(note, flush=True)


def _said_done(study: Study) -> int:
    if study.report is None:
        print(study.last, flush=True)
        return 1
    print(f"rounds: {study.folder / 'rounds.json'}", flush=True)
    print(f"report: {study.report}", flush=True)
    return 0


def _mine_and_say(study: Study, console: _Console) -> int:
    report, note = mine(study)
    console.update(lambda s: s.mined(report, note))
    print(note, flush=True)
    if report is None:
        return 1
    print(f"report: {report}", flush=True)
    return 0


def _study_command(args: argparse.Namespace) -> int:
    study = Study(args.player, tuple(c.strip() for c in args.configs.split(",")), args.games,
                  args.out, assist=args.assist)
    try:
        return main(study, args.speed, args.port, args.max_sim_time, args.verbose,
                    args.connect, args.zenoh_config)
    except KeyboardInterrupt:
        print(f"clickswarm study: interrupted after {len(study.played)} game(s); their "
              f"recordings are in {study.out / study.player}", file=sys.stderr)
        return 130


def add_commands(sub: argparse._SubParsersAction) -> None:
    from swarm_launch.launch import add_join_arguments

    p = commandline.add_command(
        sub, "study", """
            a person's series of console games, recorded and mined

            Play a series of realtime games in the web console as PLAYER (one start button per
            game), record each to OUT/PLAYER/<config>-<k>.rrd, then mine them (mine
            --by-operator) into OUT/PLAYER/report.md. With --assist, after each game the
            player's tree is mined from all their games so far into OUT/PLAYER/round-k/ and
            the next game runs it, each click a correction of it; the rounds' figures go to
            OUT/PLAYER/rounds.json.""",
        examples=["clickswarm study --player alice --games 6 --out study",
                  "clickswarm mine study/*/*.rrd --by-operator --out study",
                  "clickswarm study --player alice --games 4 --assist --out study"],
        func=_study_command)
    p.add_argument("--player", required=True, metavar="NAME",
                   help="the player's name: in every Command's issued_by and the folder name")
    p.add_argument("--games", type=int, default=GAMES, metavar="N", help="number of games")
    p.add_argument("--configs", default="A,C,D", metavar="CONFIG[,CONFIG...]",
                   help="configurations, played in turn")
    p.add_argument("--speed", type=float, default=1.0, metavar="S",
                   help="sim seconds per wall second")
    p.add_argument("--out", type=Path, default=Path("study"), metavar="DIR",
                   help="study folder; the player's games go to OUT/PLAYER/")
    p.add_argument("--port", type=int, default=8080, help="console port")
    p.add_argument("--max-sim-time", type=float, default=600.0, metavar="S",
                   help="end a game at this sim time, s")
    add_assist_argument(p)
    add_join_arguments(p, "a router of its own")


def add_assist_argument(p: argparse.ArgumentParser) -> None:
    """``--assist [POLICY]``, study's and serve's."""
    p.add_argument("--assist", nargs="?", const="", default=None, metavar="POLICY",
                   help="the correction loop: from game 2 on the robots run the tree mined "
                   "from the player's games so far, and each click corrects it (a pause of "
                   "a robot it lets go, a release of one it holds); with POLICY (e.g. fixed, "
                   "mined:FILE) game 1 runs POLICY too; rounds in OUT/PLAYER/rounds.json")
