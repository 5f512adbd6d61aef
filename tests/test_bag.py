"""``clickswarm export FILE.rrd --mcap OUT.mcap``: a recorded game read back as a ROS 2 bag.

The export is checked by two readers that are not the exporter: rosbags' AnyReader
(rosbag2's layout, the one ROS users script with) and the ``mcap`` library's reader
with ``mcap-ros2-support``'s decoder (its own CDR decoder, from the schemas in the
file). Both must see every recorded bus key as one topic of the documented type,
with the recording's message counts, values and world-time stamps."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import pytest

from clickswarm import cli
from swarm import messages as m
from swarm.recording import reader

TYPES = {"pose": "geometry_msgs/msg/PoseStamped", "truth": "geometry_msgs/msg/PoseStamped",
         "path": "nav_msgs/msg/Path", "clock": "rosgraph_msgs/msg/Clock"}
STRING = "std_msgs/msg/String"


def expected_topic(key: str) -> str:
    """The guide's table (docs/recording.md), restated:
    robot/<id>/x -> /<id>/x, event -> /events, else /<key>;
    characters ROS does not allow in a name become '_'."""
    if key == "event":
        return "/events"
    return "/" + key.removeprefix("robot/").replace("-", "_")


def expected_type(key: str) -> str:
    return TYPES.get(key.rsplit("/", 1)[-1], STRING)


@pytest.fixture(scope="module")
def game(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """A short recorded game with an operator's clicks, exported by the command."""
    tmp = tmp_path_factory.mktemp("bag")
    rec, bag = tmp / "intersect.rrd", tmp / "intersect.mcap"
    played = subprocess.run(
        [sys.executable, "-m", "clickswarm", "play", "--config", "intersect", "--policy",
         "fixed", "--operator", "scripted:ranger", "--max-sim-time", "20", "--record",
         str(rec), "--json"], capture_output=True, text=True, timeout=120)
    assert played.returncode == 0, played.stderr[-2000:]
    assert json.loads(played.stdout.splitlines()[-1])["mission_complete"] is True
    exported = subprocess.run([sys.executable, "-m", "clickswarm", "export", str(rec),
                               "--mcap", str(bag)], capture_output=True, text=True, timeout=60)
    assert exported.returncode == 0, exported.stderr[-2000:]
    return rec, bag, exported.stdout


@pytest.fixture(scope="module")
def recorded(game: tuple[Path, Path, str]) -> dict[str, list[m.Message]]:
    """The recording's messages by key, read through swarm.recording.reader (not through the
    export), each state's pose also on its own keys (robot/<id>/pose and /truth)."""
    by_key: dict[str, list[m.Message]] = defaultdict(list)
    for key, msg in m.with_poses(reader.read_messages(game[0])):
        by_key[key].append(msg)
    for must in ("clock", "event", "robot/r1/pose", "robot/r1/truth", "robot/r1/path",
                 "robot/r1/state", "robot/r1/row", "robot/r2/cmd",
                 "operator/scripted-ranger/status"):
        assert by_key[must], f"the game recorded nothing on {must}"
    return by_key


def yaw_of(q: Any) -> float:
    assert q.x == 0.0 and q.y == 0.0
    return 2 * math.atan2(q.z, q.w)


def same_angle(a: float, b: float) -> bool:
    return abs(math.remainder(a - b, 2 * math.pi)) < 1e-9


def check_pose(got: Any, want: m.Pose) -> None:
    assert got.header.frame_id == "arena"
    assert got.header.stamp.sec * 10**9 + got.header.stamp.nanosec == round(want.t_s * 1e9)
    p = got.pose.position
    assert (p.x, p.y, p.z) == (want.x_m, want.y_m, 0.0)
    assert same_angle(yaw_of(got.pose.orientation), want.yaw_rad)


def check_path(got: Any, want: m.Path) -> None:
    assert got.header.frame_id == "arena"
    assert got.header.stamp.sec * 10**9 + got.header.stamp.nanosec == round(want.t_s * 1e9)
    assert [(p.pose.position.x, p.pose.position.y) for p in got.poses] == \
        [tuple(w) for w in want.waypoints]


