"""``clickswarm echo`` and ``clickswarm list``: debugging a team on the bus.

``echo KEY_EXPR`` prints every message whose key matches, decoded, one per line
(as ``ros2 topic echo`` does); ``list`` shows who is alive (liveliness tokens)
and which keys carry traffic, with message counts and rates over a short window.
Key expressions are relative to the session (``robot/*/pose``) unless they
start with ``clickswarm/``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter

from swarm import bus, commandline
from swarm.messages import DropCounter, to_dict


def _full_key(keys: bus.Keys, expr: str) -> str:
    return expr if expr.startswith("clickswarm/") else keys(expr.lstrip("/"))


def echo(options: bus.BusOptions, expr: str, as_json: bool, count: int | None,
         duration_s: float | None) -> int:
    keys = bus.Keys(options.session)
    drops = DropCounter("echo")
    seen = 0
    deadline = None if duration_s is None else time.monotonic() + duration_s
    with bus.open_session(options) as session:
        inbox = bus.Inbox(session)
        inbox.subscribe(_full_key(keys, expr))
        while (count is None or seen < count) and (deadline is None or
                                                    time.monotonic() < deadline):
            item = inbox.get(timeout=0.2)
            if item is None:
                continue
            _, key, payload = item
            rel = keys.relative(key)
            cls = bus.message_type(rel)
            msg = drops.decode(cls, rel, payload) if cls is not None else None
            if msg is None:
                line = {"key": rel, "malformed": payload[:80].decode("utf-8", "replace")}
                print(json.dumps(line) if as_json else f"{rel}: <malformed> {line['malformed']!r}")
            elif as_json:
                print(json.dumps({"key": rel, "type": type(msg).__name__, **to_dict(msg)}))
            else:
                print(f"{rel}: {msg!r}")
            sys.stdout.flush()
            seen += 1
    return 0


def list_bus(options: bus.BusOptions, duration_s: float, as_json: bool) -> int:
    keys = bus.Keys(options.session)
    traffic: Counter[str] = Counter()
    with bus.open_session(options) as session:
        inbox = bus.Inbox(session)
        inbox.subscribe(keys.all)
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            item = inbox.get(timeout=0.1)
            if item is not None:
                traffic[keys.relative(item[1])] += 1
        alive = [keys.relative(str(r.ok.key_expr))
                 for r in session.liveliness().get(keys("alive/**"), timeout=1.0)
                 if r.ok is not None]
    if as_json:
        print(json.dumps({"alive": sorted(alive), "traffic": dict(sorted(traffic.items())),
                          "window_s": duration_s}))
        return 0
    print("alive:")
    for name in sorted(alive):
        print(f"  {name.removeprefix('alive/')}")
    print(f"traffic over {duration_s:g} s:")
    for key, n in sorted(traffic.items()):
        print(f"  {key:40} {n:7d} msgs {n / duration_s:8.1f}/s")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "echo", """
            print the messages on keys matching KEY_EXPR

            Print every message whose key matches KEY_EXPR, decoded, one a line, as ros2 topic
            echo does; until Ctrl-C, --count or --duration.""",
        examples=["clickswarm echo 'robot/*/state' --connect tcp/127.0.0.1:7447",
                  "clickswarm echo event --json --count 1 --connect tcp/127.0.0.1:7447"],
        func=lambda a: echo(bus.BusOptions.from_args(a), a.key_expr, a.json, a.count,
                            a.duration))
    p.add_argument("key_expr", metavar="KEY_EXPR",
                   help="e.g. 'robot/*/state', 'event', '**': relative to the session, unless "
                   "it starts with clickswarm/")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--count", type=int, metavar="N", help="stop after N messages")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S s")
    bus.add_bus_arguments(p)
    p = commandline.add_command(
        sub, "list", """
            show who is alive and which keys carry traffic

            List the processes alive on the bus (their liveliness tokens) and the keys that
            carried messages in a short window, with counts and rates.""",
        examples=["clickswarm list --connect tcp/127.0.0.1:7447",
                  "clickswarm list --duration 5 --json --connect tcp/127.0.0.1:7447"],
        func=lambda a: list_bus(bus.BusOptions.from_args(a), a.duration, a.json))
    p.add_argument("--duration", type=float, default=2.0, metavar="S",
                   help="the window the traffic is counted over, s")
    p.add_argument("--json", action="store_true", help="one JSON object")
    bus.add_bus_arguments(p)
