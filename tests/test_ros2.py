"""The ROS 2 drive: the wire checked by code not written here, games through it, safety.

Independent decoders: rosbags (CDR, RIHS01), zenoh-ros2-sdk (ROBOTIS's rmw_zenoh client,
with its own type hashing and graph discovery), ``struct`` for the attachment layout.

The command type: a stand-in base of either type (as a Humble base takes Twist and a
Jazzy ros2_control base only TwistStamped, on ``diff_drive_controller/cmd_vel``) is driven
by an agent on ``--cmd-type auto``, which reads the type from the base's subscription
token; the stand-in's ``--stats`` counts show what reached it.
"""

from __future__ import annotations

import json
import math
import signal
import struct
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import xxhash
import zenoh
from conftest import Lines, clickswarm, game, pid_alive, stop_process, wait_matched
from rosbags.typesys import Stores, get_typestore

from swarm import bus, ros2
from swarm.agent import AgentOptions
from swarm.drive import OdomFrame, Ros2Drive
from swarm.ros2_robot import DiffDriveBase

TWIST, ODOM = "geometry_msgs/msg/Twist", "nav_msgs/msg/Odometry"
STAMPED = "geometry_msgs/msg/TwistStamped"
DDC = ["--cmd-topic", "diff_drive_controller/cmd_vel",  # a ros2_control base's topics
       "--odom-topic", "diff_drive_controller/odom"]
TS: Any = get_typestore(Stores.ROS2_JAZZY)  # its messages are typed as object
STILL_SAMPLES = 15  # odometry at rest after a stop that show the robot stays there (0.5 s)


def session_on(endpoint: str) -> zenoh.Session:
    return bus.open_session(bus.BusOptions(connect=(endpoint,)))


