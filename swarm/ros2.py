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

A base's topics are names relative to its namespace (``cmd_vel``, or
``diff_drive_controller/cmd_vel`` for a ros2_control base, whose controller listens on its
``~/cmd_vel``) or absolute (``/cmd_vel``). Its command type is ``geometry_msgs/msg/Twist``
(Humble bases, the TurtleBot 3 on Humble) or ``geometry_msgs/msg/TwistStamped``
(ros2_control's diff_drive_controller from Jazzy on, which takes nothing else; TurtleBot 4,
Clearpath, Nav2). :class:`CommandTopic` with ``auto`` reads it from the base itself: on
rmw_zenoh the data key holds the type and its hash, so a Twist never reaches a TwistStamped
subscription, and the base's own subscription token (``MS``, found by
:class:`SubscriptionProbe` with a liveliness get and a liveliness subscriber with history,
for a base that comes up a moment later) names the type it takes, as ``ros2 topic info``
shows it. zenoh-bridge-ros2dds declares no rmw_zenoh tokens, so there ``auto`` means Twist
(said at INFO, with the flag for a TwistStamped base: ``--cmd-type twist_stamped``).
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
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
COMMAND_TYPES = {"twist": TWIST, "twist_stamped": TWIST_STAMPED}  # --cmd-type
CMD_TYPES = ("auto", *COMMAND_TYPES)
ADMIN_SPACE = "@ros2_lv"
SLASH = "%"
_NAME = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")
_FRAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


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


def ros_type(dds: str) -> str:
    """``geometry_msgs::msg::dds_::Twist_`` -> ``geometry_msgs/msg/Twist``; a name not of
    that form comes back as it is."""
    parts = dds.split("::")
    if len(parts) == 4 and parts[2] == "dds_" and parts[3].endswith("_"):
        return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"
    return dds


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


def topic_name(spec: str, flag: str) -> str:
    """A topic name as ``flag`` takes it: relative to the namespace (``cmd_vel``,
    ``diff_drive_controller/cmd_vel``) or absolute (``/cmd_vel``), checked."""
    if not _NAME.match(spec if spec.startswith("/") else "/" + spec):
        raise ValueError(f"{flag} {spec!r}: expected a ROS topic name, names of letters, "
                         "digits and _ separated by / (relative to the namespace, or absolute "
                         "with a leading /), e.g. diff_drive_controller/cmd_vel")
    return spec


def frame_name(spec: str, flag: str) -> str:
    """A tf2 frame id (``base_link``): letters, digits, _ and /, no leading /."""
    if not _FRAME.match(spec):
        raise ValueError(f"{flag} {spec!r}: expected a frame id of letters, digits, _ and / "
                         "without a leading /, e.g. base_link")
    return spec


def check_cmd_type(spec: str, flag: str, choices: tuple[str, ...] = CMD_TYPES) -> str:
    if spec not in choices:
        raise ValueError(f"{flag} {spec}: expected one of {', '.join(choices)}")
    return spec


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


def add_wire_arguments(parser: Any, what: str = "", defaults: bool = True) -> None:
    """``--ros2-wire`` and ``--ros2-domain``, as every ROS 2 speaking process takes them
    (without ``defaults``, a flag not given is not in the parsed arguments: ``play``'s)."""
    default: dict[str, Any] = {"default": "rmw_zenoh"} if defaults else {}
    parser.add_argument("--ros2-wire", choices=WIRES, **default,
                        help=f"{what}ROS 2 on zenoh: rmw_zenoh's keys (default), or "
                        "zenoh-bridge-ros2dds's")
    parser.add_argument("--ros2-domain", type=int, **({"default": None} if defaults else {}),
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


def subscriptions_key(wire: Wire, topic: str) -> str:
    """The key expression of rmw_zenoh's tokens of every subscription to ``topic``, of any
    node, type or QoS."""
    return "/".join([ADMIN_SPACE, str(wire.domain), "*", "*", "*", "MS", "*", "*", "*",
                     mangle(wire.topic(topic)), "*", "*", "*"])


def subscription_of(token_key: str) -> tuple[str, str, str] | None:
    """(topic, message type, type hash) of an rmw_zenoh subscription token (None: not one)."""
    parts = token_key.split("/")
    if len(parts) != 13 or parts[0] != ADMIN_SPACE or parts[5] != "MS":
        return None
    return parts[9].replace(SLASH, "/"), ros_type(parts[10]), parts[11]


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
    """(forward speed, turn rate) of a Twist or TwistStamped: a differential base uses
    linear.x, angular.z."""
    body = msg.twist if hasattr(msg, "header") else msg
    return float(body.linear.x), float(body.angular.z)


def header(t_ns: int, frame: str) -> Any:
    t = typestore().types
    return t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000,
                                               nanosec=t_ns % 1_000_000_000),
        frame_id=frame)


