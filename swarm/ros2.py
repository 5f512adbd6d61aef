"""The ROS 2 wire on zenoh: how a ROS 2 robot's topics look on the bus clickswarm uses.

Two conventions, both of which a robot lab meets:

- ``rmw_zenoh`` (ROS 2 Jazzy and later with ``RMW_IMPLEMENTATION=rmw_zenoh_cpp``;
  ros2/rmw_zenoh, ``docs/design.md`` and ``rmw_zenoh_cpp/src/detail/liveliness_utils.cpp``):
  data on ``<domain>/<topic without leading />/<DDS type>/RIHS01_<hash>``, every sample
  with an attachment (sequence number and source timestamp as int64, the publisher's
  16-byte GID, in zenoh-ext serialization), and liveliness tokens
  ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<NN|MP|MS>/<enclave>/<namespace>/<node>
  [/<topic>/<type>/<type hash>/<qos>]`` (names with ``/`` replaced by ``%``) so that
  ``ros2 node list`` and ``ros2 topic list`` on a ROS 2 host see the node. The GID is
  rmw_zenoh's: XXH3-128 of the entity's liveliness key.
- ``bridge`` (ROS 2 on DDS behind zenoh-bridge-ros2dds): data on ``<topic without leading
  />``, plain CDR, no attachment, no tokens (the bridge announces its own).

CDR and RIHS01 type hashes come from rosbags' ROS 2 Jazzy typestore; nothing here packs
message bytes by hand. :class:`Node` is one ROS 2 node on an open zenoh session.
"""

from __future__ import annotations

import itertools
import logging
import math
import os
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import xxhash
import zenoh
import zenoh.ext

from swarm.drive import OdomFrame, Ros2Drive

log = logging.getLogger(__name__)

WIRES = ("rmw_zenoh", "bridge")
TWIST = "geometry_msgs/msg/Twist"
ODOMETRY = "nav_msgs/msg/Odometry"
ADMIN_SPACE = "@ros2_lv"
SLASH = "%"
_NAME = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


@lru_cache(maxsize=1)
def typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def type_hash(msgtype: str) -> str:
    """RIHS01 hash of a message type, as ROS 2 Jazzy computes it."""
    return str(typestore().hash_rihs01(msgtype))


def dds_type(msgtype: str) -> str:
    """``geometry_msgs/msg/Twist`` -> ``geometry_msgs::msg::dds_::Twist_``."""
    package, kind, name = msgtype.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def encode(msg: Any, msgtype: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, msgtype))


def decode(payload: bytes, msgtype: str) -> Any:
    """CDR bytes -> message; ValueError when they are not a ``msgtype``."""
    try:
        return typestore().deserialize_cdr(payload, msgtype)
    except Exception as exc:  # rosbags raises struct.error, IndexError, its own errors...
        raise ValueError(f"not a CDR {msgtype}: {exc}") from None


def namespace_of(spec: str) -> str:
    """A ROS namespace as a user writes it (``/tb1``, ``tb1``), checked and absolute."""
    ns = "/" + spec.strip("/")
    if ns != "/" and not _NAME.match(ns):
        raise ValueError(f"ROS 2 namespace {spec!r}: expected names of letters, digits and _ "
                         "separated by /, e.g. /tb1")
    return ns


def default_domain() -> int:
    raw = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
    try:
        domain = int(raw)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID={raw!r}: expected a number 0..232") from None
    return check_domain(domain)


def check_domain(domain: int) -> int:
    if not 0 <= domain <= 232:
        raise ValueError(f"--ros2-domain {domain}: expected 0..232")
    return domain


def add_wire_arguments(parser: Any, what: str = "") -> None:
    """``--ros2-wire`` and ``--ros2-domain``, as every ROS 2 speaking process takes them."""
    parser.add_argument("--ros2-wire", choices=WIRES, default="rmw_zenoh",
                        help=f"{what}ROS 2 on zenoh: rmw_zenoh's keys, or "
                        "zenoh-bridge-ros2dds's")
    parser.add_argument("--ros2-domain", type=int, default=None,
                        help=f"{what}ROS domain id (default: ROS_DOMAIN_ID, else 0)")


def mangle(name: str) -> str:
    return name.replace("/", SLASH)


@dataclass(frozen=True)
class QoS:
    """The QoS a liveliness token advertises, in rmw_zenoh's form: each field that equals
    rmw_zenoh's default (reliable, volatile, keep-last 42, infinite deadline, lifespan and
    lease, automatic liveliness) is left empty."""

    reliability: int = 1  # RMW_QOS_POLICY_RELIABILITY_RELIABLE
    durability: int = 2  # VOLATILE
    history: int = 1  # KEEP_LAST
    depth: int = 10

    def keyexpr(self) -> str:
        def part(value: int, default: int) -> str:
            return "" if value == default else str(value)

        return (f"{part(self.reliability, 1)}:{part(self.durability, 2)}:"
                f"{part(self.history, 1)},{part(self.depth, 42)}:,:,:,,")


