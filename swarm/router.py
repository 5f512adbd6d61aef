"""``clickswarm router``: a zenoh router (a Python zenoh session in router mode).

Every other process connects to it as a client. Multicast scouting is off; it
listens on ``tcp/127.0.0.1:7447`` unless told otherwise (``--listen
tcp/0.0.0.0:7447`` to serve other hosts). It runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import logging
import threading

from swarm import bus, commandline

log = logging.getLogger(__name__)


def main(options: bus.BusOptions, stop: threading.Event | None = None) -> int:
    stop = bus.stop_on_signals(stop)
    with bus.open_session(options, mode="router") as session:
        keys = bus.Keys(options.session)
        token = session.liveliness().declare_token(keys.alive("router", "router"))
        log.info("router %s listening on %s", session.zid(),
                 ", ".join(options.listen) or bus.DEFAULT_ENDPOINT)
        stop.wait()
        token.undeclare()
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "router", f"""
            run a zenoh router for the team

            A zenoh router (multicast scouting off) that the other processes of a game connect
            to as clients; it listens on {bus.DEFAULT_ENDPOINT} unless --listen says otherwise
            (tcp/0.0.0.0:7447 serves other hosts) and runs until Ctrl-C or SIGTERM. clickswarm
            play needs none (its world is the game's router).""",
        examples=["clickswarm router", "clickswarm router --listen tcp/0.0.0.0:7447"],
        func=lambda args: main(bus.BusOptions.from_args(args)))
    bus.add_bus_arguments(p)