def twist_stamped(v_mps: float, w_radps: float, t_ns: int, frame: str = "base_link") -> Any:
    return typestore().types[TWIST_STAMPED](header=header(t_ns, frame),
                                            twist=twist(v_mps, w_radps))


def command(msgtype: str, v_mps: float, w_radps: float, frame: str = "base_link") -> Any:
    """A base's command of type ``msgtype`` (Twist, or TwistStamped stamped now, wall time)."""
    if msgtype == TWIST_STAMPED:
        return twist_stamped(v_mps, w_radps, time.time_ns(), frame)
    return twist(v_mps, w_radps)


def odometry(t_ns: int, x_m: float, y_m: float, yaw_rad: float, v_mps: float, w_radps: float,
             frame: str = "odom", child: str = "base_link") -> Any:
    t = typestore().types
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
    return t[ODOMETRY](header=header(t_ns, frame), child_frame_id=child, pose=pose, twist=vel)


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
                  on_malformed: Callable[[str], None], qos: QoS = QoS(),
                  advertise: bool = True) -> str:
        """Subscribe; on rmw_zenoh with a subscription token unless not ``advertise`` (a
        listener the ROS graph should not see, as for the stand-in base's count of
        commands of a type it does not take)."""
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
        if self.wire.kind == "rmw_zenoh" and advertise:
            self.token("MS", topic, msgtype, qos)
        return key

    def probe(self, topic: str) -> SubscriptionProbe:
        """The subscriptions others have to ``topic`` (rmw_zenoh), until closed."""
        probe = SubscriptionProbe(self.session, self.wire, topic)
        self._handles.append(probe)
        return probe

    def close(self) -> None:
        for handle in (*self._handles, *self._tokens):
            handle.undeclare()
        self._handles, self._tokens = [], []


class CommandTypeError(ValueError):
    """A base subscribes to its command topic with a type clickswarm cannot drive it by."""