class Samples:
    """Every sample on a key expression, with its attachment and arrival time."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.items: list[tuple[float, str, bytes, bytes | None]] = []
        self.lock = threading.Lock()
        self.sub = session.declare_subscriber(key, self._on)

    def _on(self, s: zenoh.Sample) -> None:
        att = s.attachment.to_bytes() if s.attachment is not None else None
        with self.lock:
            self.items.append((time.monotonic(), str(s.key_expr), s.payload.to_bytes(), att))

    def snapshot(self) -> list[tuple[float, str, bytes, bytes | None]]:
        with self.lock:
            return list(self.items)


def wait_until(cond, timeout_s: float, step_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step_s)
    return cond()


# ---- plain code: the drive and the base ------------------------------------------------------

def test_ros2_drive_clamps_repeats_and_stops() -> None:
    sent: list[tuple[float, float]] = []
    now = [0.0]
    drive = Ros2Drive(lambda v, w: sent.append((v, w)), OdomFrame(1.0, 2.0, math.pi / 2),
                      clock=lambda: now[0])
    drive.apply(0.5, -9.0, 0.1)
    assert sent == [(0.12, -1.5)]  # the game's top speed and turn rate
    for _ in range(200):  # 2 s of keepalives every 10 ms: a resend every 50 ms
        now[0] += 0.01
        drive.keepalive()
    assert 34 <= len(sent) <= 42 and set(sent) == {(0.12, -1.5)}
    drive.stop()
    assert sent[-1] == (0.0, 0.0)
    for _ in range(100):
        now[0] += 0.01
        drive.keepalive()
    zeros = sent[sent.index((0.0, 0.0)):]
    assert set(zeros) == {(0.0, 0.0)} and 9 <= len(zeros) <= 12  # 0.5 s of zeros, then quiet
    drive.on_odometry(0.1, 0.0, 0.0, 0.1, 0.0)  # odom x is arena +y (frame turned 90 deg)
    s = drive.state()
    assert s is not None and math.isclose(s.x_m, 1.0, abs_tol=1e-9)
    assert math.isclose(s.y_m, 2.1) and math.isclose(s.yaw_rad, math.pi / 2)
    assert math.isclose(s.vy_mps, 0.1) and abs(s.vx_mps) < 1e-9


def test_base_follows_under_acceleration_limits_and_its_watchdog_stops_it() -> None:
    base = DiffDriveBase(accel_mps2=1.0)
    base.command(0.12, 0.0, now_s=0.0)
    base.step(0.05, now_s=0.05)
    assert math.isclose(base.v_mps, 0.05)  # 1 m/s^2 for 50 ms
    for k in range(2, 20):  # the agent re-sends at 20 Hz
        base.command(0.12, 0.0, now_s=0.05 * (k - 1))
        base.step(0.05, now_s=0.05 * k)
    assert math.isclose(base.v_mps, 0.12) and base.x_m > 0.08
    base.step(0.05, now_s=0.9 + 0.49)  # 0.49 s without cmd_vel: still driving
    assert base.v_mps == 0.12
    base.step(0.05, now_s=0.9 + 0.51)  # more than 0.5 s: stopped at once
    assert (base.v_mps, base.w_radps) == (0.0, 0.0) and base.watchdog_stops == 1
    x = base.x_m
    base.step(0.05, now_s=1.6)
    assert base.x_m == x
    with pytest.raises(ValueError, match="not finite"):
        base.command(math.nan, 0.0, now_s=1.0)


# ---- the wire, read by others -------------------------------------------------------------

def _write_msg_files(root: Path, types: list[str]) -> None:
    """.msg files for zenoh-ros2-sdk's registry (it would clone them from GitHub), from
    rosbags' definitions; Quaternion's default w = 1 is part of its RIHS01 hash."""
    for msgtype in types:
        text, _ = TS.generate_msgdef(msgtype, ros_version=2)
        sections = text.split("=" * 80 + "\n")
        for i, section in enumerate(sections):
            name = msgtype if i == 0 else section.split("\n", 1)[0].removeprefix("MSG: ")
            body = section if i == 0 else section.split("\n", 1)[1]
            package, _, short = name.rpartition("/")
            package = package.split("/")[0]
            if name.endswith("Quaternion"):
                body = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
            path = root / package / "msg" / f"{short}.msg"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(body.rstrip("\n") + "\n")


@pytest.fixture
def sdk(router: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """ROBOTIS's zenoh-ros2-sdk as a client of the test's router, with message
    definitions from disk (no download), loopback only, multicast off."""
    monkeypatch.setenv("ZENOH_CONFIG_OVERRIDE",
                       'mode="client";scouting/multicast/enabled=false')
    monkeypatch.setenv("ZENOH_ROS2_SDK_CACHE", str(tmp_path / "sdk-cache"))
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    _write_msg_files(tmp_path / "messages", [TWIST, ODOM, STAMPED])
    import zenoh_ros2_sdk as z
    from zenoh_ros2_sdk import message_registry

    monkeypatch.setattr(message_registry, "_registry",
                        message_registry.MessageRegistry(str(tmp_path / "messages")))
    host, port = router.removeprefix("tcp/").rsplit(":", 1)
    try:
        yield z, host, int(port)
    finally:
        if z.ZenohSession._instance is not None:
            z.ZenohSession._instance.close()
            z.ZenohSession._instance = None


def test_agent_on_the_rmw_zenoh_wire_read_by_independent_clients(router: str, sdk,
                                                                 tmp_path: Path) -> None:
    """r1 is a ROS 2 robot served by zenoh-ros2-sdk (it takes the Twist, integrates it and
    serves the odometry r1 steers by); r2 is simulated. The game completes, and every
    sample, key, attachment and token of the agent checks out."""
    z, host, port = sdk
    state = {"v": 0.0, "w": 0.0, "x": 0.0, "y": 0.0, "yaw": 0.0}
    twists: list[tuple[float, float]] = []
    lock = threading.Lock()

    def on_twist(msg) -> None:
        with lock:
            state["v"], state["w"] = msg.linear.x, msg.angular.z
            twists.append((msg.linear.x, msg.angular.z))

    sub = z.ROS2Subscriber("/tb1/cmd_vel", TWIST, on_twist, node_name="base",
                           namespace="/tb1", router_ip=host, router_port=port)
    pub = z.ROS2Publisher("/tb1/odom", ODOM, node_name="base", namespace="/tb1",
                          router_ip=host, router_port=port)
    assert sub.type_hash == TS.hash_rihs01(TWIST) and pub.type_hash == TS.hash_rihs01(ODOM)
    types = z.ZenohSession.get_instance(host, port).store.types
    stop = threading.Event()

    def serve_odometry() -> None:  # the SDK's base: 30 Hz, ideal unicycle
        while not stop.wait(1 / 30):
            with lock:
                state["yaw"] += state["w"] / 30
                state["x"] += state["v"] / 30 * math.cos(state["yaw"])
                state["y"] += state["v"] / 30 * math.sin(state["yaw"])
                x, y, yaw, v, w = (state[k] for k in ("x", "y", "yaw", "v", "w"))
            vec, cov = types["geometry_msgs/msg/Vector3"], [0.0] * 36
            pub.publish(
                header=types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                    frame_id="odom"),
                child_frame_id="base_link",
                pose=types["geometry_msgs/msg/PoseWithCovariance"](
                    pose=types["geometry_msgs/msg/Pose"](
                        position=types["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                        orientation=types["geometry_msgs/msg/Quaternion"](
                            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
                    covariance=np.array(cov)),
                twist=types["geometry_msgs/msg/TwistWithCovariance"](
                    twist=types[TWIST](linear=vec(x=v, y=0.0, z=0.0),
                                       angular=vec(x=0.0, y=0.0, z=w)),
                    covariance=np.array(cov)))

    summary_file = tmp_path / "summary.json"
    server = threading.Thread(target=serve_odometry, daemon=True)
    server.start()
    with session_on(router) as watcher:
        raw = Samples(watcher, "0/tb1/cmd_vel/**")
        t0_ns = time.time_ns()
        procs = [
            clickswarm("world", "--config", "intersect", "--mode", "realtime", "--speed", "3",
                       "--referee", "pose", "--max-sim-time", "60", "--connect", router,
                       "--summary", str(summary_file)),
            clickswarm("agent", "--id", "r1", "--config", "intersect", "--drive", "ros2:/tb1",
                       "--odom-origin", "1.95,0.35,0.7854", "--connect", router),
            clickswarm("agent", "--id", "r2", "--config", "intersect", "--connect", router),
        ]
        try:
            tokens: list[str] = []

            def agent_tokens() -> bool:
                tokens[:] = [str(r.ok.key_expr) for r in watcher.liveliness().get(
                    "@ros2_lv/0/**", timeout=1.0) if r.ok is not None
                    and "clickswarm_agent_r1" in str(r.ok.key_expr)]
                return len(tokens) == 3

            assert wait_until(agent_tokens, 10.0), tokens
            # the SDK's own graph discovery, as `ros2 topic info -v` shows it
            cmd_info = z.get_topic_info("/tb1/cmd_vel", router_ip=host, router_port=port,
                                        verbose=True)
            odom_info = z.get_topic_info("/tb1/odom", router_ip=host, router_port=port,
                                         verbose=True)
            for proc in procs:
                proc.wait(90)
        finally:
            for proc in procs:
                stop_process(proc)
            stop.set()
            server.join(2)
        t1_ns = time.time_ns()
        samples = raw.snapshot()
    assert [p.returncode for p in procs] == [0, 0, 0]
    summary = json.loads(summary_file.read_text())
    assert summary["mission_complete"] and summary["referee"] == "pose (odom, sim)"
    # the agent steered r1 by the SDK's odometry to its point p1: the SDK's base is there
    x, y, _ = OdomFrame(1.95, 0.35, 0.7854).to_arena(state["x"], state["y"], state["yaw"])
    assert math.hypot(x - 2.85, y - 1.25) < 0.03, (x, y)
    assert twists and twists[-1] == (0.0, 0.0)  # game end: a zero Twist
    # the data key, the hash and the CDR, by rosbags
    hash_ = TS.hash_rihs01(TWIST)
    assert {k for _, k, _, _ in samples} == {
        f"0/tb1/cmd_vel/geometry_msgs::msg::dds_::Twist_/{hash_}"}
    for _, _, payload, _ in samples:
        msg = TS.deserialize_cdr(payload, TWIST)
        assert abs(msg.linear.x) <= 0.12 + 1e-12 and abs(msg.angular.z) <= 1.5 + 1e-12
        assert msg.linear.y == msg.linear.z == msg.angular.x == msg.angular.y == 0.0
    # the attachment: int64 sequence number, int64 source timestamp, 16-byte GID (LEB128 length)
    layout = [struct.unpack("<qqB16s", att) for _, _, _, att in samples
              if att is not None and len(att) == 33]
    assert len(layout) == len(samples) > 20
    seqs = [s for s, _, _, _ in layout]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert all(t0_ns <= t <= t1_ns and n == 16 for _, t, n, _ in layout)
    # liveliness tokens: node, publisher, subscription; the GID is XXH3-128 of the MP token
    parts = sorted((t.split("/") for t in tokens), key=lambda p: p[5])
    kinds = [p[5] for p in parts]
    assert kinds == ["MP", "MS", "NN"]
    mp, ms, nn = parts
    assert nn[:2] == ["@ros2_lv", "0"] and nn[6:] == ["%", "%tb1", "clickswarm_agent_r1"]
    assert mp[9:12] == ["%tb1%cmd_vel", "geometry_msgs::msg::dds_::Twist_", hash_]
    assert ms[9:12] == ["%tb1%odom", "nav_msgs::msg::dds_::Odometry_", TS.hash_rihs01(ODOM)]
    assert mp[2] == ms[2] == nn[2] and mp[3] == ms[3] == nn[3] == nn[4]
    gid = xxhash.xxh3_128_intdigest("/".join(mp).encode()).to_bytes(16, "little")
    assert {g for _, _, _, g in layout} == {gid}
    assert cmd_info.topic_types == [TWIST] and odom_info.topic_types == [ODOM]
    assert ("clickswarm_agent_r1", "/tb1") in {(e.node_name, e.node_namespace)
                                              for e in cmd_info.publishers}
    assert ("clickswarm_agent_r1", "/tb1") in {(e.node_name, e.node_namespace)
                                              for e in odom_info.subscribers}


def test_play_through_the_bridge_wire(router: str) -> None:
    """A whole game of stand-in bases, zenoh-bridge-ros2dds keys: plain CDR, no attachment."""
    with session_on(router) as watcher:
        raw = Samples(watcher, "*/cmd_vel")
        summary = game(config="intersect", policy="fixed", mode="realtime", speed=3.0,
                       drive="ros2", ros2_wire="bridge", connect=router)
        samples = raw.snapshot()
    assert summary["mission_complete"] and summary["collisions"] == 0
    assert summary["referee"] == "pose (odom)"
    assert {k for _, k, _, _ in samples} == {"r1/cmd_vel", "r2/cmd_vel"}
    assert all(a is None for _, _, _, a in samples)
    last = {}
    for _, k, payload, _ in samples:
        last[k] = TS.deserialize_cdr(payload, TWIST)
    assert all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in last.values())


# ---- safety ------------------------------------------------------------------------------------

def _odometry_speed(payload: bytes) -> tuple[float, float, float]:
    m = TS.deserialize_cdr(payload, ODOM)
    return m.twist.twist.linear.x, m.twist.twist.angular.z, m.pose.pose.position.x


def test_killed_agent_leaves_its_robot_stopped_and_sigterm_sends_zero(router: str) -> None:
    """r1's agent is SIGKILLed mid-game: its base's watchdog stops it within 0.5 s plus one
    odometry period. r2's agent gets SIGTERM: it sends a zero Twist before it exits."""
    common = ["--config", "close", "--connect", router]
    bases = [clickswarm("ros2-robot", "--namespace", f"/{r}", "--robot", r, *common)
             for r in ("r1", "r2")]
    world = clickswarm("world", "--mode", "realtime", "--referee", "pose",
                       "--max-sim-time", "120", *common)
    agents = [clickswarm("agent", "--id", r, "--drive", f"ros2:/{r}", *common)
              for r in ("r1", "r2")]
    procs = bases + [world] + agents
    try:
        with session_on(router) as watcher:
            odom = {r: Samples(watcher, f"0/{r}/odom/**") for r in ("r1", "r2")}
            cmd = Samples(watcher, "0/r2/cmd_vel/**")

            def moving(r: str) -> bool:
                items = odom[r].snapshot()
                return bool(items) and _odometry_speed(items[-1][2])[0] > 0.05

            assert wait_until(lambda: moving("r1") and moving("r2"), 30.0)
            t_kill = time.monotonic()
            agents[0].send_signal(signal.SIGKILL)
            agents[1].send_signal(signal.SIGTERM)
            assert agents[1].wait(5) == 0
            t_term_exit = time.monotonic()

            def still(r: str, samples: int) -> bool:
                """``samples`` odometry messages of ``r`` at rest since the kill."""
                return sum(_odometry_speed(p)[:2] == (0.0, 0.0)
                           for t, _, p, _ in odom[r].snapshot() if t > t_kill) >= samples

            # both stopped, r1 long enough to show it stays where it stopped (30 Hz odometry)
            assert wait_until(lambda: still("r1", STILL_SAMPLES) and still("r2", 1), 10.0), \
                "a robot did not stop"
            r1 = [(t, *_odometry_speed(p)) for t, _, p, _ in odom["r1"].snapshot()
                  if t > t_kill]
            r2 = [(t, *_odometry_speed(p)) for t, _, p, _ in odom["r2"].snapshot()
                  if t > t_kill]
            twists = [(t, TS.deserialize_cdr(p, TWIST)) for t, _, p, _ in cmd.snapshot()]
    finally:
        for proc in procs:
            stop_process(proc)
    stopped = [t for t, v, w, _ in r1 if v == 0.0 and w == 0.0]
    assert stopped and stopped[0] - t_kill <= 0.5 + 1 / 30 + 0.1, stopped[0] - t_kill
    after = [x for t, _, _, x in r1 if t >= stopped[0]]
    assert max(after) - min(after) < 1e-9  # and it stays where it stopped
    assert all(v == 0.0 for t, v, _, _ in r1 if t >= stopped[0])
    last_t, last = twists[-1]
    assert last.linear.x == 0.0 and last.angular.z == 0.0 and t_kill <= last_t <= t_term_exit
    r2_stop = [t for t, v, w, _ in r2 if v == 0.0 and w == 0.0]
    assert r2_stop and r2_stop[0] - t_kill < 0.4  # braking, not its watchdog


