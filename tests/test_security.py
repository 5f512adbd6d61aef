"""zenoh user/password authentication through --zenoh-config: a session without
the right credentials can neither read the team's messages nor command a robot."""

from __future__ import annotations

import json
import threading
import time

import pytest
from conftest import clickswarm, free_port, stop_process, wait_port

from swarm import bus, messages


def _config(path, **usrpwd) -> str:
    path.write_text(json.dumps({"transport": {"auth": {"usrpwd": usrpwd}}}))
    return str(path)


def test_session_without_credentials_cannot_command_a_robot(tmp_path):
    users = tmp_path / "users.txt"
    users.write_text("robot:team-secret\noperator:op-secret\n")
    router_conf = _config(tmp_path / "router.json5", user="router", password="x",
                          dictionary_file=str(users))
    team_conf = _config(tmp_path / "robot.json5", user="robot", password="team-secret")
    wrong_conf = _config(tmp_path / "mallory.json5", user="operator", password="guess")
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = clickswarm("router", "--listen", endpoint, "--zenoh-config", router_conf)
    keys = bus.Keys()
    got: list[bytes] = []
    try:
        wait_port(port)
        with bus.open_session(bus.BusOptions(connect=(endpoint,), zenoh_config=team_conf)) as s:
            lock = threading.Lock()

            def on_cmd(sample) -> None:
                with lock:
                    got.append(sample.payload.to_bytes())

            sub = s.declare_subscriber(keys.robot("r1", "cmd"), on_cmd)
            time.sleep(0.3)
            intruder = messages.encode(messages.Command(op="pause", issued_by="mallory",
                                                        t_s=0.0, robot="r1"))
            for conf in (None, wrong_conf):
                with pytest.raises(ConnectionError):
                    with bus.open_session(bus.BusOptions(connect=(endpoint,),
                                                         zenoh_config=conf)) as m:
                        m.put(keys.robot("r1", "cmd"), intruder)
            legit = messages.encode(messages.Command(op="pause", issued_by="operator:web",
                                                     t_s=0.0, robot="r1"))
            s.put(keys.robot("r1", "cmd"), legit)
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and not got:
                time.sleep(0.05)
            del sub
    finally:
        stop_process(router)
    assert got == [legit], "only the authenticated session's command arrives"