class SubscriptionProbe:
    """The subscriptions to a topic, from their rmw_zenoh tokens: ``(type, type hash)``
    of each. A liveliness subscriber with history sees the tokens there are and every
    one that comes later (a base that starts a moment after its agent); :meth:`wait` also
    asks with a liveliness get, whose replies are every token there is, so the type is
    judged on all of them at once rather than on the first that arrives."""

    GET_TIMEOUT_S = 1.0

    def __init__(self, session: zenoh.Session, wire: Wire, topic: str) -> None:
        self.key = subscriptions_key(wire, topic)
        self._session = session
        self._found: dict[str, tuple[str, str]] = {}  # token key -> (type, hash)
        self._lock = threading.Lock()
        self._changed = threading.Event()
        self._sub: Any = session.liveliness().declare_subscriber(self.key, self._on_sample,
                                                                 history=True)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._record(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    def _record(self, key: str, alive: bool) -> None:
        found = subscription_of(key)
        if found is None:
            return
        with self._lock:
            if alive:
                self._found[key] = found[1:]
            else:
                self._found.pop(key, None)
        self._changed.set()

    def found(self) -> list[tuple[str, str]]:
        with self._lock:
            return sorted(set(self._found.values()))

    def wait(self, timeout_s: float) -> list[tuple[str, str]]:
        """The subscriptions there are, waiting up to ``timeout_s`` for a first one."""
        deadline = time.monotonic() + timeout_s
        get_timeout = max(0.05, min(timeout_s, self.GET_TIMEOUT_S))
        for reply in self._session.liveliness().get(self.key, timeout=get_timeout):
            if reply.ok is not None:
                self._record(str(reply.ok.key_expr), True)
        if not self.found():
            log.debug("no subscription on %s yet; waiting for one", self.key)
        while not (found := self.found()) and (left := deadline - time.monotonic()) > 0:
            self._changed.wait(left)
            self._changed.clear()
        return found

    def undeclare(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None


def command_type_of(topic: str, found: list[tuple[str, str]]) -> str:
    """The command type to publish on ``topic``, whose subscriptions have these
    ``(type, type hash)``: the one of Twist and TwistStamped among them, with the hash
    ROS 2 Jazzy gives it (another hash is another data key: it would never arrive)."""
    types = {msgtype for msgtype, _ in found}
    drivable = sorted(types & set(COMMAND_TYPES.values()))
    accepted = f"{TWIST} or {TWIST_STAMPED}"
    if not drivable:
        raise CommandTypeError(f"the base subscribes to {topic} as {', '.join(sorted(types))}; "
                               f"clickswarm drives a base by {accepted}")
    if len(drivable) > 1:
        raise CommandTypeError(f"{topic} has subscriptions of both {' and '.join(drivable)}; "
                               "say which the base takes with --cmd-type twist|twist_stamped")
    msgtype = drivable[0]
    hashes = sorted({h for t, h in found if t == msgtype})
    if hashes != [type_hash(msgtype)]:
        raise CommandTypeError(f"the base subscribes to {topic} as {msgtype} with type hash "
                               f"{', '.join(hashes)}; clickswarm's (ROS 2 Jazzy's) is "
                               f"{type_hash(msgtype)}, a different zenoh key: it would never "
                               "hear a command")
    return msgtype


@dataclass(frozen=True)
class BaseTopics:
    """A base's command and odometry topics (relative to its namespace, or absolute), its
    command type (``auto``: read from the base's subscription, :class:`CommandTopic`) and
    the frame_id a TwistStamped carries; checked, with the agent's flag names."""

    cmd: str = "cmd_vel"
    odom: str = "odom"
    cmd_type: str = "auto"
    frame: str = "base_link"

    def __post_init__(self) -> None:
        topic_name(self.cmd, "--cmd-topic")
        topic_name(self.odom, "--odom-topic")
        check_cmd_type(self.cmd_type, "--cmd-type")
        frame_name(self.frame, "--cmd-frame")

    def check_distinct(self, wire: Wire) -> None:
        if wire.topic(self.cmd) == wire.topic(self.odom):
            raise ValueError(f"--cmd-topic {self.cmd} and --odom-topic {self.odom}: both are "
                             f"{wire.topic(self.cmd)}; expected two topics")


class CommandTopic:
    """A base's command topic: :meth:`send` puts a Twist, or a TwistStamped stamped with
    the wall time and ``frame`` as its frame_id, on it. With ``auto`` the type is the one
    the base subscribes with (:meth:`resolve`; Twist on the bridge wire, which has no
    tokens to read it from); nothing is sent before it is known."""

    def __init__(self, node: Node, topic: str, cmd_type: str = "auto",
                 frame: str = "base_link") -> None:
        self.node, self.topic, self.frame = node, topic, frame
        self.name = node.wire.topic(topic)
        self.msgtype = ""
        self.probe: SubscriptionProbe | None = None
        self._pub: Publisher | None = None
        if cmd_type != "auto":
            self._declare(COMMAND_TYPES[cmd_type])
        elif node.wire.kind == "bridge":
            log.info("%s: the bridge wire has no subscription tokens to read the type of "
                     "%s from; sending %s (a ros2_control base on Jazzy takes only "
                     "TwistStamped: --cmd-type twist_stamped)", node.name, self.name, TWIST)
            self._declare(TWIST)
        else:
            self.probe = node.probe(topic)

    def _declare(self, msgtype: str) -> None:
        self.msgtype = msgtype
        self._pub = self.node.publisher(self.topic, msgtype)

    def resolve(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for the base's subscription and declare the publisher of
        its type: False when none came; CommandTypeError when its type is none of Twist and
        TwistStamped. At once True when the type was given."""
        if self._pub is not None:
            return True
        assert self.probe is not None
        found = self.probe.wait(timeout_s)
        if not found:
            return False
        self._declare(command_type_of(self.name, found))
        self.probe.undeclare()
        return True

    def send(self, v_mps: float, w_radps: float) -> None:
        if self._pub is not None:
            self._pub.put(command(self.msgtype, v_mps, w_radps, self.frame))


def connect_base(session: zenoh.Session, wire: Wire, node_name: str, origin: OdomFrame,
                 topics: BaseTopics = BaseTopics()) -> tuple[Ros2Drive, Node, CommandTopic]:
    """A :class:`Ros2Drive` for the base at ``wire``: a node with the command topic
    (declared once its type is known, :meth:`CommandTopic.resolve`) and the odometry
    subscription on the open session."""
    topics.check_distinct(wire)
    node = Node(session, wire, node_name)
    cmd = CommandTopic(node, topics.cmd, topics.cmd_type, topics.frame)
    drive = Ros2Drive(cmd.send, origin)

    def on_odometry(msg: Any) -> None:
        try:
            values = odometry_values(msg)
        except ValueError as exc:
            drive.on_malformed(str(exc))
            return
        drive.on_odometry(*values)

    node.subscribe(topics.odom, ODOMETRY, on_odometry, drive.on_malformed)
    return drive, node, cmd
