"""A team file: one ``clickswarm play --team FILE`` for a lab's mixed team, every key
checked up front, the examples loaded as they ship."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh
from conftest import clickswarm, stop_process
from rosbags.typesys import Stores, get_typestore

from clickswarm import cli
from swarm import bus
from swarm_launch import team
from swarm_launch.launch import PlayOptions, check, options_of

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CLI = [sys.executable, "-m", "clickswarm"]
TS = get_typestore(Stores.ROS2_JAZZY)
DDC = ["--cmd-topic", "diff_drive_controller/cmd_vel",
       "--odom-topic", "diff_drive_controller/odom"]


def _options(*argv: str) -> PlayOptions:
    return options_of(cli.build_parser("play").parse_args(["play", *argv]))


@pytest.mark.parametrize("name", ["sim_team", "turtlebot4_jazzy", "humble_team"])
def test_every_example_loads_and_passes_plays_checks(name, monkeypatch):
    import swarm_launch.launch as launch

    monkeypatch.setattr(launch, "port_problem", lambda port: None)  # humble's console port
    o = _options("--team", str(EXAMPLES / f"{name}.toml"))
    policies = check(o)
    assert set(policies) <= {"r1", "r2", "r3"} and policies
    if name == "turtlebot4_jazzy":
        assert o.mode == "realtime" and o.real_robots() == ["r1", "r2"]
        assert o.agents["r2"].cmd_topic == "diff_drive_controller/cmd_vel"
        assert o.zenoh_config == str(EXAMPLES / "lab-client.json5")  # beside the team file
        assert o.tracker == "device:0"
    if name == "humble_team":
        assert {a.cmd_type for a in o.agents.values()} == {"twist"}
        assert o.operator == "web" and o.real_robots() == ["r1", "r2", "r3"]
    if name == "sim_team":
        assert policies == {"r1": "fixed", "r2": "ttc", "r3": "orca"}
        assert o.mode == "lockstep" and o.record == "sim_team.rrd"


def test_flags_on_the_command_line_override_the_file():
    o = _options("--team", str(EXAMPLES / "sim_team.toml"), "--seed", "4", "--policy", "none")
    assert (o.seed, o.policy, o.config) == (4, "none", "A")
    assert check(o) == {"r1": "none", "r2": "ttc", "r3": "orca"}  # a robot's own still wins
    assert _options("--team", str(EXAMPLES / "sim_team.toml")).seed == 1
    assert _options().seed == PlayOptions().seed  # one default, the dataclass's


BAD = [
    ('[robots.r1]\ndirve = "sim"\n', r"\$\.robots\.r1\.dirve: no such field"),
    ('[robots.r1]\ncmd_type = "twiststamped"\n',
     r"\$\.robots\.r1\.cmd_type: invalid enum value 'twiststamped'"),
    ('[robots.r1]\nros2_domain = 500\n',
     r"\$\.robots\.r1\.ros2_domain: expected an integer <= 232"),
    ('sed = 3\n', r"\$\.sed: no such field"),
    ('seed = "one"\n', r"\$\.seed: expected an integer, got a string"),
    ('[tracker]\nscale = 0.5\n', r"\$\.tracker\.source: missing"),
    ('[bus]\nconect = "tcp/127.0.0.1:7447"\n', r"\$\.bus\.conect: no such field"),
    ('robots = 3\n', r"\$\.robots: expected tables \[robots\.<id>\]"),
    ('[robots.r9]\npolicy = "fixed"\n', r"\$\.robots\.r9: no such robot in game A \(r1, r2, r3\)"),
    ('[robots.r1]\ndrive = "ros2:/tb1"\nmode = "x"\n', r"\$\.robots\.r1\.mode: no such field"),
    ('[robots.r1]\ndrive = "ros2:tb 1"\n', r"\$\.robots\.r1: .*namespace"),
    ('[robots.r1]\npolicy = "psychic"\n', r"\$\.robots\.r1: policy 'psychic': unknown"),
    ('mode = "lockstep"\n[robots.r1]\ndrive = "ros2:/tb1"\n',
     r"robot r1 on a ROS 2 base: ROS 2 robots run on wall time"),
    ('config = = "A"\n', r"not valid TOML"),
]


@pytest.mark.parametrize("text, says", BAD)
def test_a_bad_key_is_one_line_naming_the_file_table_and_key(tmp_path, text, says):
    path = tmp_path / "lab.toml"
    path.write_text(text)
    done = subprocess.run([*CLI, "play", "--team", str(path)], capture_output=True, text=True,
                          timeout=60)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith("clickswarm play: error: "), lines
    assert re.search(says, lines[0]), lines[0]
    if "wall time" not in says:
        assert f"team file {path}" in lines[0]


def test_a_missing_team_file_is_one_line(tmp_path):
    done = subprocess.run([*CLI, "play", "--team", str(tmp_path / "nope.toml")],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip() == (f"clickswarm play: error: team file {tmp_path}/nope.toml: "
                                   "no such file")


def _command_keys(session: zenoh.Session, got: dict[str, int]) -> zenoh.Subscriber:
    """Count every sample on any type's key of /tb1's command topic."""
    def on(sample: zenoh.Sample) -> None:
        kind = str(sample.key_expr).split("/")[4]
        got[kind] = got.get(kind, 0) + 1

    return session.declare_subscriber("0/tb1/diff_drive_controller/cmd_vel/*/*", on)


@pytest.mark.parametrize("base_type, dds", [("twist_stamped", "TwistStamped_"),
                                            ("twist", "Twist_")])
def test_one_play_of_a_team_file_drives_a_real_base_beside_a_simulated_robot(
        router, tmp_path, base_type, dds):
    """r1 is a ros2_control base on diff_drive_controller/ topics that takes only
    ``base_type`` (the stand-in, started here as a robot's driver would be); r2 is
    simulated. No --cmd-type anywhere: the agent reads it off the base's token."""
    stats = tmp_path / "tb1.json"
    base = clickswarm("ros2-robot", "--namespace", "/tb1", "--config", "intersect", "--robot",
                      "r1", "--cmd-type", base_type, *DDC, "--speed", "3", "--stats",
                      str(stats), "--connect", router)
    lab = tmp_path / "lab.toml"
    lab.write_text(f'config = "intersect"\npolicy = "fixed"\nspeed = 3.0\nseed = 2\n'
                   f'[bus]\nconnect = "{router}"\n'
                   '[robots.r1]\ndrive = "ros2:/tb1"\n'
                   'cmd_topic = "diff_drive_controller/cmd_vel"\n'
                   'odom_topic = "diff_drive_controller/odom"\n')
    got: dict[str, int] = {}
    try:
        with bus.open_session(bus.BusOptions(connect=(router,))) as watcher:
            sub = _command_keys(watcher, got)
            done = subprocess.run([*CLI, "play", "--team", str(lab), "--json", "-v"],
                                  capture_output=True, text=True, timeout=120)
            sub.undeclare()
    finally:
        stop_process(base)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["mode"] == "realtime" and summary["referee"].startswith("pose")
    assert summary["mission_complete"] and summary["collisions"] == 0, summary
    assert all(r["path_length_m"] > 0.5 for r in summary["robots"].values()), summary
    assert "started ros2-robot" not in done.stderr  # a real base: no stand-in
    assert re.search(rf"r1 up: drive ros2:/tb1 \({dds[:-1]} on "
                     r"/tb1/diff_drive_controller/cmd_vel\), pose odom", done.stderr)
    assert set(got) == {f"geometry_msgs::msg::dds_::{dds}"} and got[next(iter(got))] > 20, got
    counts = json.loads(stats.read_text())
    assert counts["commands"] > 20 and counts["other_type"] == 0 and counts["dropped"] == 0


def test_load_names_paths_beside_the_file(tmp_path):
    (tmp_path / "lab").mkdir()
    path = tmp_path / "lab" / "t.toml"
    path.write_text('config = "arena/game.toml"\npolicy = "r1=mined:p.json,r2=fixed"\n'
                    '[bus]\nzenoh_config = "z.json5"\n[recorder]\nout = "g.rrd"\n'
                    '[robots.r1]\npolicy = "mined:/abs/p.json@toggle"\n')
    t = team.load(path)
    assert t.config == f"{tmp_path}/lab/arena/game.toml"
    assert t.policy == f"r1=mined:{tmp_path}/lab/p.json,r2=fixed"
    assert t.bus.zenoh_config == f"{tmp_path}/lab/z.json5"
    assert t.recorder is not None and t.recorder.out == "g.rrd"  # written where play runs
    assert t.robots["r1"].policy == "mined:/abs/p.json@toggle"
