"""A team file: which robot is which, written once (``clickswarm play --team lab.toml``).

A lab's real team is a game configuration plus, for each robot that is not simulated,
how to reach it: its drive (``ros2:/tb1``), where its pose comes from, its command
topic and type, its odometry origin. Without a file that is a router, a tracker, a
world and an agent per robot started by hand; with one it is a single ``play``.

The file is TOML. The top level holds ``play``'s game flags (``config``, ``team_size``
for ``--robots``, ``policy``, ``mode``, ``seed``, ``speed``, ``max_sim_time``); ``[bus]``
where the bus
is (``connect``, ``listen``, ``zenoh_config``, ``session``); one ``[robots.<id>]``
table per robot whose keys are the agent's flags (``drive``, ``pose_source``,
``policy``, ``cmd_topic``, ``odom_topic``, ``cmd_type``, ``cmd_frame``,
``odom_origin``, ``ros2_wire``, ``ros2_domain``); a robot of the configuration
that has no table is simulated. Optional ``[tracker]`` (``source``,
``grid``, ``scale``), ``[recorder]`` (``out``, ``viewer``) and ``[operator]`` (``kind``: ``web`` or
``scripted:PERSONA``, ``port``, ``mined``) tables are ``play``'s flags of those
processes. The files it reads (a configuration's TOML, a ``mined:`` policy, the zenoh
configuration, the camera grid, the console's tree) are named relative to its own
folder; the recording it writes, relative to where ``play`` runs.

Every key is checked when the file is read (msgspec, which names the path of a bad
field): an unknown key or a bad value is one line naming the file and the path of
the key (``team file lab.toml: $.robots.r1.cmd_type: invalid enum value ...``).
``examples/`` holds a simulated team, a TurtleBot 4 team on Jazzy and a Humble
team.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Literal

import msgspec

from swarm.datafile import TOML_WORDS, convert, read_toml

Word = Annotated[str, msgspec.Meta(min_length=1)]


class _Table(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    pass


class Bus(_Table, frozen=True):
    connect: Word | None = None  # join this router (play --connect)
    listen: Word | None = None  # or the game's own bus listens here (play --listen)
    zenoh_config: str | None = None
    session: Word = "default"


class Robot(_Table, frozen=True):
    """A robot's agent flags; None: the agent's own default."""

    drive: Word = "sim"
    pose_source: Literal["sim", "odom", "tracker"] | None = None
    policy: Word | None = None
    cmd_topic: Word | None = None
    odom_topic: Word | None = None
    cmd_type: Literal["auto", "twist", "twist_stamped"] | None = None
    cmd_frame: Word | None = None
    odom_origin: Word | None = None
    ros2_wire: Literal["rmw_zenoh", "bridge"] | None = None
    ros2_domain: Annotated[int, msgspec.Meta(ge=0, le=232)] | None = None


class Tracker(_Table, frozen=True):
    source: Word
    grid: Word | None = None  # camera grid file (``clickswarm tracker calibrate`` writes one)
    scale: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] | None = None


class Recorder(_Table, frozen=True):
    out: Word | None = None
    viewer: Word | None = None


class Operator(_Table, frozen=True):
    kind: Word
    port: Annotated[int, msgspec.Meta(ge=1, le=65535)] | None = None
    mined: Word | None = None


class Team(_Table, frozen=True):
    config: Word = "A"
    team_size: Annotated[int, msgspec.Meta(ge=1)] | None = None  # play --robots
    policy: Word | None = None
    mode: Literal["lockstep", "realtime"] | None = None
    seed: int | None = None
    speed: Annotated[float, msgspec.Meta(gt=0.0)] | None = None
    max_sim_time: Annotated[float, msgspec.Meta(gt=0.0)] | None = None
    bus: Bus = Bus()
    robots: dict[str, Robot] = {}  # read one table at a time (:func:`load`)
    tracker: Tracker | None = None
    recorder: Recorder | None = None
    operator: Operator | None = None


def load(path: str | Path) -> Team:
    """The team file at ``path``, checked, with its paths made relative to where the
    command runs; ValueError names the file, the table and the key of what is wrong."""
    path = Path(path)
    where = f"team file {path}"
    data = read_toml(path, where)
    tables = data.pop("robots", {})
    if not isinstance(tables, dict):
        raise ValueError(f"{where}: $.robots: expected tables [robots.<id>], one per robot")
    team = convert(data, Team, where, TOML_WORDS)
    robots = {rid: convert(table, Robot, where, TOML_WORDS, root=f"$.robots.{rid}")
              for rid, table in tables.items()}
    return _resolved(msgspec.structs.replace(team, robots=robots), path.parent)


def _resolved(team: Team, folder: Path) -> Team:
    """The team with every path in it taken relative to ``folder`` (the file's)."""
    def here(value: str | None) -> str | None:
        return value if value is None or Path(value).is_absolute() else str(folder / value)

    def spec(policy: str | None) -> str | None:  # mined:FILE[@mode], r1=mined:FILE,...
        if policy is None:
            return None
        return re.sub(r"mined:([^,@]+)", lambda m: f"mined:{here(m.group(1))}",
                      policy)

    config = team.config
    if config.endswith(".toml") or "/" in config:
        config = str(here(config))
    robots = {rid: msgspec.structs.replace(r, policy=spec(r.policy))
              for rid, r in team.robots.items()}
    tracker = team.tracker and msgspec.structs.replace(team.tracker, grid=here(team.tracker.grid))
    operator = team.operator and msgspec.structs.replace(
        team.operator, mined=here(team.operator.mined))
    bus = msgspec.structs.replace(team.bus, zenoh_config=here(team.bus.zenoh_config))
    return msgspec.structs.replace(team, config=config, policy=spec(team.policy), robots=robots,
                                   tracker=tracker, operator=operator,
                                   bus=bus)

