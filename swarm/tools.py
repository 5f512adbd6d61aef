"""``clickswarm echo`` and ``clickswarm list``: debugging a team on the bus."""

from __future__ import annotations

import argparse


def add_commands(sub: argparse._SubParsersAction) -> None:
    pass
