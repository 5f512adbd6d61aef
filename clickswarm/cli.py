"""The ``clickswarm`` command: one entry point, one subcommand per process or job, from
every room of the house (the team runtime, the launcher, the operators, the tracker, the
miner, deploy). :mod:`swarm.commandline` runs them.

A process imports what it uses: for a subcommand named in ``COMMANDS`` only its module is
loaded (an agent has no reason to map OpenCV); any other command line (``--help``, a
command not in the table) loads every module of ``COMMAND_MODULES``.
"""

from __future__ import annotations

import argparse
import sys

from swarm import commandline
from swarm_launch import CHILDREN

COMMAND_MODULES = [
    "swarm.router",
    "swarm.world",
    "swarm.agent",
    "swarm.ros2_robot",
    "swarm_launch.launch",
    "swarm.bus_tools",
    "swarm.command",
    "swarm.makegame",
    "swarm_operator.cli",
    "swarm_launch.study",
    "swarm_launch.serve",
    "swarm.recording.recorder",
    "swarm.recording.replay",
    "swarm.mcap_export",
    "miner.cli",
    "deploy.cli",
    "deploy.experiment",
    "deploy.demo",
    "deploy.learn",
    "tracker.node",
]


# the subcommands as ``clickswarm --help`` lists them, under these headings (what each
# does comes from its parser; one missing here is listed under "other commands")
GROUPS = (
    ("play", ("play", "study", "serve")),
    ("recordings", ("record", "replay", "inspect", "export")),
    ("policies: mine, deploy, compare", ("mine", "deploy", "experiment", "learn", "demo",
                                         "make-game")),
    ("the processes of a game (play starts them)", ("router", "world", "agent", "tracker",
                                                    "operator", "ros2-robot")),
    ("the bus of a running game", ("echo", "list", "cmd")),
)


# the subcommands loaded alone: the processes a game starts many of, and these
COMMANDS = {
    **CHILDREN,
    "play": "swarm_launch.launch",
    "cmd": "swarm.command",
    "study": "swarm_launch.study",
    "serve": "swarm_launch.serve",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of every subcommand, or only of ``command`` when ``COMMANDS`` has it."""
    return commandline.parser_for(command, COMMAND_MODULES, COMMANDS, GROUPS)


def main(argv: list[str] | None = None) -> int:
    return commandline.main(sys.argv[1:] if argv is None else argv, COMMAND_MODULES, COMMANDS,
                            GROUPS)


if __name__ == "__main__":
    sys.exit(main())
