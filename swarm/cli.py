"""The ``clickswarm`` command: one entry point, one subcommand per process or job.

Each module in ``COMMAND_MODULES`` has ``add_commands(subparsers)``, which adds
its subcommands with ``set_defaults(func=...)``; ``func(args) -> int`` is the
exit status. Errors a user can fix (bad file, bad flag, no router) end in one
line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

COMMAND_MODULES = [
    "swarm.router",
    "swarm.world",
    "swarm.agent",
    "swarm.ros2_robot",
    "swarm.launch",
    "swarm.tools",
    "swarm_operator.cli",
    "swarm_operator.study",
    "swarm.recorder",
    "swarm.bag",
    "miner.cli",
    "deploy.cli",
    "deploy.experiment",
    "deploy.demo",
    "tracker.node",
]


class UserError(Exception):
    """An error the user can fix; printed as one line, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="clickswarm",
        description="Teach a robot team collision avoidance from a human's clicks.")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(name)s: %(levelname)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (UserError, ValueError, OSError, ConnectionError) as exc:
        print(f"clickswarm {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
