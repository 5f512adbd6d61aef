"""``clickswarm play``'s own lines and checks: the bus it started and how to listen in, the
console URL once it is served, flags checked before any process starts, and what a child
that stopped said."""

from __future__ import annotations

import json
import shlex
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator

import pytest
from conftest import Lines, free_port, stop_process

from swarm_launch.launch import PlayOptions, check

CLI = [sys.executable, "-m", "clickswarm"]


@pytest.fixture(scope="module")
def realtime_play() -> Iterator[tuple[subprocess.Popen, Lines, int]]:
    """A realtime game with the web console, in session 'listen'; stopped with Ctrl-C.
    At a fifth of real time its 15 s of game last 75 s: the tests listen in before it ends."""
    port = free_port()
    proc = subprocess.Popen([*CLI, "play", "--config", "intersect", "--mode", "realtime",
                             "--speed", "0.2", "--max-sim-time", "120", "--operator", "web",
                             "--port", str(port),
                             "--session", "listen"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        yield proc, Lines(proc.stderr), port
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) in (0, 130)  # (the game may have ended by now)
    finally:
        stop_process(proc)


def test_the_console_url_comes_once_the_page_is_served(realtime_play):
    _, lines, port = realtime_play
    url = lines.wait_for(r"^clickswarm: console at (\S+)$", 60.0, again=True)[1]
    assert url == f"http://127.0.0.1:{port}/"
    with urllib.request.urlopen(url, timeout=5) as reply:  # at once: no retry
        assert reply.status == 200 and b"<html" in reply.read().lower()


def test_the_bus_line_says_how_to_listen_in(realtime_play):
    _, lines, _ = realtime_play
    found = lines.wait_for(r"^clickswarm: bus (tcp/127\.0\.0\.1:\d+) session listen "
                           r"\(listen in: (clickswarm echo .*)\)$", 60.0, again=True)
    endpoint, command = found[1], shlex.split(found[2])
    assert command == ["clickswarm", "echo", "robot/*/state", "--connect", endpoint,
                       "--session", "listen"]
    echo = subprocess.run([*CLI, *command[1:], "--json", "--count", "6", "--duration", "30"],
                          capture_output=True, text=True, timeout=60)
    assert echo.returncode == 0, echo.stderr
    states = [json.loads(line) for line in echo.stdout.splitlines()]
    assert len(states) == 6 and {s["type"] for s in states} == {"RobotState"}
    assert {s["robot"] for s in states} == {"r1", "r2"}
    relay = subprocess.run([*CLI, "echo", "robot/*/@tick", *command[3:], "--json", "--count",
                            "4", "--duration", "30"], capture_output=True, text=True, timeout=60)
    assert relay.returncode == 0, relay.stderr
    ticks = [json.loads(line) for line in relay.stdout.splitlines()]
    assert len(ticks) == 4 and {t["type"] for t in ticks} == {"RobotTick"}
    listed = subprocess.run([*CLI, "list", *command[3:], "--duration", "1", "--json"],
                            capture_output=True, text=True, timeout=60)
    assert listed.returncode == 0, listed.stderr
    bus = json.loads(listed.stdout)
    assert {"alive/world/world", "alive/agent/r1", "alive/agent/r2",
            "alive/operator/web"} <= set(bus["alive"])
    assert bus["traffic"]["clock"] > 0
    assert not [k for k in bus["traffic"] if "@" in k]  # the relay is not under **


@pytest.mark.parametrize("flags, says", [
    ({"dt_s": -1.0}, "--dt -1.0: expected 0 < dt <= 1 s"),
    ({"speed": 0.0}, "--speed 0.0: expected 0 < speed <= 100"),
    ({"max_sim_time_s": -5.0}, "--max-sim-time -5.0: expected > 0"),
    ({"operator": "scripted:nobody"}, "--operator scripted:nobody: expected web or one of "
                                      "scripted:ranger, scripted:header"),
    ({"tracker": "camera:1"}, "--tracker 'camera:1': expected synthetic, video:PATH or device:N"),
    ({"tracker": "device:one"}, "--tracker device:one: expected device:N or device:N,N,..."),
    ({"tracker": "synthetic", "tracker_scale": 3.0}, "--tracker-scale 3.0: expected 0.2..1"),
    ({"policy": "r1=psychic"}, "policy 'psychic': unknown"),
    ({"record": "game.txt"}, "--record game.txt: expected a .rrd file name"),
    ({"operator": "web", "port": 70000}, "--port 70000: expected 1-65535"),
    ({"connect": "localhost:7447"}, "--connect localhost:7447: expected endpoints such as "
                                    "tcp/127.0.0.1:7447 (<protocol>/<address>:<port>)"),
    ({"zenoh_config": "no/such.json5"}, "zenoh config no/such.json5: no such file"),
    # play's own
    ({"speed": 2.0}, "--speed 2 in a lockstep game, which goes as fast as it can: --speed is "
                     "for --mode realtime"),
    ({"speed": 2.0, "mode": "lockstep"}, "--speed 2 in a lockstep game"),
    ({"operator": "web", "mode": "lockstep"}, "--operator web with --mode lockstep: the console "
                                              "is a person's, who plays on wall time; play "
                                              "with --mode realtime"),
    ({"viewer": "rerun"}, "--viewer rerun: expected spawn, web or a URL such as "
                          "rerun+http://127.0.0.1:9876/proxy"),
    ({"policy": "r1=ttc,*=fixed,*=none"}, "--policy 'r1=ttc,*=fixed,*=none': *=POLICY given 2 "
                                          "times; expected it once"),
    ({"policy": "r9=ttc,*=fixed"}, "--policy 'r9=ttc,*=fixed': 'r9=ttc' is not ROBOT=POLICY for "
                                   "a robot of this game (r1, r2)"),
    ({"policy": "r1=ttc,*=psychic"}, "policy 'psychic': unknown"),
])
def test_flags_only_a_child_checked_are_checked_first(flags, says):
    with pytest.raises(ValueError) as err:
        check(PlayOptions(config="intersect", **flags))
    assert str(err.value).startswith(says)


def test_the_web_console_plays_in_realtime_and_play_says_so(caplog):
    from clickswarm import cli
    from swarm_launch.launch import options_of

    def options(*flags: str) -> PlayOptions:
        return options_of(cli.build_parser("play").parse_args(["play", *flags]))

    with caplog.at_level("INFO", logger="swarm_launch.launch"):
        assert options("--operator", "web").mode == "realtime"
    assert [r.getMessage() for r in caplog.records] == [
        "--operator web plays in realtime (the console is a person's): --mode realtime"]
    caplog.clear()
    with caplog.at_level("INFO", logger="swarm_launch.launch"):
        assert options("--operator", "web", "--mode", "realtime").mode == "realtime"
        assert options("--operator", "scripted:ranger").mode == "lockstep"
    assert caplog.records == []  # asked for, or no console: nothing to say


def test_a_team_spec_with_a_star_gives_every_other_robot_its_policy():
    done = subprocess.run([*CLI, "play", "--config", "A", "--policy", "r1=ttc,*=fixed",
                           "--max-sim-time", "5", "--json", "-q"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert {r: v["policy"] for r, v in summary["robots"].items()} == {
        "r1": "ttc", "r2": "fixed", "r3": "fixed"}
    rows = done.stdout.splitlines()[2:5]  # the table a person reads, a row per robot
    assert [row.split()[2] for row in rows] == ["ttc", "fixed", "fixed"]


@pytest.mark.parametrize("flags, says", [
    (["--policy", "r1=ttc,*=psychic"], "policy 'psychic': unknown"),
    (["--operator", "web", "--mode", "lockstep"], "--operator web with --mode lockstep"),
    (["--speed", "3"], "--speed 3 in a lockstep game"),
    (["--viewer", "rerun"], "--viewer rerun: expected spawn, web or a URL"),
])
def test_a_bad_play_flag_is_one_line_and_exit_2_before_any_process(flags, says):
    done = subprocess.run([*CLI, "play", "--config", "A", *flags], capture_output=True,
                          text=True, timeout=60)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith(f"clickswarm play: error: {says}"), lines[0]


def test_a_zenoh_config_zenoh_cannot_read_is_one_line(tmp_path):
    bad = tmp_path / "team.json5"
    bad.write_text('{transport: {auth: {usrpwd: {user: "robot", pasword: "x"}}}}')
    with pytest.raises(ValueError) as err:
        check(PlayOptions(config="intersect", zenoh_config=str(bad)))
    assert str(err.value).startswith(f"zenoh config {bad}: line 1, column ")
    assert "unknown field `pasword`" in str(err.value) and "\n" not in str(err.value)


def test_router_is_the_old_name_of_connect():
    from clickswarm import cli

    for flag in ("--connect", "--router"):
        args = cli.build_parser("play").parse_args(["play", flag, "tcp/127.0.0.1:7447"])
        assert args.connect == "tcp/127.0.0.1:7447"


def test_a_console_port_in_use_is_refused_first():
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ValueError, match=f"--port {port}: 127.0.0.1:{port} is in use"):
            check(PlayOptions(config="intersect", operator="web", port=port))


def test_a_port_whose_last_connections_are_closing_is_free_as_the_server_finds_it():
    """A console closed after a game leaves its connections in TIME-WAIT for a minute;
    the server (aiohttp, SO_REUSEADDR) can listen there again at once, so play must
    not refuse the port."""
    import socket

    from swarm.localhost import port_problem

    with socket.socket() as server:
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as aiohttp's
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        client = socket.create_connection(("127.0.0.1", port))
        conn, _ = server.accept()
        conn.close()  # the server closes first: its side waits in TIME-WAIT
        client.recv(1)
        client.close()
    with socket.socket() as plain, pytest.raises(OSError):
        plain.bind(("127.0.0.1", port))  # what the old check did: refused
    assert port_problem(port) is None
    check(PlayOptions(config="intersect", operator="web", port=port))


def test_a_port_below_1024_says_it_needs_root():
    import os

    from swarm.localhost import port_problem

    if os.geteuid() == 0:
        pytest.skip("root may bind any port")
    assert "needs root" in (port_problem(80) or "")


def test_a_stopped_tracker_says_what_happened_not_a_time_out():
    from swarm.world import STARTUP_TIMEOUT_S

    start = time.monotonic()
    done = subprocess.run([*CLI, "play", "--config", "intersect", "--tracker", "device:99"],
                          capture_output=True, text=True, timeout=STARTUP_TIMEOUT_S + 30)
    took = time.monotonic() - start
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1] == (
        "clickswarm play: error: tracker exited with status 2: --source device:99: 1 devices "
        "for 6 cameras in the grid; every process stopped")
    assert "waited" not in done.stderr and "Traceback" not in done.stderr
    assert took < STARTUP_TIMEOUT_S  # it did not wait for the world to give up on it


def test_a_world_stopped_while_waiting_reports_no_time_out(caplog):
    from swarm import bus
    from swarm.arena import load_game
    from swarm.world import World, WorldOptions

    class Quiet:
        """An inbox where nothing comes; SIGTERM (from the launcher) comes while the world
        waits in it for the first time."""

        def __init__(self) -> None:
            self.gets = 0

        def get(self, timeout):
            self.gets += 1
            world.stop.set()

    options = WorldOptions(config="intersect", wait_for=("tracker",))
    quiet = Quiet()
    world = World(options, load_game("intersect"), bus.Keys(), lambda k, m: None, quiet)
    assert world.run() is None
    assert quiet.gets == 1  # it stopped at once, not at the end of its start-up time-out
    assert "waited" not in caplog.text


def test_a_team_of_one_has_no_closest_pair():
    out = subprocess.run([*CLI, "play", "--config", "A", "--robots", "1", "--seed", "3"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    first = out.stdout.splitlines()[0]
    assert "mission complete" in first and first.endswith("closest pair - (one robot)")


def test_no_bus_is_one_line_that_says_what_to_do():
    port = free_port()  # nothing listens there
    r = subprocess.run([*CLI, "echo", "clock", "--connect", f"tcp/127.0.0.1:{port}"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip() == (
        f"clickswarm echo: error: cannot open a zenoh client session (tcp/127.0.0.1:{port}): "
        "nothing answered there (start one with `clickswarm router`, or give the game's bus "
        "with --connect: `play` prints it)")


def test_a_router_on_a_port_in_use_names_it_without_zenohs_source_lines():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        r = subprocess.run([*CLI, "router", "--listen", f"tcp/127.0.0.1:{port}"],
                           capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and ".rs:" not in lines[0], lines
    assert lines[0].startswith(f"clickswarm router: error: cannot open a zenoh router session "
                               f"(tcp/127.0.0.1:{port}): ")
    assert "Address already in use" in lines[0]