# ---- bad input ---------------------------------------------------------------------------------

def test_a_namespace_nobody_answers_on_is_named_and_exit_2(router: str) -> None:
    t0 = time.monotonic()
    proc = clickswarm("agent", "--id", "r1", "--config", "A", "--drive", "ros2:/nobody",
                      "--connect", router, stderr=subprocess.PIPE, text=True)
    try:
        _, err = proc.communicate(timeout=15)
    finally:
        stop_process(proc)
    assert proc.returncode == 2 and time.monotonic() - t0 < 10.0
    assert "/nobody/odom" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    # the type and the zenoh key it looked on
    assert f"no {ODOM} on /nobody/odom" in err
    assert f"0/nobody/odom/nav_msgs::msg::dds_::Odometry_/{TS.hash_rihs01(ODOM)}" in err


def test_malformed_odometry_is_dropped_and_counted(router: str) -> None:
    wire = ros2.Wire("rmw_zenoh", 0, "/tb9")
    key = wire.data_key("odom", ODOM)
    with session_on(router) as s:
        drive, node, _ = ros2.connect_base(s, wire, "t", OdomFrame(0.0, 0.0, 0.0))
        pub = s.declare_publisher(key)
        wait_matched(pub)  # the drive's odometry subscriber
        good = ros2.encode(ros2.odometry(0, 0.5, 0.25, 0.0, 0.0, 0.0), ODOM)
        nan = ros2.encode(ros2.odometry(0, math.nan, 0.0, 0.0, 0.0, 0.0), ODOM)
        for payload in (b"", b"\x00\x01\x00\x00", good[:40], b"\xff" * 700, nan):
            pub.put(payload)
        pub.put(good)
        assert wait_until(lambda: drive.reports == 1 and drive.dropped == 5, 5.0), \
            (drive.reports, drive.dropped)
        s_ = drive.state()
        assert s_ is not None and (s_.x_m, s_.y_m) == (0.5, 0.25)
        node.close()


