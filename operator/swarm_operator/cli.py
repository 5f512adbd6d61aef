"""``clickswarm operator``: the web console, or a scripted player with ``--scripted``."""

from __future__ import annotations

import argparse

from swarm import bus, commandline
from swarm.arena import load_game
from swarm_operator.personas import PERSONAS


def add_commands(sub: argparse._SubParsersAction) -> None:
    personas = "; ".join(f"scripted:{p.name}: {p.description}" for p in PERSONAS.values())
    p = commandline.add_command(
        sub, "operator", f"""
            the web console a person plays in, or a scripted player

            Serve the web console (without --scripted) or play a scripted operator.
            Personas: {personas}.""",
        examples=["clickswarm operator --config A --port 8080",
                  "clickswarm operator --scripted ranger --config A"],
        func=run)
    p.add_argument("--host", default="127.0.0.1",
                   help="address the console listens on (127.0.0.1: this host only)")
    p.add_argument("--port", type=int, default=8080, help="console port")
    p.add_argument("--config", default="A",
                   help="game configuration (A, C, D, intersect, close or a .toml file)")
    p.add_argument("--robots", type=int, metavar="N",
                   help="number of robots (default: the configuration's), as for the world")
    p.add_argument("--mined", metavar="FILE",
                   help="policy file the 'm' key switches robots to (mined:FILE)")
    p.add_argument("--scripted", metavar="PERSONA",
                   choices=[*PERSONAS, *(f"scripted:{n}" for n in PERSONAS)],
                   help="play a persona instead of serving the console: "
                        + ", ".join(f"scripted:{n}" for n in PERSONAS))
    p.add_argument("--id", dest="ident", metavar="ID",
                   help="scripted operator id on the bus (default: scripted-NAME); the world "
                        "waits for it with --wait-for operator:ID")
    p.add_argument("--seed", type=int, default=0, help="seed of the persona's perception noise")
    bus.add_bus_arguments(p)


def run(args: argparse.Namespace) -> int:
    options = bus.BusOptions.from_args(args)
    if args.scripted:
        from swarm_operator import scripted

        game = load_game(args.config, args.robots)
        return scripted.main(options, args.scripted, seed=args.seed, ident=args.ident,
                             robots=[r.id for r in game.robots])
    if not 0 < args.port < 65536:
        raise ValueError(f"--port {args.port}: expected 1-65535")
    if args.mined:  # the file, as a spec the console's Command.policy can carry (m key)
        from swarm import policies

        policies.make(f"mined:{args.mined}")
    from swarm_operator import web

    return web.main(options, host=args.host, port=args.port, config=args.config,
                    robots=args.robots, mined=args.mined)
