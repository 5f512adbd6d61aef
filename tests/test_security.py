"""The bus's access control through --zenoh-config: with user/password
authentication or TLS, a session without the right credentials (or the team's CA)
can neither read the team's messages nor command a robot; ``play`` and ``study``
join such a bus with the file, and a session it refuses says so."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import re
import shutil
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from conftest import Lines, clickswarm, free_port, stop_process, wait_for, wait_matched, wait_port

from swarm import bus, messages
from swarm.recording import reader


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
    team = bus.BusOptions(connect=(endpoint,), zenoh_config=team_conf)
    try:
        wait_port(port)
        with bus.open_session(team) as robot, bus.open_session(team) as operator:
            lock = threading.Lock()

            def on_cmd(sample) -> None:
                with lock:
                    got.append(sample.payload.to_bytes())

            sub = robot.declare_subscriber(keys.robot("r1", "cmd"), on_cmd)
            pub = operator.declare_publisher(keys.robot("r1", "cmd"))
            wait_matched(pub)  # the router routes the robot's commands: an intruder's would go
            intruder = messages.encode(messages.Command(op="pause", issued_by="mallory",
                                                        t_s=0.0, robot="r1"))
            for conf in (None, wrong_conf):
                with pytest.raises(ConnectionError):
                    with bus.open_session(bus.BusOptions(connect=(endpoint,),
                                                         zenoh_config=conf)) as m:
                        m.put(keys.robot("r1", "cmd"), intruder)
            legit = messages.encode(messages.Command(op="pause", issued_by="operator:web",
                                                     t_s=0.0, robot="r1"))
            pub.put(legit)
            wait_for(lambda: got, 5, "the authenticated session's command did not arrive")
            del sub
    finally:
        stop_process(router)
    assert got == [legit], "only the authenticated session's command arrives"


def test_host_router_joins_the_main_one_only_with_the_team_credentials(tmp_path):
    """The guide's router per host (docs/hosts.md):
    one router.json5 (the team's user, the dictionary)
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
        local = {port: bus.BusOptions(connect=(f"tcp/127.0.0.1:{port}",),
                                      zenoh_config=team_conf) for port in (good, bad)}
        with bus.open_session(far) as s, bus.open_session(local[good]) as near, \
                bus.open_session(local[bad]) as stray:
            sub = s.declare_subscriber("clickswarm/**",
                                       lambda sample: got.append(str(sample.key_expr)))
            pubs = {good: near.declare_publisher(f"clickswarm/default/from/{good}"),
                    bad: stray.declare_publisher(f"clickswarm/default/from/{bad}")}
            # the far subscriber's declaration crossed the good host router's link: one
            # that had joined the main router with the wrong password would have it too
            wait_matched(pubs[good])
            wait_for(lambda: bus.alive_ids(stray, bus.Keys(), "router", 0.5), 10,
                     "the bad host router's token did not reach its client")  # it is up
            assert not pubs[bad].matching_status.matching, "the bad host router joined"
            for port in (bad, good):  # the bad one's first: the good one's come after them
                for _ in range(5):
                    pubs[port].put(b"{}")
            wait_for(lambda: len(got) >= 5, 5, "the good host router's messages did not come")
            del sub
    finally:
        for proc in reversed(procs):
            stop_process(proc)
    assert got == [f"clickswarm/default/from/{good}"] * 5, got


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
            pubs = bus.Publishers(b, [keys.robot("r1", "pose")])
            wait_for(lambda: pubs.matching(keys.robot("r1", "pose")), 10,
                     "the inbox's subscription did not reach the publisher across TLS")
            pubs.put(keys.robot("r1", "pose"), messages.encode(pose))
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


# `play` and `study` on a bus that asks for credentials: they join it with --connect and
# --zenoh-config (every process they start gets both), and a session it refuses is one
# line before anything starts, not a child's crash nor "nothing answered there"

GAME = ("--config", "A", "--policy", "fixed", "--seed", "1")
REFUSED = "but refused the session: it asks for credentials (user/password or TLS); "


def _run(*args: str, timeout: float) -> subprocess.CompletedProcess:
    """``clickswarm ARGS`` to its end; zenoh's own log (RUST_LOG) off, so stderr is ours."""
    env = {k: v for k, v in os.environ.items() if k != "RUST_LOG"}
    return subprocess.run([sys.executable, "-m", "clickswarm", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


def _usrpwd_files(folder) -> tuple[str, str, str]:
    """The guide's files (docs/hosts.md):
    router.json5 (the team's user and the dictionary), team.json5
    (the team's user), and a wrong password."""
    users = folder / "users.txt"
    users.write_text("robot:team-secret\noperator:op-secret\n")
    return (_config(folder / "router.json5", user="robot", password="team-secret",
                    dictionary_file=str(users)),
            _config(folder / "team.json5", user="robot", password="team-secret"),
            _config(folder / "wrong.json5", user="robot", password="guess"))


@dataclass(frozen=True)
class GuardedBus:
    endpoint: str  # what clients connect to
    client: str  # the configuration that gets a client in
    wrong: str  # one that does not


@contextlib.contextmanager
def _router(listen: str, port: int, conf: str) -> Iterator[None]:
    proc = clickswarm("router", "--listen", listen, "--zenoh-config", conf)
    try:
        wait_port(port)
        yield
    finally:
        stop_process(proc)


@pytest.fixture(scope="module")
def usrpwd_bus(tmp_path_factory) -> Iterator[GuardedBus]:
    router_conf, team_conf, wrong_conf = _usrpwd_files(tmp_path_factory.mktemp("usrpwd"))
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    with _router(endpoint, port, router_conf):
        yield GuardedBus(endpoint, team_conf, wrong_conf)


@pytest.fixture(scope="module")
def tls_bus(tmp_path_factory) -> Iterator[GuardedBus]:
    if shutil.which("openssl") is None:
        pytest.skip("needs the openssl command")
    folder = tmp_path_factory.mktemp("tls")
    ca, key, cert = _certificates(folder, "team")
    other_ca, _, _ = _certificates(folder, "other")
    confs = {}
    for name, tls in (("router", {"listen_private_key": key, "listen_certificate": cert}),
                      ("client", {"root_ca_certificate": ca}),
                      ("stranger", {"root_ca_certificate": other_ca})):
        confs[name] = folder / f"{name}.json5"
        confs[name].write_text(json.dumps({"transport": {"link": {"tls": tls}}}))
    port = free_port()
    with _router(f"tls/127.0.0.1:{port}", port, str(confs["router"])):
        yield GuardedBus(f"tls/localhost:{port}", str(confs["client"]), str(confs["stranger"]))


@pytest.fixture(params=["usrpwd", "tls"])
def guarded_bus(request) -> GuardedBus:
    """A router that asks for credentials: user/password, or TLS (the team's CA)."""
    return request.getfixturevalue(f"{request.param}_bus")


def test_play_joins_a_bus_that_asks_for_credentials(guarded_bus):
    done = _run("play", "--connect", guarded_bus.endpoint, "--zenoh-config", guarded_bus.client,
                *GAME, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "mission complete" in done.stdout.splitlines()[0], done.stdout


@pytest.mark.parametrize("command", ["play", "study"])
@pytest.mark.parametrize("credentials", ["none", "wrong"])
def test_a_refused_session_is_one_line_that_names_the_way_in(guarded_bus, command, credentials,
                                                             tmp_path):
    flags = [*GAME] if command == "play" else ["--player", "alice", "--out", str(tmp_path / "s")]
    if credentials == "wrong":
        flags += ["--zenoh-config", guarded_bus.wrong]
    refused = _run(command, "--connect", guarded_bus.endpoint, *flags, timeout=15)
    assert refused.returncode == 2
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1, lines  # no child started, no zenoh source line
    where = guarded_bus.endpoint
    assert lines[0].startswith(f"clickswarm {command}: error: cannot open a zenoh client "
                               f"session ({where}): a router answered at {where} {REFUSED}")
    given = ("give them with --zenoh-config FILE" if credentials == "none" else
             f"--zenoh-config {guarded_bus.wrong} does not give ones it takes")
    assert given in lines[0]
    assert not (tmp_path / "s").exists()


def test_play_where_nothing_listens_says_nothing_answered():
    port = free_port()
    done = _run("play", "--connect", f"tcp/127.0.0.1:{port}", *GAME, timeout=15)
    assert done.returncode == 2
    assert done.stderr.strip() == (
        f"clickswarm play: error: cannot open a zenoh client session (tcp/127.0.0.1:{port}): "
        "nothing answered there (start one with `clickswarm router`, or give the game's bus "
        "with --connect: `play` prints it)")


def test_play_with_a_bus_of_its_own_makes_the_world_a_router_of_that_file(tmp_path):
    """The world, the game's router, takes the dictionary of the usrpwd file it is given:
    a session with the team's user gets in and hears the clock, one without is refused."""
    router_conf, team_conf, _ = _usrpwd_files(tmp_path)
    proc = clickswarm("play", "--zenoh-config", router_conf, *GAME, "--mode", "realtime",
                      "--speed", "4", stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    said, err = Lines(proc.stdout), Lines(proc.stderr)
    try:
        line = err.wait_for(r"^clickswarm: bus (\S+) session default \(listen in: .* "
                            r"--zenoh-config (\S+)\)$", 60.0)
        endpoint = line[1]
        assert line[2] == router_conf  # a client of the file's user/password gets in
        # refused in zenoh's 5 s connect time-out: the game (10 s at speed 4) goes on
        with pytest.raises(ConnectionError,
                           match=re.escape(f"a router answered at {endpoint} {REFUSED}")):
            bus.probe_session(bus.BusOptions(connect=(endpoint,)))
        keys = bus.Keys()
        with bus.open_session(bus.BusOptions(connect=(endpoint,), zenoh_config=team_conf)) as s:
            inbox = bus.Inbox(s)
            inbox.subscribe(keys.clock)
            tick = inbox.get(timeout=30.0)
            inbox.close()
        assert proc.wait(120) == 0, err.rest()
    finally:
        stop_process(proc)
    assert tick is not None and tick[1] == keys.clock
    assert "mission complete" in said.rest()[0]


def test_study_takes_the_bus_flags_of_play():
    from clickswarm import cli

    args = cli.build_parser().parse_args(["study", "--player", "alice", "--connect",
                                          "tls/lab:7447", "--zenoh-config", "team.json5"])
    assert (args.connect, args.zenoh_config) == ("tls/lab:7447", "team.json5")


def test_a_study_on_a_bus_that_asks_for_credentials_records_its_game(usrpwd_bus, tmp_path):
    """Every process of the study joins with the file: the console (else no page), the world,
    the agents and the recorder (else no game, no recording)."""
    out = tmp_path / "study"
    proc = clickswarm("study", "--player", "alice", "--games", "1", "--configs", "intersect",
                      "--speed", "10", "--max-sim-time", "60", "--port", str(free_port()),
                      "--out", str(out), "--connect", usrpwd_bus.endpoint, "--zenoh-config",
                      usrpwd_bus.client, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                      text=True)
    said, err = Lines(proc.stdout), Lines(proc.stderr)
    try:
        url = said.wait_for(r"open (http://127\.0\.0\.1:\d+)/", 60.0)[1]
        notice = asyncio.run(_press_start(url))
        assert notice == {"type": "notice", "text": "game 1 of 1 is starting"}
        line = said.wait_for(r"^game 1 of 1 \(intersect\): mission .* -> (\S+)$", 90.0)
        assert proc.wait(60) == 1, err.rest()  # a game without a click: nothing to mine
    finally:
        stop_process(proc)
    assert "nothing mined" in said.rest()[-1]
    recording = out / "alice" / "intersect-1.rrd"
    assert line[1] == str(recording)
    states = [m for _, m in reader.read_messages(recording) if isinstance(m, messages.RobotState)]
    assert {s.robot for s in states} == {"r1", "r2"}


async def _press_start(url: str) -> dict:
    """The page's start button, through the console's WebSocket; the console's answer."""
    import aiohttp

    async with aiohttp.ClientSession() as http:
        async with http.ws_connect(url + "/ws", headers={"Origin": url}) as ws:
            await ws.send_json({"type": "start"})
            while True:  # the hello and the updates come first
                reply = await ws.receive_json(timeout=10)
                if reply.get("type") == "notice":
                    return reply