def test_play_refuses_ros2_in_lockstep() -> None:
    proc = clickswarm("play", "--drive", "ros2", "--mode", "lockstep", "--config", "intersect",
                      stderr=subprocess.PIPE, text=True)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "realtime" in err and not pid_alive(proc.pid)


# ---- the command type and the topic names: plain code ----------------------------------------

def test_twist_stamped_through_rosbags_with_its_stamp_and_frame() -> None:
    t = TS.types
    t_ns = 1_700_000_000_123_456_789
    raw = ros2.encode(ros2.twist_stamped(0.1, -0.25, t_ns, "tb1/base_link"), STAMPED)
    msg = TS.deserialize_cdr(raw, STAMPED)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 123_456_789)
    assert msg.header.frame_id == "tb1/base_link"
    assert (msg.twist.linear.x, msg.twist.angular.z) == (0.1, -0.25)
    assert msg.twist.linear.y == msg.twist.linear.z == msg.twist.angular.x == 0.0
    vec = t["geometry_msgs/msg/Vector3"]
    theirs = t[STAMPED](  # rosbags' own message: the same bytes
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=1_700_000_000, nanosec=123_456_789),
            frame_id="tb1/base_link"),
        twist=t[TWIST](linear=vec(x=0.1, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=-0.25)))
    assert bytes(TS.serialize_cdr(theirs, STAMPED)) == raw
    assert ros2.twist_values(ros2.decode(raw, STAMPED)) == (0.1, -0.25)
    with pytest.raises(ValueError, match="not a CDR geometry_msgs/msg/Twist"):
        ros2.decode(raw, TWIST)  # a TwistStamped is no Twist, nor the other way round
    with pytest.raises(ValueError, match="not a CDR geometry_msgs/msg/TwistStamped"):
        ros2.decode(ros2.encode(ros2.twist(0.1, 0.0), TWIST), STAMPED)
    before = time.time_ns()
    now = ros2.command(STAMPED, 0.12, 0.5)  # as the drive sends it: stamped now, wall time
    stamp = now.header.stamp.sec * 1_000_000_000 + now.header.stamp.nanosec
    assert before <= stamp <= time.time_ns() and now.header.frame_id == "base_link"
    assert ros2.twist_values(ros2.command(TWIST, 0.12, 0.5)) == (0.12, 0.5)
    assert ros2.Wire("rmw_zenoh", 0, "/tb1").data_key("diff_drive_controller/cmd_vel",
                                                      STAMPED) == (
        "0/tb1/diff_drive_controller/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/"
        f"{TS.hash_rihs01(STAMPED)}")