def check_all(topic: str, decoded: list[tuple[int, Any]], want: list[m.Message]) -> None:
    """Every message of one topic against the recording's, in order."""
    assert len(decoded) == len(want), topic
    for (log_ns, got), msg in zip(decoded, want, strict=True):
        if hasattr(msg, "t_s"):
            assert log_ns == round(msg.t_s * 1e9), topic
        if isinstance(msg, m.Pose):
            check_pose(got, msg)
        elif isinstance(msg, m.Path):
            check_path(got, msg)
        elif isinstance(msg, m.Tick):
            assert got.clock.sec * 10**9 + got.clock.nanosec == round(msg.t_s * 1e9)
        else:
            assert m.decode(type(msg), got.data.encode()) == msg, topic


def test_rosbags_reads_the_topics_types_and_counts_of_the_recording(
        game: tuple[Path, Path, str], recorded: dict[str, list[m.Message]]) -> None:
    from rosbags.highlevel import AnyReader

    want = {expected_topic(k): (expected_type(k), len(v)) for k, v in recorded.items()}
    with AnyReader([game[1]]) as reader:
        got = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        counted = Counter(c.topic for c, _, _ in reader.messages())
        assert reader.message_count == sum(len(v) for v in recorded.values())
        ticks = [msg.t_s for msg in recorded["clock"]]
        assert reader.start_time == round(ticks[0] * 1e9)
    assert got == want
    assert counted == {t: n for t, (_, n) in want.items()}
    out = game[2].splitlines()
    assert out[0] == (f"{game[1]}: {sum(n for _, n in want.values())} messages on "
                      f"{len(want)} topics (ROS 2 MCAP, world time)")
    assert sorted(line.split() for line in out[1:]) == \
        sorted([t, ty, str(n)] for t, (ty, n) in want.items())


def test_rosbags_decodes_the_recordings_values(
        game: tuple[Path, Path, str], recorded: dict[str, list[m.Message]]) -> None:
    from rosbags.highlevel import AnyReader

    decoded: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with AnyReader([game[1]]) as reader:
        for conn, log_ns, raw in reader.messages():
            decoded[conn.topic].append((log_ns, reader.deserialize(raw, conn.msgtype)))
    for key, msgs in recorded.items():
        check_all(expected_topic(key), decoded[expected_topic(key)], msgs)


def test_the_mcap_librarys_reader_decodes_it_too(
        game: tuple[Path, Path, str], recorded: dict[str, list[m.Message]]) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    decoded: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with game[1].open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        for schema, channel, message, ros in reader.iter_decoded_messages(log_time_order=False):
            assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr")
            assert schema.name == expected_type(channel.topic.lstrip("/"))
            assert channel.metadata["offered_qos_profiles"] == "[]"
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
            decoded[channel.topic].append((message.log_time, ros))
        counts = {summary.channels[c].topic: n
                  for c, n in summary.statistics.channel_message_counts.items()}
    assert counts == {expected_topic(k): len(v) for k, v in recorded.items()}
    for key, msgs in recorded.items():
        check_all(expected_topic(key), decoded[expected_topic(key)], msgs)


def run_export(source: Path, out: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    status = cli.main(["export", str(source), "--mcap", str(out)])
    return status, capsys.readouterr().err


@pytest.mark.parametrize(("source", "out", "says"), [
    ("gone.rrd", "out.mcap", "recording {tmp}/gone.rrd: no such file"),
    ("game.txt", "out.mcap", "recording {tmp}/game.txt: expected a .rrd file"),
    ("junk.rrd", "nodir/out.mcap", "--mcap {tmp}/nodir/out.mcap: {tmp}/nodir is not a directory"),
    ("junk.rrd", "out.bag", "--mcap {tmp}/out.bag: expected a .mcap file name"),
    ("junk.rrd", "out.mcap", "recording {tmp}/junk.rrd: not a readable rerun file"),
])
def test_bad_input_is_one_line_and_exit_2(source: str, out: str, says: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "junk.rrd").write_bytes(b"not a rerun file")
    (tmp_path / "game.txt").write_text("x")
    status, err = run_export(tmp_path / source, tmp_path / out, capsys)
    assert status == 2
    assert err.count("\n") == 1 and err.startswith(
        "clickswarm export: error: " + says.format(tmp=tmp_path)), err
    assert not (tmp_path / out).exists()


def test_an_unwritable_output_is_one_line_and_leaves_nothing(
        game: tuple[Path, Path, str], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out.mcap"
    out.mkdir()  # a directory where the file should go (root ignores permission bits)
    status, err = run_export(game[0], out, capsys)
    assert status == 2
    assert err == f"clickswarm export: error: --mcap {out}: cannot write (Is a directory)\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.mcap"]
