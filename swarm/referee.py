"""The referee of a game: collisions and the closest pair.

The paper's experiments (sections 4 and 5) compare collision-avoidance policies by
the games the robots play with them; :mod:`deploy.tables` puts the collisions the
referee counts, with mission time, beside the pauses of the paper's Tables 2 and 3.

A collision is two robot centres closer than two radii (``COLLISION_M``), counted
once per contact: a pair counts again only after it has been apart. The referee
judges the poses of one source (``--referee``): the simulated truth
(``robot/<id>/truth``) or, where there is none (ROS 2 robots), the poses the robots
steer by (``robot/<id>/pose``: the tracker's, or the robot's own report); the
verdict's ``referee`` says which, and what those poses came from. In a lookahead
window (:mod:`swarm.lockstep`) the poses of several ticks come at once: the referee
keeps them by tick and judges the window tick by tick, as if it were stepped so.
"""

from __future__ import annotations

import math
from typing import Any

from swarm.arena import ROBOT_RADIUS_M
from swarm.messages import Event, Pose, Tick

COLLISION_M = 2 * ROBOT_RADIUS_M
REFEREE_SOURCES = ("truth", "pose")


class Referee:
    def __init__(self, source: str) -> None:
        self.source = source  # "truth" or "pose": the key suffix of the poses it judges
        self.judged: dict[str, Pose] = {}  # the latest judged pose of each robot
        self.sources: set[str] = set()  # what the judged poses came from
        self.window: dict[int, dict[str, Pose]] | None = None  # a window's poses, by tick
        self.collisions = 0
        self.in_contact: set[tuple[str, str]] = set()
        self.min_pair_m = math.inf

    def keep(self, key: str, pose: Pose) -> None:
        """Keep ``pose`` (on ``key``, as :func:`swarm.messages.poses_of` names it) when
        it is of the source judged."""
        if key.rsplit("/", 1)[-1] != self.source:
            return
        self.judged[pose.robot] = pose
        self.sources.add(pose.source)
        if self.window is not None:
            self.window.setdefault(pose.seq, {})[pose.robot] = pose

    def open_window(self, ticks: int) -> None:
        """The poses of the next ``ticks`` ticks come at once: keep them by tick."""
        self.window = {} if ticks > 1 else None

    def close_window(self) -> None:
        self.window = None

    def judge(self, tick: Tick) -> list[Event]:
        """The collisions of ``tick``: every pair of judged poses, in robot id order."""
        if self.window is not None:
            self.judged.update(self.window.get(tick.seq, {}))
        poses = sorted(self.judged.items())
        events = []
        for i, (a, pa) in enumerate(poses):
            for b, pb in poses[i + 1:]:
                event = self._judge_pair(a, pa, b, pb, tick.t_s)
                if event is not None:
                    events.append(event)
        return events

    def _judge_pair(self, a: str, pa: Pose, b: str, pb: Pose, t_s: float) -> Event | None:
        """A collision Event when ``a`` and ``b`` came into contact (they were apart)."""
        d = math.hypot(pa.x_m - pb.x_m, pa.y_m - pb.y_m)
        self.min_pair_m = min(self.min_pair_m, d)
        if d >= COLLISION_M:
            self.in_contact.discard((a, b))
            return None
        if (a, b) in self.in_contact:
            return None
        self.in_contact.add((a, b))
        self.collisions += 1
        return Event(kind="collision", t_s=t_s, robots=[a, b], detail={
            "distance_m": round(d, 4), "x_m": round((pa.x_m + pb.x_m) / 2, 3),
            "y_m": round((pa.y_m + pb.y_m) / 2, 3)})

    def verdict(self) -> dict[str, Any]:
        """The summary's ``collisions``, ``referee`` and ``min_pair_distance_m``."""
        seen = ", ".join(sorted(self.sources)) or "none seen"
        return {
            "collisions": self.collisions,
            "referee": self.source if self.source == "truth" else f"pose ({seen})",
            "min_pair_distance_m": round(self.min_pair_m, 4) if self.min_pair_m < math.inf
            else None,
        }