def test_topic_names_are_relative_to_the_namespace_or_absolute() -> None:
    tb1, root = ros2.Wire("rmw_zenoh", 0, "/tb1"), ros2.Wire("bridge", 0, "/")
    assert tb1.topic("diff_drive_controller/cmd_vel") == "/tb1/diff_drive_controller/cmd_vel"
    assert tb1.topic("/cmd_vel") == "/cmd_vel" and root.topic("cmd_vel") == "/cmd_vel"
    assert tb1.data_key("/odom", ODOM).startswith("0/odom/nav_msgs::msg::dds_::Odometry_/")
    assert root.data_key("diff_drive_controller/odom", ODOM) == "diff_drive_controller/odom"
    # where an agent looks for the base's subscription, and what it reads from a token
    key = ros2.subscriptions_key(tb1, "diff_drive_controller/cmd_vel")
    assert key == "@ros2_lv/0/*/*/*/MS/*/*/*/%tb1%diff_drive_controller%cmd_vel/*/*/*"
    token = ros2.liveliness_key(tb1, "ab12", 0, 3, "MS", "controller_manager",
                                "diff_drive_controller/cmd_vel", STAMPED)
    assert zenoh.KeyExpr(key).intersects(zenoh.KeyExpr(token))
    assert ros2.subscription_of(token) == ("/tb1/diff_drive_controller/cmd_vel", STAMPED,
                                           TS.hash_rihs01(STAMPED))
    assert ros2.subscription_of(token.replace("/MS/", "/MP/")) is None
    options = AgentOptions("r1", drive="ros2:/tb1", pose_source="odom",
                           cmd_topic="diff_drive_controller/cmd_vel",
                           odom_topic="/tb1/diff_drive_controller/odom",
                           cmd_type="twist_stamped", cmd_frame="tb1/base_link")
    assert options.base_topics() == ros2.BaseTopics(
        "diff_drive_controller/cmd_vel", "/tb1/diff_drive_controller/odom", "twist_stamped",
        "tb1/base_link")


@pytest.mark.parametrize(("field", "value"), [
    ("cmd_topic", "cmd vel"), ("cmd_topic", "diff_drive_controller//cmd_vel"),
    ("cmd_topic", "cmd_vel/"), ("cmd_topic", "~/cmd_vel"),
    ("odom_topic", "2odom"), ("odom_topic", ""),
])
def test_a_bad_topic_name_is_named(field: str, value: str) -> None:
    flag = "--" + field.replace("_", "-")
    assert_refused({field: value}, f"{flag} {value!r}: expected a ROS topic name")


@pytest.mark.parametrize(("field", "value", "said"), [
    ("odom_topic", "/tb1/cmd_vel", "both are /tb1/cmd_vel; expected two topics"),
    ("cmd_type", "stamped", "--cmd-type stamped: expected one of auto, twist, twist_stamped"),
    ("cmd_frame", "/base_link", "--cmd-frame '/base_link': expected a frame id"),
])
def test_a_bad_topic_pair_type_or_frame_is_named(field: str, value: str, said: str) -> None:
    assert_refused({field: value}, said)


def assert_refused(kwargs: dict[str, Any], said: str) -> None:
    """A ROS 2 agent's options with ``kwargs`` are refused in one line that says ``said``."""
    with pytest.raises(ValueError) as err:
        AgentOptions("r1", drive="ros2:/tb1", pose_source="odom", **kwargs)
    assert said in str(err.value) and "\n" not in str(err.value)


