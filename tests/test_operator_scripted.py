"""A scripted operator on the bus: the test plays world and agents in lockstep."""

from __future__ import annotations

import math
import os
import queue
import subprocess
import sys
import threading
from pathlib import Path

import zenoh
from conftest import drive_straight

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "operator"))

from swarm_operator import scripted  # noqa: E402

from swarm import bus  # noqa: E402
from swarm.arena import TOP_SPEED_MPS  # noqa: E402
from swarm.messages import (  # noqa: E402
    Command,
    Event,
    OperatorStatus,
    Pose,
    RobotState,
    Tick,
    decode,
    encode,
)

ROOT = Path(__file__).resolve().parents[1]
DT_S = 0.1
GOALS = {"r1": (2.85, 1.25), "r2": (2.85, 0.35)}


def publish_robots(session, keys: bus.Keys, seq: int, pos: dict, paused: dict) -> None:
    for rid, (x, y) in pos.items():
        gx, gy = GOALS[rid]
        d = math.hypot(gx - x, gy - y) or 1.0
        v = 0.0 if paused[rid] else TOP_SPEED_MPS
        session.put(keys.robot(rid, "pose"), encode(Pose(
            robot=rid, seq=seq, t_s=seq * DT_S, x_m=x, y_m=y, yaw_rad=math.atan2(gy - y, gx - x),
            vx_mps=v * (gx - x) / d, vy_mps=v * (gy - y) / d, source="sim")))
        session.put(keys.robot(rid, "state"), encode(RobotState(
            robot=rid, seq=seq, t_s=seq * DT_S, mode="paused" if paused[rid] else "moving",
            paused_by="operator" if paused[rid] else "", policy="none", goal="p",
            remaining_m=d, wp_x_m=gx, wp_y_m=gy)))


def test_scripted_operator_follows_the_lockstep_contract(router: str) -> None:
    options = bus.BusOptions(connect=(router,), session="scripted")
    keys = bus.Keys("scripted")
    got: queue.Queue[tuple[str, bytes]] = queue.Queue()
    stop = threading.Event()
    with bus.open_session(options) as session:
        def on_sample(sample) -> None:  # one subscriber: samples keep their order
            key = keys.relative(str(sample.key_expr))
            if key.endswith("/cmd") or key.startswith("operator/"):
                got.put((key, sample.payload.to_bytes()))

        subs = [session.declare_subscriber(keys.all, on_sample)]
        worker = threading.Thread(target=scripted.main, args=(options, "ranger"),
                                  kwargs={"seed": 7, "stop": stop}, daemon=True)
        worker.start()
        try:
            assert _wait_alive(session, keys, "scripted-ranger")
            pos = {"r1": (1.95, 0.35), "r2": (1.95, 1.25)}
            paused = {"r1": False, "r2": False}
            seen: list[tuple[int, str, object]] = []
            closest = math.inf
            session.put(keys.event, b"{not json")  # malformed: counted, never fatal
            for seq in range(140):
                publish_robots(session, keys, seq, pos, paused)
                tick = Tick(seq=seq + 1, t_s=(seq + 1) * DT_S, dt_s=DT_S, mode="lockstep")
                session.put(keys.clock, encode(tick))
                status = None
                for _ in range(200):  # the barrier: wait for OperatorStatus seq+1
                    key, payload = got.get(timeout=5.0)
                    if key.endswith("/status"):
                        status = decode(OperatorStatus, payload)
                        seen.append((tick.seq, "status", status))
                        break
                    cmd = decode(Command, payload)
                    seen.append((tick.seq, "cmd", cmd))
                    paused[cmd.robot] = cmd.op == "pause"  # applied at the next tick
                assert status is not None and status.seq == tick.seq
                assert status.operator == "scripted-ranger"
                drive_straight(pos, GOALS, paused, DT_S)
                closest = min(closest, math.dist(pos["r1"], pos["r2"]))
            session.put(keys.event, encode(Event(kind="game_end", t_s=14.0)))
            worker.join(timeout=5.0)
            assert not worker.is_alive(), "the operator did not stop on game_end"
        finally:
            stop.set()
            worker.join(timeout=5.0)
            for sub in subs:
                sub.undeclare()
    cmds = [(k, m) for k, kind, m in seen if kind == "cmd"]
    assert [m.op for _, m in cmds][:2] == ["pause", "resume"]
    for k, m in cmds:
        assert m.issued_by == "scripted:ranger"
        assert m.t_s == k * DT_S  # sent on tick k, stamped with tick k
        assert m.view_t_s is not None and m.view_t_s < m.t_s
    statuses = [m for _, kind, m in seen if kind == "status"]
    assert [s.seq for s in statuses] == list(range(1, 141))
    assert statuses[-1].commands == len(cmds)
    assert statuses[-1].dropped >= 1
    assert closest > 0.12


def _wait_alive(session, keys: bus.Keys, ident: str) -> bool:
    """Whether the operator's liveliness token comes up within 10 s (a subscriber with
    history: the token if it is up already, or the moment it comes)."""
    up = threading.Event()
    key = keys.alive("operator", ident)
    sub = session.liveliness().declare_subscriber(
        key, lambda s: up.set() if s.kind == zenoh.SampleKind.PUT else None, history=True)
    try:
        return up.wait(10.0)
    finally:
        sub.undeclare()


def test_operator_help_lists_the_personas() -> None:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "operator"), str(ROOT)]))
    out = subprocess.run([sys.executable, "-m", "clickswarm", "operator", "--help"], env=env,
                         capture_output=True, text=True, timeout=60, check=True).stdout
    assert "scripted:ranger" in out and "scripted:header" in out