@dataclass(frozen=True)
class Wire:
    """Where a robot's topics are: the convention, the ROS domain (None: ``ROS_DOMAIN_ID``,
    else 0) and the namespace."""

    kind: str = "rmw_zenoh"
    domain: int | None = None  # an int once built (__post_init__)
    namespace: str = "/"

    def __post_init__(self) -> None:
        if self.kind not in WIRES:
            raise ValueError(f"--ros2-wire {self.kind}: expected one of {', '.join(WIRES)}")
        domain = default_domain() if self.domain is None else check_domain(self.domain)
        object.__setattr__(self, "domain", domain)
        object.__setattr__(self, "namespace", namespace_of(self.namespace))

    def topic(self, name: str) -> str:
        """The fully qualified topic name: ``cmd_vel`` in ``/tb1`` -> ``/tb1/cmd_vel``."""
        return name if name.startswith("/") else \
            f"{self.namespace.rstrip('/')}/{name}"

    def data_key(self, name: str, msgtype: str) -> str:
        topic = self.topic(name).strip("/")
        if self.kind == "bridge":
            return topic
        return f"{self.domain}/{topic}/{dds_type(msgtype)}/{type_hash(msgtype)}"


def liveliness_key(wire: Wire, zid: str, node_id: int, entity_id: int, kind: str, node: str,
                   topic: str | None = None, msgtype: str | None = None,
                   qos: QoS | None = None, enclave: str = "/") -> str:
    """rmw_zenoh's liveliness token of a node (``NN``) or of a publisher (``MP``) or
    subscription (``MS``) of it."""
    parts = [ADMIN_SPACE, str(wire.domain), zid, str(node_id), str(entity_id), kind,
             mangle(enclave), mangle(wire.namespace), mangle(node)]
    if kind != "NN":
        assert topic is not None and msgtype is not None
        parts += [mangle(wire.topic(topic)), dds_type(msgtype), type_hash(msgtype),
                  (qos or QoS()).keyexpr()]
    return "/".join(parts)


def gid(token_key: str) -> bytes:
    """rmw_zenoh's entity GID: XXH3-128 of the liveliness key, low 64 bits first, each
    little-endian (``Entity::Entity`` copies ``low64`` then ``high64``)."""
    return xxhash.xxh3_128_intdigest(token_key.encode()).to_bytes(16, "little")


def attachment(seq: int, t_ns: int, source_gid: bytes) -> bytes:
    """rmw_zenoh's sample attachment: sequence number, source timestamp, source GID."""
    return zenoh.ext.z_serialize(
        (zenoh.ext.Int64(seq), zenoh.ext.Int64(t_ns), source_gid)).to_bytes()


def parse_attachment(raw: bytes) -> tuple[int, int, bytes]:
    try:
        seq, t_ns, source = zenoh.ext.z_deserialize(
            tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes], zenoh.ZBytes(raw))
    except Exception as exc:
        raise ValueError(f"not an rmw_zenoh attachment: {exc}") from None
    return int(seq), int(t_ns), bytes(source)


# ---- the two messages a base speaks ---------------------------------------------------------

def twist(v_mps: float, w_radps: float) -> Any:
    t = typestore().types
    vec = t["geometry_msgs/msg/Vector3"]
    return t[TWIST](linear=vec(x=float(v_mps), y=0.0, z=0.0),
                    angular=vec(x=0.0, y=0.0, z=float(w_radps)))


def twist_values(msg: Any) -> tuple[float, float]:
    """(forward speed, turn rate) of a Twist: a differential base uses linear.x, angular.z."""
    return float(msg.linear.x), float(msg.angular.z)


def odometry(t_ns: int, x_m: float, y_m: float, yaw_rad: float, v_mps: float, w_radps: float,
             frame: str = "odom", child: str = "base_link") -> Any:
    t = typestore().types
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000,
                                               nanosec=t_ns % 1_000_000_000),
        frame_id=frame)
    vec, point = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Point"]
    quat = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw_rad / 2),
                                             w=math.cos(yaw_rad / 2))
    cov = np.zeros(36, dtype=np.float64)
    pose = t["geometry_msgs/msg/PoseWithCovariance"](
        pose=t["geometry_msgs/msg/Pose"](position=point(x=x_m, y=y_m, z=0.0),
                                         orientation=quat), covariance=cov)
    vel = t["geometry_msgs/msg/TwistWithCovariance"](
        twist=t[TWIST](linear=vec(x=v_mps, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=w_radps)),
        covariance=cov.copy())
    return t[ODOMETRY](header=header, child_frame_id=child, pose=pose, twist=vel)