def test_a_bad_topic_or_type_on_the_command_line_is_one_line_and_exit_2() -> None:
    for args, said in (
            (["agent", "--id", "r1", "--drive", "ros2:/tb1", "--cmd-topic", "a//b"],
             "--cmd-topic 'a//b'"),
            (["ros2-robot", "--odom-topic", "2odom"], "--odom-topic '2odom'"),
            (["ros2-robot", "--cmd-type", "auto"], "--cmd-type auto: expected one of twist, "
             "twist_stamped")):
        proc = clickswarm(*args, stderr=subprocess.PIPE, text=True)
        try:
            _, err = proc.communicate(timeout=30)
        finally:
            stop_process(proc)
        assert proc.returncode == 2 and said in err and "Traceback" not in err, err
        assert len(err.strip().splitlines()) == 1, err


def test_the_command_type_is_the_one_the_base_subscribes_with() -> None:
    h, topic = TS.hash_rihs01, "/tb1/cmd_vel"
    string = ("std_msgs/msg/String", h("std_msgs/msg/String"))
    assert ros2.command_type_of(topic, [(STAMPED, h(STAMPED))]) == STAMPED
    assert ros2.command_type_of(topic, [(TWIST, h(TWIST)), string]) == TWIST  # and a logger
    for found, said in (
            ([string], "the base subscribes to /tb1/cmd_vel as std_msgs/msg/String; "
             f"clickswarm drives a base by {TWIST} or {STAMPED}"),
            ([(TWIST, h(TWIST)), (STAMPED, h(STAMPED))], f"both {TWIST} and {STAMPED}"),
            ([(STAMPED, "RIHS01_00")], f"as {STAMPED} with type hash RIHS01_00")):
        with pytest.raises(ros2.CommandTypeError) as err:
            ros2.command_type_of(topic, found)
        assert said in str(err.value)


# ---- the command type on the wire ------------------------------------------------------------

def _position(payload: bytes) -> tuple[float, float, float, float]:
    m = TS.deserialize_cdr(payload, ODOM)
    return (m.pose.pose.position.x, m.pose.pose.position.y, m.twist.twist.linear.x,
            m.twist.twist.angular.z)


def test_agent_on_auto_drives_a_twist_stamped_base_and_a_twist_base(router: str,
                                                                   tmp_path: Path) -> None:
    """r1 is a Jazzy ros2_control base (TwistStamped only, diff_drive_controller/ topics),
    r2 a Humble one (Twist): each agent finds the type from its base's subscription token,
    the bases move, and each took only commands of its own type."""
    common = ["--config", "close", "--connect", router]
    stats = {r: tmp_path / f"{r}.json" for r in ("r1", "r2")}
    base_args = {"r1": ["--cmd-type", "twist_stamped", *DDC], "r2": []}
    agent_args = {"r1": DDC, "r2": []}
    topic = {"r1": "r1/diff_drive_controller/", "r2": "r2/"}
    procs = [clickswarm("ros2-robot", "--namespace", f"/{r}", "--robot", r, *base_args[r],
                        "--stats", str(stats[r]), *common) for r in ("r1", "r2")]
    bases = list(procs)
    try:
        with session_on(router) as watcher:
            odom = {r: Samples(watcher, f"0/{topic[r]}odom/**") for r in ("r1", "r2")}
            cmd = {r: Samples(watcher, f"0/{topic[r]}cmd_vel/**") for r in ("r1", "r2")}
            procs.append(clickswarm("world", "--mode", "realtime", "--referee", "pose",
                                    "--max-sim-time", "120", *common))
            agents = [clickswarm("-v", "agent", "--id", r, "--drive", f"ros2:/{r}",
                                 *agent_args[r], *common, stderr=subprocess.PIPE, text=True)
                      for r in ("r1", "r2")]
            procs += agents
            ups = {r: Lines(a.stderr).wait_for(
                rf"{r} up: drive ros2:/{r} \((\w+) on (\S+)\), pose odom, policy none$", 30)
                for r, a in zip(("r1", "r2"), agents)}

            def moved(r: str) -> bool:
                items = odom[r].snapshot()
                return bool(items) and math.hypot(*_position(items[-1][2])[:2]) > 0.05

            assert wait_until(lambda: moved("r1") and moved("r2"), 30.0)
            for proc in agents:  # each sends its zero command as it goes
                stop_process(proc)
            keys = {r: {k for _, k, _, _ in cmd[r].snapshot()} for r in ("r1", "r2")}
        for proc in bases:
            stop_process(proc)
    finally:
        for proc in procs:
            stop_process(proc)
    assert [p.returncode for p in agents + bases] == [0, 0, 0, 0]
    assert ups["r1"].groups() == ("TwistStamped", "/r1/diff_drive_controller/cmd_vel")
    assert ups["r2"].groups() == ("Twist", "/r2/cmd_vel")
    assert keys["r1"] == {"0/r1/diff_drive_controller/cmd_vel/"
                          f"geometry_msgs::msg::dds_::TwistStamped_/{TS.hash_rihs01(STAMPED)}"}
    assert keys["r2"] == {f"0/r2/cmd_vel/geometry_msgs::msg::dds_::Twist_/{TS.hash_rihs01(TWIST)}"}
    counts = {r: json.loads(stats[r].read_text()) for r in ("r1", "r2")}
    for r, msgtype, cmd_topic in (("r1", STAMPED, "/r1/diff_drive_controller/cmd_vel"),
                                  ("r2", TWIST, "/r2/cmd_vel")):
        c = counts[r]
        assert (c["cmd_type"], c["cmd_topic"]) == (msgtype, cmd_topic)
        assert c["commands"] >= 5 and c["other_type"] == 0 and c["dropped"] == 0, c
        assert math.hypot(c["x_m"], c["y_m"]) > 0.05, c


