"""A command line of subcommands, each a module's: the runner under ``clickswarm`` and
under each process ``play`` starts.

A command module has ``add_commands(subparsers)``, which adds its subcommands with
``set_defaults(func=...)``; ``func(args) -> int`` is the exit status. Errors a user can fix
(bad file, bad flag, no router) end in one line on stderr and exit status 2, never a
traceback. ``-v``/``-q`` set the log level, before the subcommand or after it; log lines
read ``clickswarm COMMAND: ...``.

Every process writes the stack of each of its threads to stderr on SIGUSR1
(``kill -USR1 PID``): what a process that seems stuck is doing, without stopping it.
"""

from __future__ import annotations

import argparse
import faulthandler
import importlib
import logging
import re
import signal
import sys
from collections.abc import Mapping, Sequence
from typing import Any


class UserError(Exception):
    """An error the user can fix; printed as one line, exit status 2."""


def _add_verbosity(parser: argparse.ArgumentParser, default: Any) -> None:
    """``-v``/``-q``, before the subcommand and after it alike (counted together)."""
    parser.add_argument("-v", "--verbose", action="count", default=default,
                        help="more log output (play: -v each process's own lines too; -vv debug)")
    parser.add_argument("-q", "--quiet", action="count", default=default,
                        help="less log output: warnings and errors only")


def build_parser(modules: Sequence[str]) -> argparse.ArgumentParser:
    """The parser of the subcommands of ``modules``."""
    parser = argparse.ArgumentParser(
        prog="clickswarm",
        description="Teach a robot team collision avoidance from a human's clicks.")
    _add_verbosity(parser, 0)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in modules:
        importlib.import_module(name).add_commands(sub)
    for subparser in sub.choices.values():
        # a subcommand's own -v/-q count on from the top level's (argparse copies its
        # namespace over the top level's: SUPPRESS keeps an unused one from resetting it)
        _add_verbosity(subparser, argparse.SUPPRESS)
    return parser


def parser_for(command: str | None, modules: Sequence[str],
               alone: Mapping[str, str]) -> argparse.ArgumentParser:
    """The parser of ``command`` alone when ``alone`` has it, else of every module's."""
    return build_parser([alone[command]] if command in alone else modules)


def _command(argv: list[str]) -> str | None:
    """The subcommand word of ``argv`` (the first argument that is not -v/-q)."""
    for arg in argv:
        if not re.fullmatch(r"-[vq]+|--verbose|--quiet", arg):
            return arg
    return None


class _Lines(logging.Formatter):
    """``clickswarm world: waiting for r1 r2 r3``, as the command's own lines read;
    warnings say so, and debug lines name their module."""

    def __init__(self, command: str) -> None:
        super().__init__()
        self.command = command

    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        if record.levelno == logging.INFO:
            return f"clickswarm {self.command}: {text}"
        if record.levelno < logging.INFO:
            return f"clickswarm {self.command}: debug: {record.name}: {text}"
        return f"clickswarm {self.command}: {record.levelname.lower()}: {text}"


def log_level(args: argparse.Namespace) -> int:
    """INFO by default (each process says it is up and what it did), WARNING with -q,
    DEBUG with -vv."""
    louder = args.verbose - args.quiet
    return logging.WARNING if louder < 0 else logging.INFO if louder < 2 else logging.DEBUG


def main(argv: list[str], modules: Sequence[str], alone: Mapping[str, str]) -> int:
    """Run the subcommand ``argv`` names: ``alone[command]``'s module only, when ``alone``
    has the command, else every module of ``modules``; the exit status."""
    args = parser_for(_command(argv), modules, alone).parse_args(argv)
    handler = logging.StreamHandler()
    handler.setFormatter(_Lines(args.command))
    logging.basicConfig(level=log_level(args), handlers=[handler])
    try:
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    except ValueError:  # stderr is no file (a test's capture, in process): no stacks then
        pass
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (UserError, ValueError, OSError, ConnectionError) as exc:
        print(f"clickswarm {args.command}: error: {exc}", file=sys.stderr)
        return 2
