"""The rerun recorder: lossless round trip, rerun's CLI reads the file, crash safety."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import Listener, clickswarm, stop_process

from swarm import bus
from swarm import messages as m
from swarm.localhost import wait_for
from swarm.recording import reader, recorder
from swarm.recording.journal import JournalWriter, journal_of
from swarm.recording.recorder import NICE

SESSION = "rectest"


def sample_stream() -> list[tuple[str, m.Message]]:
    """At least one message of every type, on the keys they travel on."""
    out: list[tuple[str, m.Message]] = []
    pts = [m.Point(id="p1", x_m=0.5, y_m=0.5), m.Point(id="p2", x_m=4.1, y_m=2.7)]
    out.append(("auction/announce", m.Announce(round=0, points=pts, robots=["r1", "r2"])))
    out.append(("auction/bid/r1", m.Bid(robot="r1", round=0, point="p1", cost_m=1.25)))
    out.append(("auction/bid/r2", m.Bid(robot="r2", round=0, point="p2", cost_m=2.5)))
    out.append(("auction/award", m.Award(round=0, point="p1", robot="r1", cost_m=1.25)))
    for k in range(1, 6):
        t = 0.1 * k
        out.append(("clock", m.Tick(seq=k, t_s=t, dt_s=0.1, mode="lockstep")))
        for i, r in enumerate(("r1", "r2")):
            x, y = 0.3 + 0.01 * k + i, 0.4 + 1 / 3 * k
            out.append((f"robot/{r}/truth", m.Pose(robot=r, seq=k, t_s=t, x_m=x, y_m=y,
                                                   yaw_rad=0.1 * k, vx_mps=0.12, vy_mps=-1e-9,
                                                   source="sim")))
            out.append((f"robot/{r}/pose", m.Pose(robot=r, seq=k, t_s=t, x_m=x + 1e-3, y_m=y,
                                                  yaw_rad=-3.14159, vx_mps=0.1, vy_mps=0.0,
                                                  source="tracker")))
            out.append((f"robot/{r}/state", m.RobotState(
                robot=r, seq=k, t_s=t, mode="paused" if k == 3 else "moving",
                paused_by="operator" if k == 3 else "", policy="fixed", goal="p1",
                remaining_m=2.0 - 0.1 * k, visited=["p0"] if k > 4 else [], pauses=k // 3)))
        out.append(("tracker/status", m.TrackerStatus(seq=k, t_s=t, frames=6,
                                                      robots_seen=["r1", "r2"],
                                                      rms_error_m=0.004 if k % 2 else None)))
        out.append(("operator/op1/status", m.OperatorStatus(operator="op1", seq=k, t_s=t,
                                                            commands=int(k == 3))))
    out.insert(8, ("robot/r1/path", m.Path(robot="r1", t_s=0.1, goal="p1",
                                           waypoints=[(0.3, 0.4), (1.2, 0.8), (0.5, 0.5)])))
    out.insert(12, ("robot/r1/cmd", m.Command(op="pause", issued_by="op1", t_s=0.3,
                                              robot="r1", view_t_s=0.28)))
    out.insert(14, ("fleet/cmd", m.Command(op="set_policy", issued_by="web", t_s=0.3,
                                           policy="ttc")))
    out.insert(16, ("robot/r2/row", m.RightOfWay(robot="r2", other="r1", kind="yield",
                                                remaining_m=1.5, alteration_cost_m=0.25,
                                                t_s=0.3)))
    out.append(("event", m.Event(kind="collision", t_s=0.5, robots=["r1", "r2"],
                                 detail={"distance_m": 0.11, "nested": {"a": [1, 2]}})))
    out.append(("event", m.Event(kind="game_end", t_s=0.5, detail={"reason": "test"})))
    return out


def wait_alive(session, keys: bus.Keys, role: str, timeout: float = 60.0) -> None:
    wait_for(lambda: bus.alive_ids(session, keys, role, timeout=0.5), timeout,
             f"no {role} liveliness token", 0.05)


def start_recorder(router: str, out: Path, *extra: str) -> subprocess.Popen:
    return clickswarm("record", "--out", str(out), "--connect", router, "--session", SESSION,
                      *extra, stderr=subprocess.PIPE, text=True)


def test_round_trip_every_message_type(router: str, tmp_path: Path) -> None:
    out = tmp_path / "game.rrd"
    keys = bus.Keys(SESSION)
    stream = sample_stream()
    proc = start_recorder(router, out, "--config", "A")
    try:
        options = bus.BusOptions(connect=(router,), session=SESSION)
        with bus.open_session(options) as session, bus.open_session(options) as agent:
            wait_alive(session, keys, "recorder")
            token = agent.liveliness().declare_token(keys.alive("agent", "r9"))
            pubs = bus.Publishers(session)
            for i, (key, msg) in enumerate(stream):
                if i == 10:  # malformed payloads are dropped, never recorded
                    pubs.put(keys("robot/r1/pose"), b'{"robot": "r1", "seq": "oops"}')
                    pubs.put(keys("robot/r1/state"), b"\xff not json")
                    pubs.put(keys("no/such/key"), b"{}")
                if i == len(stream) - 1:
                    token.undeclare()  # the router has let go of it (and told the
                    # recorder) before the last message, which comes after it
                    wait_for(lambda: "r9" not in bus.alive_ids(session, keys, "agent", 0.5),
                             20, "r9's token did not go", 0.05)
                pubs.put(keys(key), m.encode(msg))
            assert proc.wait(timeout=20) == 0, proc.stderr.read()
    finally:
        stop_process(proc)
    assert "Traceback" not in proc.stderr.read()
    got = list(reader.read_messages(out))
    assert len(got) == len(stream)
    assert [k for k, _ in got] == [k for k, _ in stream]
    assert got == stream
    # the exact bytes, not just equal values
    assert [p for _, _, p in reader.read_payloads(out)] == [m.encode(msg) for _, msg in stream]
    alive = reader.read_liveliness(out)
    changes = [(a.role, a.ident, a.alive) for a in alive if a.role == "agent"]
    assert changes == [("agent", "r9", True), ("agent", "r9", False)]
    assert ("recorder", "recorder", True) in [(a.role, a.ident, a.alive) for a in alive]

    from swarm.webviewer import rerun_command

    stats = subprocess.run([*rerun_command(), "rrd", "stats", str(out)], capture_output=True,
                           text=True, timeout=60)
    assert stats.returncode == 0, stats.stderr
    assert "chunk" in (stats.stdout + stats.stderr).lower()

    inspect = subprocess.run([sys.executable, "-m", "clickswarm", "inspect", str(out)],
                             capture_output=True, text=True, timeout=60)
    assert inspect.returncode == 0, inspect.stderr
    text = inspect.stdout
    assert "robots: 2 (r1, r2)" in text
    assert "sim duration: 0.50 s over 5 ticks" in text
    assert "  robot/*/pose: 10" in text
    assert "  r1: 1" in text and "  fleet: 1" in text
    assert "collisions: 1" in text and "r1-r2" in text
    assert "  r1 by operator: 1" in text


@pytest.mark.parametrize("rate_hz", [200, 500])  # dt 0.1 s: 20x and 50x real time
def test_sigkill_loses_at_most_one_second_of_sim_time(router: str, tmp_path: Path,
                                                      rate_hz: int) -> None:
    out = tmp_path / "killed.rrd"
    keys = bus.Keys(SESSION)
    proc = start_recorder(router, out)
    published: list[m.Tick] = []
    try:
        with bus.open_session(bus.BusOptions(connect=(router,), session=SESSION)) as session:
            wait_alive(session, keys, "recorder")
            pubs = bus.Publishers(session)
            on_disk = [-1]
            sub = session.declare_subscriber(keys("recorder/status"), lambda s: on_disk.append(
                m.decode(m.RecorderStatus, s.payload.to_bytes()).seq))
            start = time.monotonic()
            kill_at = 3 * rate_hz  # 3 s of wall time
            for k in range(1, kill_at + 2):
                # as the world does in lockstep: stay within 0.9 s of sim time of the disk
                wait_until = time.monotonic() + 5
                while on_disk[-1] < k - 9 and time.monotonic() < wait_until:
                    time.sleep(0.0005)
                if k == kill_at:
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.wait(timeout=10)
                    break
                tick = m.Tick(seq=k, t_s=round(0.1 * k, 6), dt_s=0.1, mode="lockstep")
                pubs.put(keys.clock, m.encode(tick))
                pubs.put(keys.robot("r1", "state"), m.encode(m.RobotState(
                    robot="r1", seq=k, t_s=tick.t_s, mode="moving", paused_by="",
                    policy="none", goal="p1", remaining_m=1.0)))
                published.append(tick)
                delay = start + k / rate_hz - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            del sub
    finally:
        stop_process(proc)
    assert proc.returncode == -signal.SIGKILL
    ticks = [msg for _, msg in reader.read_messages(out) if isinstance(msg, m.Tick)]
    assert ticks, "nothing recovered"
    assert ticks == published[:len(ticks)]  # nothing earlier is lost, in order
    lost_s = published[-1].t_s - ticks[-1].t_s
    print(f"SIGKILL at {rate_hz} ticks/s after {len(published)} ticks "
          f"({time.monotonic() - start:.1f} s): recovered {len(ticks)}, "
          f"lost {lost_s:.1f} s of sim time")
    assert lost_s <= 1.0


@pytest.mark.parametrize("content", [None, b"", b"garbage, not a recording", b"RRF2\x00"])
def test_bad_files_are_value_errors(tmp_path: Path, content: bytes | None) -> None:
    path = tmp_path / "bad.rrd"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ValueError, match=r"^recording .*bad\.rrd: "):
        list(reader.read_messages(path))


def tick_journal(out: Path, ticks: int) -> list[m.Tick]:
    """A journal as a file-only recorder leaves it: ``ticks`` ticks, then game_end."""
    keys = bus.Keys(SESSION)
    journal = JournalWriter(journal_of(out), SESSION, "A")
    stream = [m.Tick(seq=k, t_s=round(k * 0.1, 6), dt_s=0.1, mode="lockstep")
              for k in range(1, ticks + 1)]
    for tick in stream:
        journal.add("data", keys.clock, m.encode(tick))
    journal.add("data", keys.event, m.encode(m.Event(kind="game_end", t_s=30.0)))
    journal.close()
    return stream


def test_truncated_tail_reads_complete_frames(tmp_path: Path, monkeypatch) -> None:
    """A file cut in the middle of a frame (a crash mid-write) reads up to the cut."""
    out = tmp_path / "game.rrd"
    tick_journal(out, 300)
    monkeypatch.setattr(recorder, "BUILD_ROWS", 50)  # several writes, so several frames
    recorder.finish(out)
    assert not journal_of(out).exists()
    whole = [msg for _, msg in reader.read_messages(out)]
    assert len(whole) == 301
    data = out.read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[:len(data) // 3])  # the footer (index) is the last ~40 %
    part = [msg for _, msg in reader.read_messages(cut)]
    assert 0 < len(part) < len(whole)
    assert part == whole[:len(part)]


def test_a_journal_left_behind_is_read_and_finished(tmp_path: Path) -> None:
    """A recorder stopped before it built its file leaves the journal: the reader reads it
    (a frame cut short ends it), inspect says so, replay builds the file from it."""
    out = tmp_path / "game.rrd"
    stream = tick_journal(out, 40)
    journal = journal_of(out)
    data = journal.read_bytes()
    journal.write_bytes(data[:-7])  # the game_end frame cut short: a kill mid-write
    assert [msg for _, msg in reader.read_messages(out)] == stream
    run = [sys.executable, "-m", "clickswarm"]
    inspect = subprocess.run([*run, "inspect", str(out)], capture_output=True, text=True,
                             timeout=60)
    assert inspect.returncode == 0, inspect.stderr
    assert "sim duration: 4.00 s over 40 ticks" in inspect.stdout
    assert f"recording {out}: not finished" in inspect.stderr
    assert f"journal {journal}: cut after byte" in inspect.stderr
    replay = subprocess.run([*run, "replay", str(out), "--dry-run"], capture_output=True,
                            text=True, timeout=120)
    assert replay.returncode == 0, replay.stderr
    assert "was not finished; building it from its journal" in replay.stderr
    assert not journal.exists() and out.is_file()
    assert [msg for _, msg in reader.read_messages(out)] == stream
    journal.write_bytes(b"CSJ1 not a header")
    with pytest.raises(ValueError, match=r"^journal .*game\.rrd\.journal: not a clickswarm "
                                         r"journal$"):
        reader.read_messages(out)


def test_cli_errors_and_replay_command(tmp_path: Path) -> None:
    env = dict(os.environ)
    run = [sys.executable, "-m", "clickswarm"]
    missing = subprocess.run([*run, "inspect", str(tmp_path / "none.rrd")], capture_output=True,
                             text=True, timeout=60, env=env)
    assert missing.returncode == 2
    assert missing.stderr.strip().endswith("none.rrd: no such file")
    assert "Traceback" not in missing.stderr
    text = tmp_path / "notes.rrd"
    text.write_text("not a recording, but long enough to look like a cut one\n" * 4)
    junk = subprocess.run([*run, "inspect", str(text)], capture_output=True, text=True,
                          timeout=60)
    assert junk.returncode == 2
    lines = junk.stderr.strip().splitlines()  # no "truncated" warning, no temporary copy
    assert len(lines) == 1 and "clickswarm-rrd" not in lines[0], lines
    assert lines[0].startswith(f"clickswarm inspect: error: recording {text}: not a readable "
                               f"rerun file (")
    assert f"{text}: Not an RRD file" in lines[0]
    bad = subprocess.run([*run, "record", "--out", str(tmp_path / "x.txt")],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "expected a .rrd file name" in bad.stderr
    bad = subprocess.run([*run, "record", "--out", str(tmp_path / "x.rrd"), "--nice", "-1"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--nice -1: expected 0" in bad.stderr
    rec = tmp_path / "r.rrd"
    rec.write_bytes(b"x")
    dry = subprocess.run([*run, "replay", "--dry-run", str(rec)], capture_output=True,
                         text=True, timeout=60)
    assert dry.returncode == 0
    assert dry.stdout.split()[-1] == str(rec)
    assert "rerun" in dry.stdout


def test_sigterm_finalizes_and_a_missing_viewer_does_not_block(router: str,
                                                               tmp_path: Path) -> None:
    from conftest import free_port

    out = tmp_path / "term.rrd"
    keys = bus.Keys(SESSION)
    nowhere = f"rerun+http://127.0.0.1:{free_port()}/proxy"
    proc = start_recorder(router, out, "--viewer", nowhere)
    try:
        with bus.open_session(bus.BusOptions(connect=(router,), session=SESSION)) as session:
            wait_alive(session, keys, "recorder")
            # nicer than the game's processes, whose work comes first
            assert os.getpriority(os.PRIO_PROCESS, proc.pid) == \
                min(19, os.getpriority(os.PRIO_PROCESS, 0) + NICE)
            listen = Listener(session, keys, [recorder.STATUS_KEY])
            listen.wait_subscribed(router)
            pubs = bus.Publishers(session)
            ticks = [m.Tick(seq=k, t_s=k * 0.05, dt_s=0.05, mode="realtime") for k in range(100)]
            for tick in ticks:
                pubs.put(keys.clock, m.encode(tick))
                time.sleep(0.002)
            # SIGTERM once the recorder has them all: it said so (its status)
            wait_for(lambda: any(s.seq == ticks[-1].seq for s in listen.of(m.RecorderStatus)),
                     30, "the recorder did not report the last tick")
            listen.close()
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=30) == 0
    finally:
        stop_process(proc)
    assert reader._complete_length(out) is None  # whole file, footer included
    assert [msg for _, msg in reader.read_messages(out)] == ticks


def arena_view_bounds(path: Path) -> dict[str, list[float]]:
    """The 2D view's visual bounds, read back from the blueprint store of a .rrd."""
    import rerun as rr

    reader = rr.chunk.RrdReader(path)
    (blueprint,) = reader.blueprints()
    kinds, bounds = {}, {}
    for chunk in reader.stream(store=blueprint):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in batch.schema.names:
            kinds[chunk.entity_path] = batch.column("ViewBlueprint:class_identifier")[0][0]
        if "VisualBounds2D:range" in batch.schema.names:
            bounds[chunk.entity_path.rsplit("/", 1)[0]] = \
                batch.column("VisualBounds2D:range").to_pylist()[0][0]
    (view,) = [v for v, kind in kinds.items() if str(kind) == "2D"]
    return bounds[view]