def matched(pub: zenoh.Publisher) -> bool:
    """Whether a subscriber matches ``pub`` (zenoh's stub says a bool; it is a
    MatchingStatus)."""
    return bool(pub.matching_status.matching)  # type: ignore[attr-defined]


def test_a_stand_in_counts_commands_of_the_other_type_and_never_acts_on_them(
        router: str, tmp_path: Path) -> None:
    """A TwistStamped base advertises only TwistStamped; Twists on its topic (another data
    key) are counted and leave it standing, a malformed one is dropped; a TwistStamped
    turns it."""
    stats = tmp_path / "tb1.json"
    wire = ros2.Wire("rmw_zenoh", 0, "/tb1")
    base = clickswarm("-v", "ros2-robot", "--namespace", "/tb1", "--cmd-type", "twist_stamped",
                      *DDC, "--stats", str(stats), "--connect", router,
                      stderr=subprocess.PIPE, text=True)
    try:
        Lines(base.stderr).wait_for(r"ros2-robot /tb1 up .*TwistStamped on "
                                    r"/tb1/diff_drive_controller/cmd_vel", 30)
        with session_on(router) as s:
            tokens = [str(r.ok.key_expr).split("/") for r in s.liveliness().get(
                "@ros2_lv/0/**", timeout=2.0) if r.ok is not None]
            odom = Samples(s, "0/tb1/diff_drive_controller/odom/**")
            pubs = {t: s.declare_publisher(wire.data_key("diff_drive_controller/cmd_vel", t))
                    for t in (TWIST, STAMPED)}
            assert wait_until(lambda: all(matched(p) for p in pubs.values()), 10.0)
            gid = ros2.gid("test")
            for seq in range(1, 6):
                pubs[TWIST].put(ros2.encode(ros2.twist(0.12, 0.0), TWIST),
                                attachment=ros2.attachment(seq, time.time_ns(), gid))
            pubs[TWIST].put(b"\x00\x01\x00\x00", attachment=ros2.attachment(6, 0, gid))
            n = len(odom.snapshot())
            assert wait_until(lambda: len(odom.snapshot()) >= n + 15, 5.0)  # half a second
            standing = [_position(p) for _, _, p, _ in odom.snapshot()[n:]]
            pubs[STAMPED].put(ros2.encode(ros2.twist_stamped(0.0, 1.0, time.time_ns()),
                                          STAMPED),
                              attachment=ros2.attachment(7, time.time_ns(), gid))
            assert wait_until(lambda: _position(odom.snapshot()[-1][2])[3] > 0.0, 5.0)
        stop_process(base)
    finally:
        stop_process(base)
    assert base.returncode == 0
    assert all(p == (0.0, 0.0, 0.0, 0.0) for p in standing), standing
    counts = json.loads(stats.read_text())
    assert (counts["commands"], counts["other_type"], counts["dropped"]) == (1, 5, 1), counts
    mine = [t for t in tokens if "diff_drive_base" in t and t[5] in ("MP", "MS")]
    assert sorted((t[5], t[9], t[10]) for t in mine) == [
        ("MP", "%tb1%diff_drive_controller%odom", "nav_msgs::msg::dds_::Odometry_"),
        ("MS", "%tb1%diff_drive_controller%cmd_vel", "geometry_msgs::msg::dds_::TwistStamped_")]


def test_an_independent_twist_stamped_subscriber_gets_the_agents_commands(router: str,
                                                                          sdk) -> None:
    """zenoh-ros2-sdk's TwistStamped subscription on /tb1/diff_drive_controller/cmd_vel is
    all the agent on auto has to find the type by; it decodes the command the agent sends
    as it stops: stamped with the wall time, frame base_link."""
    z, host, port = sdk
    got: list[tuple[int, Any]] = []
    lock = threading.Lock()

    def on_command(msg) -> None:
        with lock:
            got.append((time.time_ns(), msg))

    sub = z.ROS2Subscriber("/tb1/diff_drive_controller/cmd_vel", STAMPED, on_command,
                           node_name="diff_drive_controller", namespace="/tb1",
                           router_ip=host, router_port=port)
    assert sub.type_hash == TS.hash_rihs01(STAMPED)
    stop = threading.Event()
    with session_on(router) as s:
        node = ros2.Node(s, ros2.Wire("rmw_zenoh", 0, "/tb1"), "odometry")
        odom = node.publisher("diff_drive_controller/odom", ODOM)

        def serve_odometry() -> None:
            while not stop.wait(1 / 30):
                odom.put(ros2.odometry(time.time_ns(), 0.0, 0.0, 0.0, 0.0, 0.0))

        server = threading.Thread(target=serve_odometry, daemon=True)
        server.start()
        agent = clickswarm("-v", "agent", "--id", "r1", "--drive", "ros2:/tb1", *DDC,
                           "--connect", router, stderr=subprocess.PIPE, text=True)
        try:
            Lines(agent.stderr).wait_for(r"r1 up: drive ros2:/tb1 \(TwistStamped on "
                                         r"/tb1/diff_drive_controller/cmd_vel\)", 30)
            info = z.get_topic_info("/tb1/diff_drive_controller/cmd_vel", router_ip=host,
                                    router_port=port, verbose=True)
            t0 = time.time_ns()
            agent.send_signal(signal.SIGTERM)
            assert agent.wait(10) == 0
            t1 = time.time_ns()
            assert wait_until(lambda: len(got) > 0, 5.0)
        finally:
            stop_process(agent)
            stop.set()
            server.join(2)
            node.close()
    assert info.topic_types == [STAMPED]
    assert ("clickswarm_agent_r1", "/tb1") in {(e.node_name, e.node_namespace)
                                              for e in info.publishers}
    [(arrived, msg)] = got  # no game: the one command is the zero it stops the base with
    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    assert t0 <= stamp <= t1 and 0 <= arrived - stamp < 500_000_000
    assert msg.header.frame_id == "base_link"
    assert (msg.twist.linear.x, msg.twist.angular.z) == (0.0, 0.0)


