"""A command line of subcommands, each a module's: the runner under ``clickswarm`` and
under each process ``play`` starts.

A command module has ``add_commands(subparsers)``, which adds each of its subcommands with
:func:`add_command`: a one-line summary, a description, examples and ``func(args) -> int``,
the exit status. One help formatter (:class:`HelpFormatter`) writes every parser's help:
each flag's default said once, at the end of its help; ``examples:`` at the end of a
subcommand's; ``clickswarm --help``'s subcommands under the headings the command gives.
Errors a user can fix (bad file, bad flag, no router) end in one line on stderr and exit
status 2, never a traceback; argparse's own (an unknown flag, a missing argument) too.
``-v``/``-q`` set the log level, before the subcommand or after it; log lines read
``clickswarm COMMAND: ...``.

Every process writes the stack of each of its threads to stderr on SIGUSR1
(``kill -USR1 PID``): what a process that seems stuck is doing, without stopping it.
"""

from __future__ import annotations

import argparse
import faulthandler
import importlib
import importlib.metadata
import inspect
import itertools
import logging
import re
import signal
import sys
import textwrap
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from typing import Any, NoReturn

# the subcommands as ``clickswarm --help`` lists them: (heading, subcommand names)
Groups = Sequence[tuple[str, Sequence[str]]]
UNGROUPED = "other commands"
# the attribute of a flag whose parser has no default for it (``play``'s: PlayOptions has
# them), the default its help says
SHOWN_DEFAULT = "shown_default"


class UserError(Exception):
    """An error the user can fix; printed as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """A parser whose usage errors are one line, as every other error of a command is."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}; see {self.prog} --help\n")


class HelpFormatter(argparse.HelpFormatter):
    """The help of every parser: a flag's default at the end of its help, unless the help
    already says it; text wrapped, but lines that start with a space (examples) as
    written; with ``groups``, the subcommands under their headings, in that order (those
    of no group last, under "other commands")."""

    def __init__(self, prog: str, groups: Groups = (), **kwargs: Any) -> None:
        super().__init__(prog, **kwargs)
        self.groups = groups

    def _get_help_string(self, action: argparse.Action) -> str:
        help = action.help or ""
        if isinstance(action, argparse.BooleanOptionalAction):  # argparse's own, True/False
            help = help.removesuffix(" (default: %(default)s)")
        default = default_text(action)
        if default is not None and not re.search(r"\bdefault\b", help):
            help += f" (default: {default})".replace("%", "%%")
        return help

    def _split_lines(self, text: str, width: int) -> list[str]:
        # not at hyphens: --no-record, set-policy stay whole
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        lines = []
        for as_written, run in itertools.groupby(
                text.splitlines(), lambda line: line.startswith(" ") or not line.strip()):
            if as_written:
                lines += [indent + line if line.strip() else "" for line in run]
            else:
                lines.append(textwrap.fill(" ".join(" ".join(run).split()), width,
                                           initial_indent=indent, subsequent_indent=indent,
                                           break_on_hyphens=False))
        return "\n".join(lines)

    def _format_action(self, action: argparse.Action) -> str:
        if not self.groups or not isinstance(action, argparse._SubParsersAction):
            return super()._format_action(action)
        listed = {a.dest: a for a in action._get_subactions()}
        grouped = {name for _, names in self.groups for name in names}
        others = [name for name in listed if name not in grouped]
        parts = []
        for heading, names in [*self.groups, (UNGROUPED, others)]:
            present = [listed[name] for name in names if name in listed]
            if present:
                parts.append(f"{' ' * self._current_indent}{heading}:\n")
                self._indent()
                for subcommand in present:
                    parts.append(super()._format_action(subcommand))
                self._dedent()
        return "".join(parts)


def default_text(action: argparse.Action) -> str | None:
    """What a flag's help says its default is; None for a flag without one worth saying
    (none, off, empty, a switch's)."""
    default = getattr(action, SHOWN_DEFAULT, action.default)
    if isinstance(action, argparse.BooleanOptionalAction):
        return action.option_strings[0 if default else 1] if default is not None else None
    if action.nargs == 0 or (not action.option_strings and action.nargs not in ("?", "*")):
        return None
    if default is None or default is False or default is argparse.SUPPRESS \
            or default in ("", (), []):
        return None
    if isinstance(default, float):
        return f"{default:g}"
    if isinstance(default, list | tuple):
        return ",".join(map(str, default))
    return str(default)


