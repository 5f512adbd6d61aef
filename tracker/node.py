"""``clickswarm tracker``: the camera-grid tracker process, and ``tracker calibrate``.

Bus contract (docs/tracker.md; docs/design.md "Time"): the tracker follows the sim agents'
truth poses (the pose each ``robot/<id>/state`` carries, seq = tick k) and the
liveliness of ``alive/agent/*``. When it holds truth for tick k from every live
agent, it takes one synchronised frame set (rendered from the truth, or grabbed
from video files or devices), detects, fuses and filters
(:mod:`tracker.pipeline`), then publishes ``Pose(source='tracker', seq=k)`` on
``robot/<id>/pose`` for each robot seen and, last, ``TrackerStatus(seq=k)`` on
``tracker/status`` (the lockstep barrier's signal). A robot not seen gets no
pose that tick. Truth is used for nothing but the renderer and the running RMS
error. It runs until SIGINT/SIGTERM, an ``Event(kind='game_end')``, or the end
of its video.
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
from dataclasses import dataclass
from pathlib import Path

from swarm import bus, commandline, messages
from swarm.arena import load_arena, load_game
from swarm.messages import Event, Pose, RobotState, TrackerStatus
from tracker.calibrate import calibrate, perturbed
from tracker.camera import DEFAULT_GRID, Grid, grid_toml, load_grid
from tracker.pipeline import Pipeline, robot_number
from tracker.render import Renderer
from tracker.sources import FrameSource, SyntheticSource, open_source

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrackerOptions:
    source: str = "synthetic"
    grid: str = DEFAULT_GRID
    world_grid: str | None = None   # synthetic only: the cameras' real poses
    config: str | None = None       # game configuration (its arena is rendered)
    seed: int = 0
    scale: float = 1.0              # image scale (e.g. 0.5 for fast games)

    def __post_init__(self) -> None:
        check_scale(self.scale)


def check_scale(scale: float, flag: str = "--scale") -> None:
    if not 0.2 <= scale <= 1.0:
        raise ValueError(f"{flag} {scale}: expected 0.2..1")


def world_grid(spec: str | None, grid: Grid) -> Grid:
    """The grid the synthetic cameras really have: a file, ``perturbed:SEED``, or ``grid``."""
    if spec is None:
        return grid
    if spec.startswith("perturbed:"):
        try:
            return perturbed(grid, int(spec.partition(":")[2]))
        except ValueError:
            raise ValueError(f"--world-grid {spec}: expected perturbed:SEED (an integer)") from None
    return load_grid(spec)


def _arena(config: str | None):
    return load_game(config).arena if config else load_arena()


class TrackerNode:
    """The tracker's state: live agents, pending truth per tick, the pipeline."""

    def __init__(self, keys: bus.Keys, pubs: bus.Publishers, pipeline: Pipeline,
                 source: FrameSource) -> None:
        self.keys, self.pubs, self.pipeline, self.source = keys, pubs, pipeline, source
        self.drops = messages.DropCounter("tracker")
        self.live: set[str] = set()
        self.pending: dict[int, dict[str, Pose]] = {}
        self.last_seq = -1
        self.sq_error = 0.0
        self.n_error = 0
        self.done = False

    def handle(self, tag: str, key: str, payload: bytes) -> None:
        ident = key.rsplit("/", 1)[-1]
        if tag == "liveliness:put":
            self.live.add(ident)
        elif tag == "liveliness:delete":
            self.live.discard(ident)
        elif key == self.keys.event:
            event = self.drops.decode(Event, key, payload)
            if event is not None and event.kind == "game_end":
                log.debug("game_end at t=%.2f s: stopping", event.t_s)
                self.done = True
        else:
            state = self.drops.decode(RobotState, key, payload)
            robot = key.rsplit("/", 2)[-2]
            if state is None:
                return
            if state.robot != robot:
                self.drops.drop(key, f"state of {state.robot!r} on the key of {robot!r}")
            elif state.pose is not None and state.seq > self.last_seq:
                self.pending.setdefault(state.seq, {})[robot] = state.pose

    def step(self) -> None:
        """Processes every tick for which every live agent's truth is in."""
        complete = [k for k, got in self.pending.items() if self.live and self.live <= got.keys()]
        if not complete:
            return
        for k in sorted(self.pending):
            if k > max(complete) or self.done:
                break
            got = self.pending.pop(k)
            if k in complete:
                self.process(k, got)
            else:
                log.warning("tick %d: truth from %s never came; skipped", k,
                            sorted(self.live - got.keys()))

    def process(self, seq: int, truth: dict[str, Pose]) -> None:
        numbers = {rid: n for rid in truth if (n := robot_number(rid)) is not None}
        ids = {n: rid for rid, n in numbers.items()}
        poses = [(n, truth[rid].x_m, truth[rid].y_m, truth[rid].yaw_rad)
                 for rid, n in sorted(numbers.items())]
        frames = self.source.frames(poses, seq)
        if frames is None:
            log.info("tick %d: the frame source has ended", seq)
            self.done = True
            return
        t_s = max(p.t_s for p in truth.values())
        seen = []
        for tp in self.pipeline.process(frames, t_s, set(ids)):
            rid = ids[tp.marker_id]
            self.pubs.put(self.keys.robot(rid, "pose"), messages.encode(Pose(
                robot=rid, seq=seq, t_s=t_s, x_m=tp.x_m, y_m=tp.y_m, yaw_rad=tp.yaw_rad,
                vx_mps=tp.vx_mps, vy_mps=tp.vy_mps, source="tracker")))
            seen.append(rid)
            if self.source.synthetic:
                p = truth[rid]
                self.sq_error += (tp.x_m - p.x_m) ** 2 + (tp.y_m - p.y_m) ** 2
                self.n_error += 1
        rms = math.sqrt(self.sq_error / self.n_error) if self.n_error else None
        self.pubs.put(self.keys("tracker/status"), messages.encode(TrackerStatus(
            seq=seq, t_s=t_s, frames=self.pipeline.frames, robots_seen=sorted(seen),
            rms_error_m=rms, dropped=self.drops.total)))
        self.last_seq = seq


