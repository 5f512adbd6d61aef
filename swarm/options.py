"""Options declared once: a process's options are a frozen dataclass, and its flags,
their defaults and help, the parsed arguments and a launcher's argv for it all come
from that dataclass's fields.

A field carries an :class:`Opt` (``field(metadata=...)``, made by :func:`opt`): its
help and, where the flag is not ``--<field name>``, the flag. The flags of the game
that several processes take (``--config``, ``--robots``, ``--seed``, ``--mode``,
``--dt``, ``--max-sim-time``, ``--speed``, ``--lookahead``) are declared here, once,
and each process's dataclass names them. :func:`add_arguments` adds a dataclass's
flags to a parser (the type from the annotation, the default from the field, which
:class:`swarm.commandline.HelpFormatter` says in the help), :func:`from_args` builds
the dataclass from parsed arguments by field name, and :func:`argv_of` writes it back
as the flags a child process takes.
"""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from dataclasses import dataclass, field
from typing import Any, TypeVar

from swarm import commandline
from swarm.lockstep import LOOKAHEAD_TICKS

T = TypeVar("T")


@dataclass(frozen=True)
class Opt:
    """How a dataclass field is a flag."""

    help: str
    flag: str | None = None  # default: --<field name with - for _>
    aliases: tuple[str, ...] = ()  # older names of the flag, still taken
    metavar: str | None = None
    choices: tuple[str, ...] | None = None


def opt(default: Any, help: str, **how: Any) -> Any:
    """A dataclass field that is a flag: ``seed: int = opt(0, "seed for ...")``;
    ``default`` ``REQUIRED``: a flag the command line must give."""
    if default is REQUIRED:
        return field(metadata={"opt": Opt(help, **how)})
    return field(default=default, metadata={"opt": Opt(help, **how)})


REQUIRED = dataclasses.MISSING


# the game's flags that several processes take: (default, help, how)
Spec = tuple[Any, str, dict[str, Any]]
CONFIG: Spec = ("A", "game configuration: A, C, D, intersect, close, or a TOML file", {})
ROBOTS: Spec = (None, "number of robots (default: the configuration's)", {"metavar": "N"})
SEED: Spec = (0, "seed of the game's start-pose noise (the same seed, the same game)", {})
MODE: Spec = ("lockstep", "lockstep (reproducible, as fast as it goes) or realtime (wall time)",
        {"choices": ("lockstep", "realtime")})
DT: Spec = (0.1, "tick length, sim s", {"flag": "--dt", "metavar": "S"})
MAX_SIM_TIME: Spec = (600.0, "end the game at this sim time, s", {"flag": "--max-sim-time",
                                                            "metavar": "S"})
SPEED: Spec = (1.0, "realtime: sim seconds per wall second (0 < S <= 100)", {"metavar": "S"})
LOOKAHEAD: Spec = (LOOKAHEAD_TICKS, "lockstep: step robots that cannot meet up to this many ticks "
             "at once (1: one tick at a time; the game is the same)", {"metavar": "TICKS"})


def shared(spec: Spec, **over: Any) -> Any:
    """A field for one of the game's shared flags (``CONFIG``...)."""
    default, help, how = spec
    return opt(over.pop("default", default), over.pop("help", help), **{**how, **over})


def check_speed(speed: float) -> None:
    if not 0.0 < speed <= 100.0:
        raise ValueError(f"--speed {speed}: expected 0 < speed <= 100")


def _kind(hint: Any) -> Any:
    """``int | None`` -> int; ``tuple[str, ...]`` -> tuple."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        hint = next(a for a in typing.get_args(hint) if a is not type(None))
    return typing.get_origin(hint) or hint


def flag_of(f: dataclasses.Field[Any]) -> str:
    o: Opt = f.metadata["opt"]
    return o.flag or "--" + f.name.replace("_", "-")


def _option_fields(cls: type) -> list[tuple[dataclasses.Field[Any], Any]]:
    hints = typing.get_type_hints(cls)
    return [(f, _kind(hints[f.name])) for f in dataclasses.fields(cls) if "opt" in f.metadata]


def add_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type,
                  defaults: bool = True, skip: tuple[str, ...] = ()) -> None:
    """``cls``'s flags. Without ``defaults`` a flag not given is not in the parsed
    arguments (the parser's ``argument_default=SUPPRESS``): a team file's value stands;
    its help still says the field's default."""
    for f, kind in _option_fields(cls):
        if f.name in skip:
            continue
        o: Opt = f.metadata["opt"]
        kwargs: dict[str, Any] = {"dest": f.name, "help": o.help}
        if kind is bool:
            kwargs["action"] = "store_true"
        elif kind is tuple:
            kwargs.update(action="append", metavar=o.metavar)
        else:
            kwargs.update(type=kind, metavar=o.metavar, choices=o.choices)
        if f.default is REQUIRED:
            kwargs["required"] = True
        elif defaults:
            kwargs["default"] = list(f.default) if kind is tuple else f.default
        action = parser.add_argument(flag_of(f), *o.aliases, **kwargs)
        if not defaults and f.default is not REQUIRED:
            commandline.show_default(action, f.default)


def from_args(cls: type[T], args: argparse.Namespace, **extra: Any) -> T:
    """``cls`` from the parsed arguments of its flags, by field name, and ``extra``."""
    given = {}
    for f, kind in _option_fields(cls):
        if hasattr(args, f.name):
            value = getattr(args, f.name)
            given[f.name] = tuple(value) if kind is tuple and value is not None else value
    return cls(**{**given, **extra})


def derive(cls: type[T], source: Any, **extra: Any) -> T:
    """``cls`` with the fields it shares with ``source`` (another dataclass), and
    ``extra``: a child's options made from its launcher's."""
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    mine = {f.name: getattr(source, f.name) for f in dataclasses.fields(source)
            if f.name in names}
    return cls(**{**mine, **extra})


def argv_of(options: Any) -> list[str]:
    """The flags that give ``options`` (a dataclass of :func:`opt` fields) to its
    process: each field that differs from its default."""
    argv: list[str] = []
    for f, kind in _option_fields(type(options)):
        value = getattr(options, f.name)
        if value == f.default or value is None:
            continue
        if kind is bool:
            argv.append(flag_of(f))
        elif kind is tuple:
            argv += [a for v in value for a in (flag_of(f), str(v))]
        else:
            argv += [flag_of(f), str(value)]
    return argv