def show_default(action: argparse.Action, default: Any) -> None:
    """Let ``action``'s help say ``default``, which its parser does not hold (``play``'s
    flags: a flag not given is not in the parsed arguments, so a team file's key stands)."""
    setattr(action, SHOWN_DEFAULT, default)


def add_command(sub: argparse._SubParsersAction, name: str, text: str, *,
                examples: Sequence[str], func: Callable[[argparse.Namespace], int | None],
                **parser_args: Any) -> argparse.ArgumentParser:
    """Subcommand ``name``, told as a docstring is (indented alike): ``text``'s first
    paragraph its line in ``clickswarm --help``, the rest the top of its own help;
    ``examples`` (a command line each) its end; ``func(args)`` runs it and returns the
    exit status."""
    summary, _, description = inspect.cleandoc(text).partition("\n\n")
    if not description:
        raise ValueError(f"command {name}: its text has no paragraph after the summary")
    parser: argparse.ArgumentParser = sub.add_parser(
        name, help=" ".join(summary.split()), description=description,
        epilog="examples:\n" + "\n".join(f"  {line}" for line in examples),
        formatter_class=HelpFormatter, **parser_args)
    parser.set_defaults(func=func)
    return parser


def version() -> str:
    """The installed distribution's version."""
    try:
        return importlib.metadata.version("clickswarm")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed: pip install -e .)"


class _Version(argparse.Action):
    """``--version``: the version looked up when asked for, not at every process's start
    (a game starts a hundred of them)."""

    def __init__(self, option_strings: Sequence[str], dest: str, help: str | None = None
                 ) -> None:
        super().__init__(option_strings, argparse.SUPPRESS, nargs=0, help=help,
                         default=argparse.SUPPRESS)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        print(f"{parser.prog} {version()}")
        parser.exit(0)


def _add_verbosity(parser: argparse.ArgumentParser, default: Any) -> None:
    """``-v``/``-q``, before the subcommand and after it alike (counted together)."""
    parser.add_argument("-v", "--verbose", action="count", default=default,
                        help="more log output (play: -v each process's own lines too; -vv debug)")
    parser.add_argument("-q", "--quiet", action="count", default=default,
                        help="less log output: warnings and errors only")


def build_parser(modules: Sequence[str], groups: Groups = ()) -> argparse.ArgumentParser:
    """The parser of the subcommands of ``modules``, its help listing them under the
    headings of ``groups``."""
    parser = Parser(
        prog="clickswarm", formatter_class=partial(HelpFormatter, groups=groups),
        description="Teach a robot team collision avoidance from a human's clicks.")
    parser.add_argument("--version", action=_Version,
                        help="print the installed clickswarm's version and exit")
    _add_verbosity(parser, 0)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                title="commands",
                                description="clickswarm COMMAND --help: what it does, its "
                                "flags and examples")
    for name in modules:
        importlib.import_module(name).add_commands(sub)
    for subparser in sub.choices.values():
        # a subcommand's own -v/-q count on from the top level's (argparse copies its
        # namespace over the top level's: SUPPRESS keeps an unused one from resetting it)
        _add_verbosity(subparser, argparse.SUPPRESS)
    return parser


def parser_for(command: str | None, modules: Sequence[str], alone: Mapping[str, str],
               groups: Groups = ()) -> argparse.ArgumentParser:
    """The parser of ``command`` alone when ``alone`` has it, else of every module's."""
    chosen = [alone[command]] if command is not None and command in alone else modules
    return build_parser(chosen, groups)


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


def main(argv: list[str], modules: Sequence[str], alone: Mapping[str, str],
         groups: Groups = ()) -> int:
    """Run the subcommand ``argv`` names: ``alone[command]``'s module only, when ``alone``
    has the command, else every module of ``modules``; the exit status."""
    args = parser_for(_command(argv), modules, alone, groups).parse_args(argv)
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
