"""The bus's access control through --zenoh-config: with user/password
authentication or TLS, a session without the right credentials (or the team's CA)
can neither read the team's messages nor command a robot."""

from __future__ import annotations

import json
import shutil
import subprocess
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


def test_host_router_joins_the_main_one_only_with_the_team_credentials(tmp_path):
    """The README's router per host: one router.json5 (the team's user, the dictionary)
    for every router; a host router with a wrong password carries nothing across."""
    users = tmp_path / "users.txt"
    users.write_text("robot:team-secret\noperator:op-secret\n")
    router_conf = _config(tmp_path / "router.json5", user="robot", password="team-secret",
                          dictionary_file=str(users))
    wrong_conf = _config(tmp_path / "wrong.json5", user="robot", password="guess",
                         dictionary_file=str(users))
    team_conf = _config(tmp_path / "team.json5", user="robot", password="team-secret")
    main, good, bad = (free_port() for _ in range(3))
    procs = [clickswarm("router", "--listen", f"tcp/127.0.0.1:{main}", "--zenoh-config",
                        router_conf)]
    got: list[str] = []
    try:
        wait_port(main)
        for port, conf in ((good, router_conf), (bad, wrong_conf)):
            procs.append(clickswarm("router", "--listen", f"tcp/127.0.0.1:{port}", "--connect",
                                    f"tcp/127.0.0.1:{main}", "--zenoh-config", conf))
            wait_port(port)
        far = bus.BusOptions(connect=(f"tcp/127.0.0.1:{main}",), zenoh_config=team_conf)
        with bus.open_session(far) as s:
            sub = s.declare_subscriber("clickswarm/**",
                                       lambda sample: got.append(str(sample.key_expr)))
            time.sleep(1.0)
            for port in (good, bad):
                with bus.open_session(bus.BusOptions(connect=(f"tcp/127.0.0.1:{port}",),
                                                     zenoh_config=team_conf)) as local:
                    time.sleep(0.5)
                    for _ in range(5):
                        local.put(f"clickswarm/default/from/{port}", b"{}")
                        time.sleep(0.05)
            time.sleep(0.5)
            del sub
    finally:
        for proc in reversed(procs):
            stop_process(proc)
    assert set(got) == {f"clickswarm/default/from/{good}"}, got


def _openssl(*args: str, cwd) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def _certificates(tmp_path, name: str) -> tuple[str, str, str]:
    """A CA and a router certificate it signs (for localhost and 127.0.0.1)."""
    d = tmp_path / name
    d.mkdir()
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj",
             f"/CN={name} CA", "-keyout", "ca.key", "-out", "ca.crt", cwd=d)
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=localhost",
             "-keyout", "router.key", "-out", "router.csr", cwd=d)
    (d / "san.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    _openssl("x509", "-req", "-in", "router.csr", "-CA", "ca.crt", "-CAkey", "ca.key",
             "-CAcreateserial", "-days", "2", "-extfile", "san.ext", "-out", "router.crt", cwd=d)
    return str(d / "ca.crt"), str(d / "router.key"), str(d / "router.crt")


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")
def test_tls_bus_carries_the_game_and_refuses_a_client_without_the_ca(tmp_path):
    ca, key, cert = _certificates(tmp_path, "team")
    other_ca, _, _ = _certificates(tmp_path, "other")
    router_conf = tmp_path / "router.json5"
    router_conf.write_text(json.dumps({"transport": {"link": {"tls": {
        "listen_private_key": key, "listen_certificate": cert}}}}))
    client_conf = tmp_path / "client.json5"
    client_conf.write_text(json.dumps({"transport": {"link": {"tls": {
        "root_ca_certificate": ca}}}}))
    stranger_conf = tmp_path / "stranger.json5"
    stranger_conf.write_text(json.dumps({"transport": {"link": {"tls": {
        "root_ca_certificate": other_ca}}}}))
    port = free_port()
    endpoint = f"tls/localhost:{port}"
    router = clickswarm("router", "--listen", f"tls/127.0.0.1:{port}",
                        "--zenoh-config", str(router_conf))
    keys = bus.Keys()
    pose = messages.Pose(robot="r1", seq=1, t_s=0.1, x_m=1.0, y_m=2.0, yaw_rad=0.0,
                         vx_mps=0.0, vy_mps=0.0, source="sim")
    try:
        wait_port(port)
        team = bus.BusOptions(connect=(endpoint,), zenoh_config=str(client_conf))
        with bus.open_session(team) as a, bus.open_session(team) as b:
            inbox = bus.Inbox(a)
            inbox.subscribe(keys.robot("*", "pose"))
            time.sleep(0.3)
            bus.Publishers(b, [keys.robot("r1", "pose")]).put(keys.robot("r1", "pose"),
                                                               messages.encode(pose))
            got = inbox.get(timeout=5.0)
            inbox.close()
            for conf in (None, str(stranger_conf)):  # Mozilla's roots, or another CA
                with pytest.raises(ConnectionError):
                    with bus.open_session(bus.BusOptions(connect=(endpoint,),
                                                         zenoh_config=conf)):
                        pass
    finally:
        stop_process(router)
    assert got is not None and messages.decode(messages.Pose, got[2]) == pose


@pytest.mark.parametrize(("listen", "config", "warned"), [
    ([], {}, False),  # the default: tcp/127.0.0.1:7447
    (["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tls/localhost:7447"], {}, False),
    (["tcp/0.0.0.0:7447"], {}, True),
    (["tcp/192.168.1.20:7447"], {}, True),
    (["tcp/0.0.0.0:7447"], {"transport": {"auth": {"usrpwd": {
        "user": "router", "password": "x", "dictionary_file": "users.txt"}}}}, False),
    (["tls/0.0.0.0:7447"], {"transport": {"link": {"tls": {"enable_mtls": True}}}}, False),
    (["tls/0.0.0.0:7447"], {}, True),  # encrypted, but anyone may connect
    ([], {"listen": {"endpoints": ["tcp/0.0.0.0:7447"]}}, True),  # in the config file
])
def test_router_warns_when_open_to_other_hosts(tmp_path, listen, config, warned):
    path = tmp_path / "router.json5"
    path.write_text(json.dumps(config))
    options = bus.BusOptions(listen=tuple(listen), zenoh_config=str(path) if config else None)
    warning = bus.exposure_warning(bus.make_config(options, mode="router"))
    assert (warning is not None) == warned, warning
    if warned:
        assert "command its robots" in warning
