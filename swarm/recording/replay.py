"""``clickswarm inspect`` and ``replay``: a finished recording, summed up or in the viewer.

``inspect`` reads the bus messages back through :mod:`swarm.recording.reader` (the lossless layer,
as the miner does) and prints what the game was: robots, sim duration, messages per
key, commands, pauses, collisions, events. ``replay`` opens rerun's viewer on the file
(``--web``: rerun's web viewer, served on loopback, for a host without a screen).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from swarm import commandline
from swarm import messages as m


def summary(path: str) -> str:
    """A text summary of a recording, read back through :mod:`swarm.recording.reader`."""
    from swarm.recording import reader

    tally = _Tally()
    for key, msg in reader.read_messages(path):
        tally.add(key, msg)
    duration = tally.last if tally.first is not None else 0.0  # world time starts at 0
    lines = [f"recording {path}",
             f"robots: {len(tally.robots)} ({', '.join(sorted(tally.robots)) or '-'})",
             f"sim duration: {duration:.2f} s over {tally.ticks} ticks"]
    lines += _counts("messages", tally.by_key)
    lines += _counts("commands", tally.commands)
    lines += _counts("pauses", tally.pauses)
    lines.append(f"collisions: {len(tally.collisions)}")
    lines += [f"  {c}" for c in tally.collisions]
    lines.append("events: " + (", ".join(f"{k} {n}" for k, n in sorted(tally.events.items()))
                               or "-"))
    return "\n".join(lines)


@dataclass
class _Tally:
    """What :func:`summary` counts, message by message."""

    by_key: Counter[str] = field(default_factory=Counter)
    robots: set[str] = field(default_factory=set)
    commands: Counter[str] = field(default_factory=Counter)
    pauses: Counter[str] = field(default_factory=Counter)  # "<robot> by <who>"
    collisions: list[str] = field(default_factory=list)
    events: Counter[str] = field(default_factory=Counter)
    modes: dict[str, str] = field(default_factory=dict)  # each robot's latest
    ticks: int = 0
    first: float | None = None  # sim time of the first tick
    last: float = 0.0

    def add(self, key: str, msg: m.Message) -> None:
        parts = key.split("/")
        self.by_key[_key_pattern(parts)] += 1
        if isinstance(msg, m.Tick):
            self.ticks += 1
            self.first = msg.t_s if self.first is None else self.first
            self.last = max(self.last, msg.t_s)
        elif isinstance(msg, m.Pose | m.RobotState | m.Path):
            self.robots.add(msg.robot)
            if isinstance(msg, m.RobotState):
                if msg.mode == "paused" and self.modes.get(msg.robot) != "paused":
                    self.pauses[f"{msg.robot} by {msg.paused_by or '?'}"] += 1
                self.modes[msg.robot] = msg.mode
        elif isinstance(msg, m.Command):
            self.commands[msg.robot or (parts[1] if parts[0] == "robot" else "fleet")] += 1
        elif isinstance(msg, m.Event):
            self.events[msg.kind] += 1
            if msg.kind == "collision":
                self.collisions.append(f"t={msg.t_s:.2f}s {'-'.join(msg.robots)}")


def _key_pattern(parts: list[str]) -> str:
    """A key with its robot or operator id (and a bid's robot) as ``*``."""
    return "/".join("*" if i == 1 and parts[0] in ("robot", "operator") or
                    (i == 2 and parts[:2] == ["auction", "bid"]) else p
                    for i, p in enumerate(parts))


def _counts(title: str, counts: Counter[str]) -> list[str]:
    """``title: total``, then a line per name, in name order."""
    return [f"{title}: {sum(counts.values())}", *(f"  {k}: {n}" for k, n in sorted(counts.items()))]


def _inspect(args: argparse.Namespace) -> int:
    print(summary(args.file))
    return 0


def _replay(args: argparse.Namespace) -> int:
    from swarm import webviewer
    from swarm.localhost import free_port
    from swarm.recording.journal import journal_of
    from swarm.recording.recorder import finish

    if journal_of(args.file).is_file():  # the recorder was stopped before it finished
        print(f"clickswarm replay: {args.file} was not finished; building it from its "
              f"journal", file=sys.stderr, flush=True)
        finish(Path(args.file))
    if not Path(args.file).is_file():
        raise ValueError(f"recording {args.file}: no such file")
    if args.web:  # rerun's web viewer on the recording until Ctrl-C; the page's URL printed
        if args.dry_run:
            print(" ".join(webviewer.command(free_port(), free_port(), [args.file])))
            return 0
        with webviewer.serve([args.file]) as viewer:
            print(viewer.url, flush=True)
            webviewer.hold(viewer)
        return 0
    cmd = [*webviewer.rerun_command(), args.file]
    if args.dry_run:
        print(" ".join(cmd))
        return 0
    return subprocess.call(cmd)


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "inspect", """
            summarize a recording

            Read a recording's bus messages back (as the miner does) and print what the game
            was: robots, sim duration, messages per key, commands, pauses, collisions, events.""",
        examples=["clickswarm inspect game.rrd"], func=_inspect)
    p.add_argument("file", metavar="FILE.rrd", help="a recording (clickswarm record / play "
                   "--record)")

    p = commandline.add_command(
        sub, "replay", """
            open the rerun viewer on a recording

            Open rerun's viewer on a recording; with --web, serve rerun's web viewer on
            127.0.0.1 instead, for a host without a screen.""",
        examples=["clickswarm replay game.rrd", "clickswarm replay game.rrd --web"],
        func=_replay)
    p.add_argument("file", metavar="FILE.rrd", help="a recording (clickswarm record / play "
                   "--record)")
    p.add_argument("--web", action="store_true",
                   help="serve rerun's web viewer on 127.0.0.1 instead (for a host without a "
                   "screen): print its URL, serve until Ctrl-C")
    p.add_argument("--dry-run", action="store_true", help="print the viewer command, do not run it")