def test_the_2d_view_shows_the_whole_arena(tmp_path: Path) -> None:
    from swarm.arena import load_game
    from swarm.recording import rerun_log

    game = load_game("A")
    path = tmp_path / "bounds.rrd"
    rec = rerun_log.open_stream(str(path), None, game.arena)
    rerun_log.log_arena(rec, game)
    rec.disconnect()
    got = arena_view_bounds(path)
    a = game.arena
    assert (a.width_m, a.height_m) == (4.8, 3.2)
    # drawn as (x, -y): every wall, with its thickness, and 5 cm more on each side
    edge = a.wall_thickness_m / 2 + 0.05
    assert got["x_range"][0] <= -edge and got["x_range"][1] >= a.width_m + edge, got
    assert got["y_range"][0] <= -a.height_m - edge and got["y_range"][1] >= edge, got
    # ... and not much more: the arena fills the view
    assert got["x_range"][1] - got["x_range"][0] < a.width_m + 0.5, got


def column(path: Path, entity: str, name: str) -> list:
    """Every value of column ``name`` of ``entity`` (unwrapped from its one-element lists),
    in arrival order."""
    import rerun as rr

    rows = []
    for chunk in rr.chunk.RrdReader(path).stream().filter(content=entity, is_static=False):
        batch = chunk.to_record_batch()
        rows += zip(batch.column("arrival").to_pylist(), batch.column(name).to_pylist(),
                    strict=True)
    return [v[0] if isinstance(v, list) and len(v) == 1 else v for _, v in sorted(rows)]