def odometry_values(msg: Any) -> tuple[float, float, float, float, float]:
    """(x, y, yaw, forward speed, turn rate) of an Odometry, in its own frame."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    values = (float(p.x), float(p.y), yaw, float(msg.twist.twist.linear.x),
              float(msg.twist.twist.angular.z))
    if not all(math.isfinite(v) for v in values):
        raise ValueError("odometry with a non-finite value")
    return values


# ---- a node on a session ---------------------------------------------------------------------

class Publisher:
    """A ROS 2 publisher: CDR payloads, and on rmw_zenoh the attachment of every sample."""

    def __init__(self, node: Node, topic: str, msgtype: str, qos: QoS) -> None:
        self.msgtype = msgtype
        self.key = node.wire.data_key(topic, msgtype)
        self._pub = node.session.declare_publisher(self.key)
        self._seq = itertools.count(1)
        self._lock = threading.Lock()
        self.gid = b""
        if node.wire.kind == "rmw_zenoh":
            token = node.token("MP", topic, msgtype, qos)
            self.gid = gid(token)

    def put(self, msg: Any) -> None:
        payload = encode(msg, self.msgtype)
        with self._lock:  # one sequence, in order, from any thread
            if self.gid:
                self._pub.put(payload, attachment=attachment(next(self._seq), time.time_ns(),
                                                             self.gid))
            else:
                self._pub.put(payload)

    def undeclare(self) -> None:
        self._pub.undeclare()


class Node:
    """One ROS 2 node on an open zenoh session, in either wire convention.

    ``subscribe`` calls ``callback(message)`` on zenoh's thread for every sample that
    decodes, and ``on_malformed(reason)`` for every one that does not (dropped)."""

    def __init__(self, session: zenoh.Session, wire: Wire, name: str) -> None:
        self.session = session
        self.wire = wire
        self.name = name
        self.zid = str(session.info.zid())
        self._ids = itertools.count(0)
        self.node_id = next(self._ids)
        self._tokens: list[Any] = []
        self._handles: list[Any] = []  # subscribers and publishers, undeclared on close
        if wire.kind == "rmw_zenoh":
            self._declare_token(liveliness_key(wire, self.zid, self.node_id, self.node_id,
                                               "NN", name))

    def _declare_token(self, key: str) -> str:
        self._tokens.append(self.session.liveliness().declare_token(key))
        return key

    def token(self, kind: str, topic: str, msgtype: str, qos: QoS) -> str:
        return self._declare_token(liveliness_key(self.wire, self.zid, self.node_id,
                                                  next(self._ids), kind, self.name, topic,
                                                  msgtype, qos))

    def publisher(self, topic: str, msgtype: str, qos: QoS = QoS()) -> Publisher:
        pub = Publisher(self, topic, msgtype, qos)
        self._handles.append(pub)
        return pub

    def subscribe(self, topic: str, msgtype: str, callback: Callable[[Any], None],
                  on_malformed: Callable[[str], None], qos: QoS = QoS()) -> str:
        key = self.wire.data_key(topic, msgtype)

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            try:
                msg = decode(sample.payload.to_bytes(), msgtype)
            except ValueError as exc:
                on_malformed(str(exc))
                return
            callback(msg)

        self._handles.append(self.session.declare_subscriber(key, on_sample))
        if self.wire.kind == "rmw_zenoh":
            self.token("MS", topic, msgtype, qos)
        return key

    def close(self) -> None:
        for handle in (*self._handles, *self._tokens):
            handle.undeclare()
        self._handles, self._tokens = [], []


def connect_base(session: zenoh.Session, wire: Wire, node_name: str,
                 origin: OdomFrame) -> tuple[Ros2Drive, Node]:
    """A :class:`Ros2Drive` for the base at ``wire``: a node with a ``cmd_vel`` publisher
    and an ``odom`` subscription on the open session."""
    node = Node(session, wire, node_name)
    cmd_vel = node.publisher("cmd_vel", TWIST)
    drive = Ros2Drive(lambda v, w: cmd_vel.put(twist(v, w)), origin)

    def on_odometry(msg: Any) -> None:
        try:
            values = odometry_values(msg)
        except ValueError as exc:
            drive.on_malformed(str(exc))
            return
        drive.on_odometry(*values)

    node.subscribe("odom", ODOMETRY, on_odometry, drive.on_malformed)
    return drive, node