def main(options: bus.BusOptions, tracker: TrackerOptions,
         stop: threading.Event | None = None) -> int:
    grid = load_grid(tracker.grid).scaled(tracker.scale)
    renderer = None
    if tracker.source == "synthetic":
        world = world_grid(tracker.world_grid, load_grid(tracker.grid)).scaled(tracker.scale)
        renderer = Renderer(world, _arena(tracker.config), tracker.seed)
    source = open_source(tracker.source, grid, renderer)
    stop = bus.stop_on_signals(stop)
    try:
        with bus.open_session(options) as session:
            keys = bus.Keys(options.session)
            token = session.liveliness().declare_token(keys.alive("tracker", "tracker"))
            inbox = bus.Inbox(session)
            inbox.subscribe(keys.robot("*", "state"))
            inbox.subscribe(keys.alive("agent"), kind="liveliness")
            inbox.subscribe(keys.event)
            # declared up front: a declaration mid-game can stall the router (bus.Publishers)
            pubs = bus.Publishers(session, [keys("tracker/status")])
            node = TrackerNode(keys, pubs, Pipeline(grid), source)
            log.info("tracker: %d cameras, source %s", len(grid.cameras), tracker.source)
            while not stop.is_set() and not node.done:
                item = inbox.get(timeout=0.1)
                if item is not None:
                    node.handle(*item)
                    for more in inbox.drain():
                        node.handle(*more)
                node.step()
            token.undeclare()
    finally:
        source.close()
    return 0