def test_visuals_drawn_from_the_kept_messages(tmp_path: Path) -> None:
    """Without the bus: a sim robot's state is drawn once, on robots/<id>/pose, coloured by
    the mode before it; the closest pair at each tick; state changes, events and paths."""
    import itertools

    from swarm.recording import recorder, rerun_log

    def state(r: str, k: int, x: float, mode: str = "moving", paused_by: str = "",
              tracked: bool = False) -> m.RobotState:
        pose = m.Pose(robot=r, seq=k, t_s=0.1 * k, x_m=x, y_m=1.0, yaw_rad=0.0, vx_mps=0.0,
                      vy_mps=0.0, source="sim")
        return m.RobotState(robot=r, seq=k, t_s=0.1 * k, mode=mode, paused_by=paused_by,
                            policy="none", goal="p1", remaining_m=1.0, pose=pose,
                            tracked=tracked)

    stream: list[tuple[str, m.Message]] = []
    for k in range(1, 5):
        stream.append(("clock", m.Tick(seq=k, t_s=0.1 * k, dt_s=0.1, mode="lockstep")))
        stream.append(("robot/r1/state", state("r1", k, 1.0, *(("paused", "operator")
                                                               if k == 3 else ()))))
        stream.append(("robot/r2/state", state("r2", k, 1.0 + 0.1 * k, tracked=True)))
        stream.append(("robot/r3/state", state("r3", k, 3.0 - 0.5 * k)))
    stream.insert(2, ("robot/r1/path", m.Path(robot="r1", t_s=0.1, goal="p1",
                                              waypoints=[(1.0, 1.0), (2.0, 1.0)])))
    stream.append(("robot/r1/path", m.Path(robot="r1", t_s=0.4, goal="", waypoints=[])))
    stream.append(("event", m.Event(kind="collision", t_s=0.4, robots=["r1", "r3"])))
    keys = bus.Keys(SESSION)
    out = tmp_path / "visuals.rrd"
    rec = rerun_log.open_stream(str(out), None)
    r = recorder.Recorder(rec, keys, None)
    for i, (key, msg) in enumerate(stream):
        r.handle("data", keys(key), m.encode(msg))
        if i % 5 == 4:
            r.write(visuals=i % 10 == 9)  # rows now, visuals every other time
    r.flush()
    rec.disconnect()

    assert list(reader.read_messages(out)) == stream
    assert column(out, "/robots/r1/pose", "Points2D:positions") == [[1.0, -1.0]] * 4
    assert column(out, "/robots/r1/truth", "Points2D:positions") == []  # the same point
    assert len(column(out, "/robots/r2/truth", "Points2D:positions")) == 4  # tracked
    assert column(out, "/robots/r2/pose", "Points2D:positions") == []  # the tracker's: none
    colours = column(out, "/robots/r1/pose", "Points2D:colors")
    moving, paused = (int.from_bytes(bytes((*c, 255)), "big") for c in (
        rerun_log.MODE_COLOURS["moving"], rerun_log.OPERATOR_PAUSE_COLOUR))
    assert colours[1:] == [moving, moving, paused]  # the state's pose, then its mode
    # the closest pair at each tick, from the poses before it; a tracked robot's truth
    # stands in for its pose only until there is one: here r2 stays where it was first
    xs = {"r1": [1.0] * 4, "r2": [1.1] * 4, "r3": [3.0 - 0.5 * k for k in range(1, 5)]}
    want = [min(abs(xs[a][k - 1] - xs[b][k - 1]) for a, b in itertools.combinations(xs, 2))
            for k in range(1, 4)]
    got = column(out, "/metrics/closest_pair_m", "Scalars:scalars")
    assert got == pytest.approx(want)  # ticks 2-4 (tick 1 came before any pose)
    assert column(out, "/log/state/r1", "TextLog:text") == [
        "r1 moving (p1)", "r1 paused by operator (p1)", "r1 moving (p1)"]
    assert column(out, "/log/events", "TextLog:text") == ["collision r1 r3"]
    assert column(out, "/log/events", "TextLog:level") == ["ERROR"]
    strips = column(out, "/robots/r1/path", "LineStrips2D:strips")
    assert strips == [[[1.0, -1.0], [2.0, -1.0]], []]  # an empty path clears the strip