def test_a_base_subscribing_with_another_type_is_named_and_exit_2(router: str) -> None:
    with session_on(router) as s:
        node = ros2.Node(s, ros2.Wire("rmw_zenoh", 0, "/tb1"), "diff_drive_base")
        node.token("MS", "cmd_vel", "std_msgs/msg/String", ros2.QoS())
        try:
            proc = clickswarm("agent", "--id", "r1", "--drive", "ros2:/tb1", "--connect",
                              router, stderr=subprocess.PIPE, text=True)
            try:
                _, err = proc.communicate(timeout=30)
            finally:
                stop_process(proc)
        finally:
            node.close()
    assert proc.returncode == 2 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert "/tb1/cmd_vel as std_msgs/msg/String" in err


def test_no_subscription_on_the_command_topic_names_the_key_and_types(router: str) -> None:
    """The base is up (odometry on /tb1/odom) but nothing subscribes to the command topic
    the agent was given."""
    base = clickswarm("-v", "ros2-robot", "--namespace", "/tb1", "--connect", router,
                      stderr=subprocess.PIPE, text=True)
    try:
        Lines(base.stderr).wait_for("ros2-robot /tb1 up", 30)
        proc = clickswarm("agent", "--id", "r1", "--drive", "ros2:/tb1", "--cmd-topic",
                          "wrong/cmd_vel", "--connect", router, stderr=subprocess.PIPE,
                          text=True)
        try:
            _, err = proc.communicate(timeout=30)
        finally:
            stop_process(proc)
    finally:
        stop_process(base)
    assert proc.returncode == 2 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert "no subscription to /tb1/wrong/cmd_vel within 5 s" in err
    assert "@ros2_lv/0/*/*/*/MS/*/*/*/%tb1%wrong%cmd_vel/*/*/*" in err
    assert f"{TWIST} or {STAMPED}" in err


def test_up_lines_and_auto_on_the_bridge_wire(router: str) -> None:
    """One INFO line says what an agent drives; on the bridge wire auto sends Twist and says
    how to send TwistStamped."""
    sim = clickswarm("-v", "agent", "--id", "r1", "--policy", "fixed", "--connect", router,
                     stderr=subprocess.PIPE, text=True)
    base = clickswarm("-v", "ros2-robot", "--namespace", "/tb1", "--ros2-wire", "bridge",
                      "--connect", router, stderr=subprocess.PIPE, text=True)
    procs = [sim, base]
    try:
        sim_err = Lines(sim.stderr)
        sim_err.wait_for(r"r1 up: drive sim, pose sim, policy fixed$", 30)
        Lines(base.stderr).wait_for("ros2-robot /tb1 up", 30)
        agent = clickswarm("-v", "agent", "--id", "r1", "--drive", "ros2:/tb1", "--ros2-wire",
                           "bridge", "--connect", router, stderr=subprocess.PIPE, text=True)
        procs.append(agent)
        err = Lines(agent.stderr)
        err.wait_for(r"r1 up: drive ros2:/tb1 \(Twist on /tb1/cmd_vel\), pose odom, "
                     r"policy none$", 30)
    finally:
        for proc in procs:
            stop_process(proc)
    said = [line for line in err.seen if "bridge" in line]
    assert len(said) == 1 and "--cmd-type twist_stamped" in said[0] and TWIST in said[0], said
    assert sum(" up: " in line for line in err.seen + err.rest()) == 1
    assert sum(" up: " in line for line in sim_err.seen + sim_err.rest()) == 1


def test_a_base_that_comes_up_after_its_agent_is_found(router: str, tmp_path: Path) -> None:
    """The agent has asked and found no subscription; the base starts then, within the
    wait, and the agent finds its TwistStamped subscription as its token arrives."""
    stats = tmp_path / "tb1.json"
    agent = clickswarm("-vv", "agent", "--id", "r1", "--drive", "ros2:/tb1", "--connect",
                       router, stderr=subprocess.PIPE, text=True)
    procs = [agent]
    try:
        err = Lines(agent.stderr)
        err.wait_for(r"no subscription on @ros2_lv/0/\S+%tb1%cmd_vel/\S+ yet", 30)
        procs.append(clickswarm("ros2-robot", "--namespace", "/tb1", "--cmd-type",
                                "twist_stamped", "--stats", str(stats), "--connect", router))
        err.wait_for(r"r1 up: drive ros2:/tb1 \(TwistStamped on /tb1/cmd_vel\)", 30)
    finally:
        for proc in procs:
            stop_process(proc)
    assert [p.returncode for p in procs] == [0, 0]
    counts = json.loads(stats.read_text())
    assert (counts["commands"], counts["other_type"]) == (1, 0), counts  # its stop
