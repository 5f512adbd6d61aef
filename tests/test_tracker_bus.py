"""The tracker node on the bus: fake truth and liveliness in, tracker poses and status out."""

from __future__ import annotations

import math

import pytest
from conftest import clickswarm, stop_process

from swarm import bus, messages
from swarm.arena import load_arena
from swarm.localhost import wait_for
from swarm.messages import Event, Pose, RobotState, TrackerStatus
from tracker.camera import load_grid
from tracker.pipeline import Pipeline
from tracker.render import Renderer
from tracker.scenario import ROUTES, trajectories
from tracker.sources import write_videos

TICKS = 8
DT_S = 0.2
ROUTES_2 = ROUTES[:2]  # robots r1 and r2


def drive_tracker(endpoint: str, session_name: str, args: list[str]):
    """Runs the tracker node, feeds it states (with truth) for TICKS ticks; returns poses,
    statuses, rc."""
    options = bus.BusOptions(connect=(endpoint,), session=session_name)
    keys = bus.Keys(session_name)
    proc = clickswarm("tracker", *args, "--connect", endpoint, "--session", session_name)
    steps = list(trajectories(TICKS, DT_S, ROUTES_2))
    poses: dict[int, dict[str, Pose]] = {}
    statuses: dict[int, TrackerStatus] = {}
    try:
        with bus.open_session(options) as session:
            inbox = bus.Inbox(session)
            inbox.subscribe(keys.robot("*", "pose"))
            inbox.subscribe(keys("tracker/status"))
            tokens = [session.liveliness().declare_token(keys.alive("agent", r))
                      for r in ("r1", "r2")]
            wait_for(lambda: bus.alive_ids(session, keys, "tracker", 0.5) == ["tracker"],
                     30, "no tracker liveliness token", 0.05)

            def collect() -> None:
                for _, key, payload in inbox.drain():
                    if key.endswith("/pose"):
                        p = messages.decode(Pose, payload)
                        poses.setdefault(p.seq, {})[p.robot] = p
                    else:
                        s = messages.decode(TrackerStatus, payload)
                        statuses[s.seq] = s

            def state(robot: str, k: int, t: float, x: float, y: float, yaw: float) -> bytes:
                return messages.encode(RobotState(
                    robot=robot, seq=k, t_s=t, mode="moving", paused_by="", policy="none",
                    goal="p", remaining_m=1.0, pose=Pose(
                        robot=robot, seq=k, t_s=t, x_m=x, y_m=y, yaw_rad=yaw, vx_mps=0.0,
                        vy_mps=0.0, source="sim")))

            for k, (t, truth) in enumerate(steps):
                if k == 2:  # malformed payloads on state keys: counted, not fatal
                    session.put(keys.robot("r1", "state"), b"{not json")
                    session.put(keys.robot("r2", "state"), b'{"seq": 1}')
                    session.put(keys.robot("r2", "state"), state("r1", k, t, 0, 0, 0))
                for n, x, y, yaw in truth:
                    session.put(keys.robot(f"r{n}", "state"), state(f"r{n}", k, t, x, y, yaw))

                def done(k=k) -> bool:
                    collect()
                    return k in statuses
                wait_for(done, 15, f"no TrackerStatus seq {k}", 0.05)
            session.put(keys.event, messages.encode(Event(kind="game_end", t_s=TICKS * DT_S)))
            rc = proc.wait(10)  # exits by itself on game_end
            for tok in tokens:
                tok.undeclare()
    finally:
        stop_process(proc)
    return steps, poses, statuses, rc


def check(steps, poses, statuses) -> None:
    assert sorted(statuses) == list(range(TICKS))
    last = statuses[TICKS - 1]
    assert last.frames == 6 * TICKS
    assert last.dropped == 3
    for k, (t, truth) in enumerate(steps):
        assert statuses[k].t_s == pytest.approx(t)
        assert statuses[k].robots_seen == sorted(poses.get(k, {}))
        for n, x, y, _yaw in truth:
            p = poses.get(k, {}).get(f"r{n}")
            if p is not None:
                assert p.source == "tracker" and p.t_s == pytest.approx(t)
                assert math.hypot(p.x_m - x, p.y_m - y) < 0.01
    assert sum(len(v) for v in poses.values()) >= 2 * TICKS - 1


def test_synthetic_tracker_on_the_bus(router):
    steps, poses, statuses, rc = drive_tracker(router, "trk", ["--source", "synthetic"])
    assert rc == 0
    check(steps, poses, statuses)
    assert statuses[TICKS - 1].rms_error_m is not None
    assert statuses[TICKS - 1].rms_error_m < 0.01


def test_video_tracker_on_the_bus_gives_the_renderers_poses(router, tmp_path):
    grid = load_grid()
    renderer = Renderer(grid, load_arena(), seed=1)
    steps = list(trajectories(TICKS, DT_S, ROUTES_2))
    rendered = [renderer.render(truth, k) for k, (_, truth) in enumerate(steps)]
    pattern = str(tmp_path / "{camera}.mkv")
    write_videos(pattern, grid, rendered)
    pipe = Pipeline(grid)
    expected = {k: {f"r{p.marker_id}": p for p in pipe.process(fs, t, {1, 2})}
                for k, (fs, (t, _)) in enumerate(zip(rendered, steps, strict=True))}
    steps, poses, statuses, rc = drive_tracker(router, "vid", ["--source", f"video:{pattern}"])
    assert rc == 0
    check(steps, poses, statuses)
    assert statuses[TICKS - 1].rms_error_m is None  # no truth error from real frames
    for k, want in expected.items():
        assert sorted(poses.get(k, {})) == sorted(want)
        for rid, tp in want.items():
            got = poses[k][rid]
            assert (got.x_m, got.y_m, got.yaw_rad) == (tp.x_m, tp.y_m, tp.yaw_rad)
