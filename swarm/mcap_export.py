"""``clickswarm export FILE.rrd --mcap OUT.mcap``: a recording as a ROS 2 bag (MCAP).

MCAP is rosbag2's default storage (ROS 2 Iron and later). The export is one
``.mcap`` file with the ``ros2`` profile: ``ros2msg`` schemas (each type's
definition with its dependencies), CDR messages, and per channel the
``offered_qos_profiles`` and ``topic_type_hash`` (RIHS01) entries that
rosbag2's MCAP storage plugin reads. ``ros2 bag info``/``play``, Foxglove and
rosbags' reader open it as it is, with no ``metadata.yaml`` beside it.

Nothing is packed by hand: the ``mcap`` library (Foxglove's reference writer)
frames the file (chunks, indexes, statistics, summary); rosbags' typestore for
ROS 2 Jazzy serializes the messages to CDR and generates their definitions and
type hashes.

Every bus key in the recording (read with :mod:`swarm.recording.reader`) becomes one topic,
every message one bag message:

==================  ===============  ==========================================
key                 topic            type
==================  ===============  ==========================================
robot/<id>/pose     /<id>/pose       geometry_msgs/msg/PoseStamped
robot/<id>/truth    /<id>/truth      geometry_msgs/msg/PoseStamped
robot/<id>/path     /<id>/path       nav_msgs/msg/Path
clock               /clock           rosgraph_msgs/msg/Clock
event               /events          std_msgs/msg/String (the Event as JSON)
robot/<id>/<other>  /<id>/<other>    std_msgs/msg/String (state, cmd, row)
any other key       /<key>           std_msgs/msg/String (fleet/cmd, auction/...)
==================  ===============  ==========================================

Poses are in frame ``arena`` (x right, y up, z 0; yaw as a quaternion about z);
a path's poses carry no heading (identity orientation). A String holds the
message as clickswarm's JSON (``swarm/messages.py``), every field present.

Time is world (simulation) time, the ``t_s`` of each message, from 0 at the
game's first tick: it is the log time, the publish time and the header stamp.
A message with no ``t_s`` of its own (the auction's) takes the latest tick's.
MCAP's per-message ``sequence`` is the message's tick number (``seq``) where it
has one (ticks, poses, states), else its index on its topic.
Names that ROS does not allow in a topic (``scripted-ranger``) have ``_`` for
each character outside ``[A-Za-z0-9_]``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

from swarm import commandline
from swarm import messages as m
from swarm.recording import reader

log = logging.getLogger(__name__)

FRAME_ID = "arena"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
PATH = "nav_msgs/msg/Path"
CLOCK = "rosgraph_msgs/msg/Clock"
STRING = "std_msgs/msg/String"
QOS_DEFAULT = "[]"  # no offered QoS recorded: rosbag2 uses its default profile
_UNALLOWED = re.compile(r"[^A-Za-z0-9_]")


@dataclass(frozen=True)
class Topic:
    """One topic of the bag: its ROS type and how many messages it has."""

    name: str
    msgtype: str
    count: int


def topic_name(key: str) -> str:
    """The ROS 2 topic of a bus key (relative to the session): ``robot/r1/pose`` -> ``/r1/pose``."""
    if key == "event":
        return "/events"
    parts = key.split("/")
    if parts[0] == "robot" and len(parts) == 3:
        parts = parts[1:]
    tokens = [_UNALLOWED.sub("_", p) for p in parts]
    return "/" + "/".join(f"_{t}" if t[:1].isdigit() else t for t in tokens)


def msgtype(msg: m.Message) -> str:
    """The ROS 2 type a bus message is exported as."""
    if isinstance(msg, m.Pose):
        return POSE_STAMPED
    if isinstance(msg, m.Path):
        return PATH
    if isinstance(msg, m.Tick):
        return CLOCK
    return STRING


# --- clickswarm message -> rosbags message ------------------------------------------------------

def t_ns(t_s: float) -> int:
    """World time in seconds as integer nanoseconds (what MCAP and ROS stamps count)."""
    return round(t_s * 1e9)


def _stamp(types: dict[str, Any], t_s: float) -> Any:
    sec, nanosec = divmod(t_ns(t_s), 1_000_000_000)
    return types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _header(types: dict[str, Any], t_s: float) -> Any:
    return types["std_msgs/msg/Header"](stamp=_stamp(types, t_s), frame_id=FRAME_ID)


def _pose(types: dict[str, Any], x: float, y: float, yaw: float) -> Any:
    """A planar pose: yaw about z as the quaternion (0, 0, sin(yaw/2), cos(yaw/2))."""
    return types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=types["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))


def to_ros(types: dict[str, Any], msg: m.Message, t_s: float) -> Any:
    """``msg`` as the rosbags message of type :func:`msgtype`, stamped ``t_s``."""
    if isinstance(msg, m.Pose):
        return types[POSE_STAMPED](header=_header(types, t_s),
                                   pose=_pose(types, msg.x_m, msg.y_m, msg.yaw_rad))
    if isinstance(msg, m.Path):
        poses = [types[POSE_STAMPED](header=_header(types, t_s), pose=_pose(types, x, y, 0.0))
                 for x, y in msg.waypoints]
        return types[PATH](header=_header(types, t_s), poses=poses)
    if isinstance(msg, m.Tick):
        return types[CLOCK](clock=_stamp(types, t_s))
    return types[STRING](data=m.encode(msg).decode())


# --- the bag --------------------------------------------------------------------------------------

class _Bag:
    """An MCAP writer with one schema per type and one channel per topic."""

    def __init__(self, stream: Any, typestore: Any) -> None:
        from mcap.writer import Writer

        self.typestore = typestore
        self.writer = Writer(stream)
        self.writer.start(profile="ros2", library="clickswarm export (mcap, rosbags)")
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, tuple[int, str, str]] = {}  # topic -> (id, type, first key)
        self.counts: dict[str, int] = {}

    def channel(self, topic: str, typename: str, key: str) -> int:
        known = self.channels.get(topic)
        if known is not None:
            if known[1:] != (typename, key):
                raise ValueError(f"keys {known[2]!r} and {key!r} both map to topic {topic}")
            return known[0]
        if typename not in self.schemas:
            msgdef, _ = self.typestore.generate_msgdef(typename, ros_version=2)
            self.schemas[typename] = self.writer.register_schema(typename, "ros2msg",
                                                                 msgdef.encode())
        cid = self.writer.register_channel(
            topic, "cdr", self.schemas[typename],
            metadata={"offered_qos_profiles": QOS_DEFAULT,
                      "topic_type_hash": self.typestore.hash_rihs01(typename)})
        self.channels[topic] = (cid, typename, key)
        self.counts[topic] = 0
        return cid

    def write(self, key: str, msg: m.Message, t_s: float) -> None:
        typename = msgtype(msg)
        topic = topic_name(key)
        cid = self.channel(topic, typename, key)
        data = self.typestore.serialize_cdr(to_ros(self.typestore.types, msg, t_s), typename)
        when = t_ns(t_s)
        if when < 0:
            raise ValueError(f"a message on {key} has world time {t_s} s, before the game")
        self.writer.add_message(cid, log_time=when, data=bytes(data), publish_time=when,
                                sequence=getattr(msg, "seq", self.counts[topic]))
        self.counts[topic] += 1

    def topics(self) -> list[Topic]:
        return [Topic(topic, typename, self.counts[topic])
                for topic, (_, typename, _) in sorted(self.channels.items())]


def export_mcap(recording: str | os.PathLike[str], out: str | os.PathLike[str]) -> list[Topic]:
    """Write ``recording`` (.rrd) as the ROS 2 MCAP bag ``out``; returns its topics.

    The file appears complete or not at all (written beside ``out``, then renamed)."""
    from rosbags.typesys import Stores, get_typestore

    source, target = FilePath(recording), FilePath(out)
    if not source.is_file():
        raise ValueError(f"recording {source}: no such file")
    if source.suffix != ".rrd":
        raise ValueError(f"recording {source}: expected a .rrd file")
    if target.suffix != ".mcap":
        raise ValueError(f"--mcap {target}: expected a .mcap file name")
    if not target.parent.is_dir():
        raise ValueError(f"--mcap {target}: {target.parent} is not a directory")
    items = list(m.with_poses(reader.read_messages(source)))
    if not items:
        raise ValueError(f"recording {source}: no bus messages; is it a clickswarm recording?")
    partial = target.with_name(target.name + ".part")
    try:
        with partial.open("wb") as stream:
            bag = _Bag(stream, get_typestore(Stores.ROS2_JAZZY))
            bag.writer.add_metadata("clickswarm", {"recording": source.name,
                                                   "clock": "world (sim) time, s from 0"})
            t_s = 0.0
            for key, msg in items:
                if isinstance(msg, m.Tick):
                    t_s = msg.t_s
                bag.write(key, msg, getattr(msg, "t_s", t_s))
            bag.writer.finish()
        os.replace(partial, target)
    except OSError as exc:
        raise OSError(f"--mcap {target}: cannot write ({exc.strerror or exc})") from None
    finally:
        partial.unlink(missing_ok=True)
    topics = bag.topics()
    log.info("%s: %d messages on %d topics", target, sum(t.count for t in topics), len(topics))
    return topics


# --- the command ------------------------------------------------------------------------------

def _export(args: argparse.Namespace) -> int:
    topics = export_mcap(args.file, args.mcap)
    print(f"{args.mcap}: {sum(t.count for t in topics)} messages on {len(topics)} topics "
          "(ROS 2 MCAP, world time)")
    width = max(len(t.name) for t in topics)
    for t in topics:
        print(f"  {t.name:<{width}}  {t.msgtype:<30}  {t.count}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "export", """
            write a recording as a ROS 2 bag (MCAP) for ros2 bag, Foxglove and rosbags

            Write a clickswarm recording as a ROS 2 MCAP bag: poses as
            geometry_msgs/PoseStamped, paths as nav_msgs/Path, the clock as rosgraph_msgs/Clock,
            everything else as JSON in std_msgs/String, stamped with world (sim) time.""",
        examples=["clickswarm export game.rrd --mcap game.mcap", "ros2 bag info game.mcap"],
        func=_export)
    p.add_argument("file", metavar="FILE.rrd", help="a recording (clickswarm record / play "
                   "--record)")
    p.add_argument("--mcap", required=True, metavar="OUT.mcap", help="the bag to write")
