"""The web console's server: page, WebSocket origin check, bus <-> page bridge."""

from __future__ import annotations

import asyncio
import os
import queue
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import aiohttp
import pytest
from conftest import free_port, stop_process, wait_port

from swarm import bus
from swarm.messages import Command, Pose, RobotState, Tick, decode, encode

ROOT = Path(__file__).resolve().parents[1]
SESSION = "webtest"


def console(router: str, port: int, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1",
               PYTHONPATH=os.pathsep.join([str(ROOT / "operator"), str(ROOT)]))
    return subprocess.Popen(
        [sys.executable, "-m", "clickswarm", "operator", "--port", str(port), "--connect",
         router, "--session", SESSION, "--config", "A", *extra],
        env=env, stdout=subprocess.PIPE, text=True)


@pytest.fixture
def web(router: str) -> Iterator[tuple[str, int]]:
    port = free_port()
    proc = console(router, port)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == f"http://127.0.0.1:{port}/"
        wait_port(port)
        yield router, port
    finally:
        stop_process(proc)
        assert proc.returncode == 0


def pose(rid: str, seq: int, x: float) -> bytes:
    return encode(Pose(robot=rid, seq=seq, t_s=seq * 0.1, x_m=x, y_m=0.3, yaw_rad=0.0,
                       vx_mps=0.12, vy_mps=0.0, source="sim"))


def state(rid: str, seq: int) -> bytes:
    return encode(RobotState(robot=rid, seq=seq, t_s=seq * 0.1, mode="moving", paused_by="",
                             policy="none", goal="p1", remaining_m=1.0, visited=["p2"]))


def test_websocket_from_another_origin_is_refused(web: tuple[str, int]) -> None:
    _, port = web

    async def attempt(origin: str | None) -> int:
        headers = {"Origin": origin} if origin else {}
        async with aiohttp.ClientSession() as http:
            try:
                async with http.ws_connect(f"http://127.0.0.1:{port}/ws", headers=headers):
                    return 101
            except aiohttp.WSServerHandshakeError as exc:
                return exc.status

    assert asyncio.run(attempt("http://evil.example")) == 403
    assert asyncio.run(attempt(f"http://127.0.0.1:{port + 1}")) == 403
    assert asyncio.run(attempt(None)) == 403
    assert asyncio.run(attempt(f"http://127.0.0.1:{port}")) == 101
    assert asyncio.run(attempt(f"http://localhost:{port}")) == 101


def test_page_and_bridge(web: tuple[str, int]) -> None:
    router, port = web
    keys = bus.Keys(SESSION)
    got: queue.Queue[tuple[str, bytes]] = queue.Queue()
    with bus.open_session(bus.BusOptions(connect=(router,))) as session:
        def on_sample(sample) -> None:  # one subscriber: samples keep their order
            key = keys.relative(str(sample.key_expr))
            if key.endswith("/cmd"):
                got.put((key, sample.payload.to_bytes()))

        sub = session.declare_subscriber(keys.all, on_sample)
        replies = asyncio.run(_play_page(session, keys, port))
        # gathered while subscribed: the last may still be on its way
        commands: list[tuple[str, Command]] = []
        deadline = time.monotonic() + 5.0
        while len(commands) < 3 and time.monotonic() < deadline:
            try:
                key, payload = got.get(timeout=0.5)
            except queue.Empty:
                continue
            commands.append((key, decode(Command, payload)))
        sub.undeclare()
    hello, first, updates, sent = replies
    assert hello["robots"] == ["r1", "r2", "r3"] and len(hello["points"]) == 8
    assert len(hello["arena"]["walls"]) == 14 and hello["mined"] is None
    assert first["type"] == "update"
    # 200 poses in a burst reach the page as a few coalesced updates with the latest pose
    assert 1 <= len(updates) <= 15, len(updates)
    assert updates[-1]["poses"]["r1"]["seq"] == 199
    assert "p2" in updates[-1]["visited"]
    notices = [r for r in sent if r["type"] == "notice"]
    assert [n["text"] for n in notices] == [
        "no mined policy: start the console with --mined FILE",
        "robot 'r9': not in this game"]
    assert [(k, c.op, c.robot, c.policy) for k, c in commands] == [
        ("robot/r2/cmd", "toggle", "r2", ""),
        ("fleet/cmd", "pause", "", ""),
        ("fleet/cmd", "set_policy", "", "fixed")]
    for _, c in commands:
        assert c.issued_by == "operator:web"
        assert c.t_s == pytest.approx(20.0)  # the latest world tick
        assert c.view_t_s == pytest.approx(19.9)