def run_calibration(source_spec: str, grid_name: str, world: str | None, out: str,
                    frames: int = 3, config: str | None = None, seed: int = 0) -> int:
    """Fits every camera's pose to the reference markers; writes the grid to ``out``."""
    if frames < 1 or frames > 1000:
        raise ValueError(f"--frames {frames}: expected 1..1000")
    grid = load_grid(grid_name)
    if source_spec == "synthetic":
        src: FrameSource = SyntheticSource(Renderer(world_grid(world, grid), _arena(config), seed),
                                           references=True)
    else:
        src = open_source(source_spec, grid, None)
    try:
        sets = []
        for k in range(frames):
            fs = src.frames([], k)
            if fs is None:
                break
            sets.append(fs)
    finally:
        src.close()
    if not sets:
        raise ValueError(f"--source {source_spec}: no frames")
    fitted, fits = calibrate(grid, sets)
    Path(out).write_text(grid_toml(fitted, f"calibrated by clickswarm tracker calibrate from "
                                   f"{len(sets)} frame set(s) of {source_spec}\n"
                                   f"nominal grid: {grid.source}"))
    print(f"{'camera':<10} {'markers':>7} {'rms_px':>7}")
    for f in fits:
        print(f"{f.camera:<10} {f.markers:>7d} {f.rms_px:>7.3f}")
    print(f"wrote {out}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = commandline.add_command(
        sub, "tracker", """
            camera-grid tracker: frames -> robot poses on the bus

            Track the robots' ArUco markers in the camera grid and publish their poses (source
            'tracker'), one set a tick. 'clickswarm tracker calibrate' fits the cameras' poses
            to reference floor markers and writes a grid file.""",
        examples=["clickswarm tracker --source synthetic --config A --scale 0.5",
                  "clickswarm tracker calibrate --world-grid perturbed:1 --out grid.toml"],
        func=lambda a: main(bus.BusOptions.from_args(a), TrackerOptions(
            a.source, a.grid, a.world_grid, a.config, a.seed, a.scale)))
    p.add_argument("--source", default="synthetic", metavar="SOURCE",
                   help="synthetic (render truth), video:PATH (PATH may hold {camera}) or "
                        "device:N[,N...]")
    p.add_argument("--grid", default=DEFAULT_GRID, metavar="FILE",
                   help="camera grid file (default: built in)")
    p.add_argument("--world-grid", metavar="FILE|perturbed:SEED",
                   help="synthetic only: the cameras' real poses, if not the --grid ones")
    p.add_argument("--config", help="game configuration whose arena is rendered")
    p.add_argument("--seed", type=int, default=0, help="renderer seed")
    p.add_argument("--scale", type=float, default=1.0,
                   help="image scale, 0.2..1 (0.5: 640x360 px, faster games)")
    bus.add_bus_arguments(p)
    modes = p.add_subparsers(dest="tracker_mode", metavar="MODE",
                             help="without one: track; calibrate: fit the cameras' poses")
    c = commandline.add_command(
        modes, "calibrate", """
            fit camera poses to reference floor markers

            Estimate each camera's pose from frames showing the grid file's [[reference]] floor
            markers (solvePnP); intrinsics are kept. Writes a grid file.""",
        examples=["clickswarm tracker calibrate --world-grid perturbed:1 --out grid.toml",
                  "clickswarm tracker calibrate --source 'video:{camera}.mp4' --out grid.toml"],
        func=lambda a: run_calibration(a.cal_source, a.cal_grid, a.cal_world, a.out,
                                       a.frames, a.cal_config, a.cal_seed))
    c.add_argument("--source", dest="cal_source", default="synthetic", metavar="SOURCE",
                   help="synthetic, video:PATH or device:N[,N...]")
    c.add_argument("--grid", dest="cal_grid", default=DEFAULT_GRID, metavar="FILE",
                   help="nominal grid: intrinsics and reference marker places (default: "
                   "built in)")
    c.add_argument("--world-grid", dest="cal_world", metavar="FILE|perturbed:SEED",
                   help="synthetic only: the cameras' real poses (unknown to the fit)")
    c.add_argument("--out", required=True, metavar="FILE.toml", help="grid file to write")
    c.add_argument("--frames", type=int, default=3, metavar="N", help="frame sets to pool")
    c.add_argument("--config", dest="cal_config", metavar="CONFIG",
                   help="game configuration (its arena)")
    c.add_argument("--seed", dest="cal_seed", type=int, default=0, metavar="SEED",
                   help="renderer seed")
