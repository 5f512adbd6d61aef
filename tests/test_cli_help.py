"""``clickswarm --help`` and every subcommand's: a description, an ``examples:`` section,
a help text for every flag with its default said once and in one form; ``--version``;
the subcommands listed under their headings, in order, each once; argparse's own
errors in one line. In process (``clickswarm.cli.build_parser``), but for one run of
``python -m clickswarm --help``."""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import re
import subprocess
import sys

import pytest

from clickswarm import cli
from swarm import commandline

# the order the issue asks for: play first, then recordings, the batch work, the
# processes and the bus tools
ORDER = ["play", "study", "serve",
         "record", "replay", "inspect", "export",
         "mine", "deploy", "experiment", "learn", "demo", "make-game",
         "router", "world", "agent", "tracker", "operator", "ros2-robot",
         "echo", "list", "cmd"]


def subcommands_of(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def every_subcommand() -> list[tuple[str, argparse.ArgumentParser]]:
    """Each subcommand's parser, with the words that name it (``tracker calibrate``)."""
    found = []

    def walk(parser: argparse.ArgumentParser, words: str) -> None:
        for name, sub in subcommands_of(parser).items():
            found.append((f"{words} {name}".strip(), sub))
            walk(sub, f"{words} {name}")

    walk(cli.build_parser(), "")
    return found


SUBCOMMANDS = every_subcommand()


def params() -> list:
    return [pytest.param(parser, id=words) for words, parser in SUBCOMMANDS]


@pytest.mark.parametrize("parser", params())
def test_every_subcommand_has_a_description_and_examples(parser):
    assert parser.description and parser.description.strip()
    help = parser.format_help()
    assert "\nexamples:\n" in help, help
    examples = help.split("\nexamples:\n", 1)[1].splitlines()
    assert 1 <= len(examples) <= 3 and all(e.startswith("  ") and e.strip() for e in examples)
    assert any(e.strip().startswith(f"clickswarm {parser.prog.split()[1]}") for e in examples)


@pytest.mark.parametrize("parser", params())
def test_every_flag_has_a_help_and_says_its_default_once(parser):
    formatter = parser._get_formatter()
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction) or action.help is argparse.SUPPRESS:
            continue
        name = "/".join(action.option_strings) or action.metavar or action.dest
        assert action.help and action.help.strip(), f"{parser.prog} {name}: no help"
        assert not re.search(r"\(default [^:]", action.help), \
            f"{parser.prog} {name}: a default by hand ({action.help!r}); the formatter says it"
        said = formatter._get_help_string(action)
        if commandline.default_text(action) is not None:
            assert "default" in said, f"{parser.prog} {name}: {said!r} hides its default"


def test_a_default_is_said_from_the_parser_or_the_options_dataclass():
    play = cli.build_parser("play")
    sub = subcommands_of(play)["play"]
    help = " ".join(sub.format_help().split())
    assert "--lookahead TICKS lockstep: step robots" in help
    assert "(default: 10)" in help and "(default: 0.1)" in help  # PlayOptions' own
    experiment = " ".join(subcommands_of(cli.build_parser())["experiment"].format_help().split())
    assert "(default: --record)" in experiment and "(default: 15)" in experiment


def test_version_is_the_installed_distributions(capsys):
    with pytest.raises(SystemExit) as done:
        cli.main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out == f"clickswarm {importlib.metadata.version('clickswarm')}\n"


def listed(help: str) -> list[tuple[str, list[str]]]:
    """The headings of the top-level help's commands section, each with its subcommands."""
    section = help.split("\ncommands:\n", 1)[1].split("\n\n", 1)[1]
    groups: list[tuple[str, list[str]]] = []
    for line in section.splitlines():
        heading = re.fullmatch(r"  (\S.*):", line)
        command = re.match(r"    ([a-z0-9-]+)(\s|$)", line)
        if heading:
            groups.append((heading.group(1), []))
        elif command:
            groups[-1][1].append(command.group(1))
        elif line and not line.startswith("      "):  # a summary's next line is deeper
            break
    return groups


def test_the_top_level_help_lists_every_subcommand_once_under_its_heading():
    help = cli.build_parser().format_help()
    groups = listed(help)
    assert [heading for heading, _ in groups] == [heading for heading, _ in cli.GROUPS]
    assert [name for _, names in groups for name in names] == ORDER
    assert sorted(ORDER) == sorted(subcommands_of(cli.build_parser()))
    assert commandline.UNGROUPED not in help


def test_python_m_clickswarm_help_is_the_same_listing():
    done = subprocess.run([sys.executable, "-m", "clickswarm", "--help"], capture_output=True,
                          text=True, timeout=60, env={**os.environ, "COLUMNS": "100"})
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: clickswarm [-h] [--version] [-v] [-q] COMMAND ...")
    assert [name for _, names in listed(done.stdout) for name in names] == ORDER


@pytest.mark.parametrize("argv, says", [
    (["play", "--mode", "fast"], "clickswarm play: error: argument --mode: invalid choice: "
                                 "'fast' (choose from 'lockstep', 'realtime')"),
    (["play", "--robots", "three"], "clickswarm play: error: argument --robots: invalid int "
                                    "value: 'three'"),
    (["mine", "x.rrd"], "clickswarm mine: error: the following arguments are required: --out"),
    (["no-such-command"], "clickswarm: error: argument COMMAND: invalid choice: "
                          "'no-such-command'"),
])
def test_a_usage_error_is_one_line_exit_2(capsys, argv, says):
    with pytest.raises(SystemExit) as done:
        cli.main(argv)
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith(says), err