async def _play_page(session, keys: bus.Keys, port: int):
    url = f"http://127.0.0.1:{port}"
    async with aiohttp.ClientSession() as http:
        async with http.get(url + "/") as resp:
            assert resp.status == 200 and "<canvas" in await resp.text()
        for name in ("console.js", "console.css"):
            async with http.get(f"{url}/{name}") as resp:
                assert resp.status == 200
        async with http.get(url + "/../web.py") as resp:
            assert resp.status == 404
        async with http.ws_connect(url + "/ws", headers={"Origin": url}) as ws:
            hello = await ws.receive_json(timeout=5)
            first = await ws.receive_json(timeout=5)
            session.put(keys.robot("r1", "pose"), b"garbage")  # dropped, counted
            session.put(keys.robot("r1", "pose"), pose("r2", 0, 1.0))  # wrong key: dropped
            for seq in range(200):
                session.put(keys.robot("r1", "pose"), pose("r1", seq, 0.3 + seq * 0.001))
            session.put(keys.robot("r1", "state"), state("r1", 199))
            session.put(keys.clock, encode(Tick(seq=200, t_s=20.0, dt_s=0.1, mode="realtime")))
            updates: list[dict] = []
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:
                try:
                    msg = await ws.receive_json(timeout=0.5)
                except TimeoutError:
                    if updates and updates[-1]["tick"] is not None:
                        break
                    continue
                updates.append(msg)
            sent = []
            for action in ({"type": "click", "robot": "r2"}, {"type": "fleet", "op": "pause"},
                           {"type": "policy", "key": "m", "robot": "r1"},
                           {"type": "policy", "key": "f", "robot": ""},
                           {"type": "click", "robot": "r9"}):
                await ws.send_json({**action, "view_t_s": 19.9})
                for _ in range(50):  # skip updates broadcast meanwhile
                    reply = await ws.receive_json(timeout=5)
                    if reply["type"] != "update":
                        sent.append(reply)
                        break
    return hello, first, updates, sent


def test_console_knows_every_robot_of_a_larger_team(router: str) -> None:
    """``play --robots 5 --operator web`` passes ``--robots`` on: r4 and r5 are clickable."""
    port = free_port()
    proc = console(router, port, "--robots", "5")
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == f"http://127.0.0.1:{port}/"
        wait_port(port)

        async def hello() -> dict:
            url = f"http://127.0.0.1:{port}"
            async with aiohttp.ClientSession() as http:
                async with http.ws_connect(url + "/ws", headers={"Origin": url}) as ws:
                    return await ws.receive_json(timeout=5)

        assert asyncio.run(hello())["robots"] == ["r1", "r2", "r3", "r4", "r5"]
    finally:
        stop_process(proc)
    assert proc.returncode == 0


def test_console_keys_and_help_come_from_the_policy_registry(monkeypatch) -> None:
    """The page's hello lists every registered policy with its key and help (console.js
    builds its key map and "how to play" from it), and a key sets the policy it names: one
    added to the registry (a lab's, by entry point) is playable with no edit to the console."""
    from swarm_operator.web import Console

    from swarm import policies
    from swarm.arena import load_game

    console = Console(load_game("A"), bus.Keys(SESSION), mined="ranger.json")
    listed = console.hello()["policies"]
    assert [p["name"] for p in listed] == policies.names()
    assert {p["key"]: p["name"] for p in listed} == {
        "f": "fixed", "m": "mined", "n": "none", "o": "orca", "t": "ttc"}
    assert all(p["help"] for p in listed)
    for p in listed:
        _, cmd = console.command({"type": "policy", "key": p["key"].upper(), "robot": "r1"})
        assert cmd.policy == ("mined:ranger.json" if p["name"] == "mined" else p["name"])

    lab = policies.Entry("wait", lambda _arg: policies.make("none"), key="w",
                         help="a lab's own policy")
    with_lab = {**policies.registry(), "wait": lab}
    monkeypatch.setattr(policies, "registry", lambda: with_lab)
    assert {"key": "w", "name": "wait", "help": "a lab's own policy"} in \
        console.hello()["policies"]
    assert console.command({"type": "policy", "key": "w", "robot": ""})[1].policy == "wait"
    with pytest.raises(ValueError, match="expected one of f, m, n, o, t, w"):
        console.command({"type": "policy", "key": "x"})
