"""The features a mined tree sees: one definition for the miner and the agents.

A state vector describes one robot (``own``) against one other robot
(``other``); the miner labels it with ``clicked`` (section 3.2), the deployed
policy asks the tree about it (section 3.3). Both call :meth:`FeatureSet.vector`
here, on columns of numpy arrays (the miner, all ticks and pairs at once: a
:class:`Body`) or on two robots as known (an agent, itself and one neighbour: a
:class:`swarm.neighbour.Neighbour` each), so what was learned and what is deployed agree.

Two sets, chosen with ``clickswarm mine --features``:

- ``paper`` (default), the paper's section 3.2: ``<range_cm, theta_rad,
  vx_cmps, vy_cmps, hx_cm, hy_cm>``: the distance to the other robot, the
  bearing to it in the arena frame, this robot's velocity, and its vector to
  its next waypoint.
- ``relative``: what a player watching from above sees of the pair:
  ``<range_cm, bearing_rad, closing_cmps, tca_s, dca_cm, other_mode>``: the
  distance, the bearing to the other robot relative to this robot's heading
  (its course to its next waypoint), the closing speed, the time and distance
  of closest approach if both keep their velocities (within ``HORIZON_S``), and
  the other robot's mode. This robot's velocity is the one it would have if it
  went (top speed toward its next waypoint, zero once done), so pausing the
  robot does not change its own vector; the other's is the one it has. The
  time is signed: negative once the closest approach is past (the pair
  recedes), when the distance of closest approach, the least still to come, is
  the distance now; so a passing pair that is already past, its danger over,
  is told apart from one still to pass as near.

Modes are coded by their index in ``MODES`` (moving 0, paused 1, idle 2,
done 3, lost 4).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm.approach import closest_approach
from swarm.arena import TOP_SPEED_MPS
from swarm.neighbour import Neighbour

MODES = ("moving", "paused", "idle", "done", "lost")
HORIZON_S = 10.0
DEFAULT_SET = "paper"


@dataclass(frozen=True)
class Body:
    """The columns the features are computed from: one robot's (floats) or many robots'
    over many ticks at once (arrays of one shape, the miner's). One robot as known is a
    :class:`Neighbour`; :meth:`of` makes its columns."""

    x_m: Any
    y_m: Any
    vx_mps: Any            # measured velocity
    vy_mps: Any
    wx_m: Any              # next waypoint (the position itself when there is none)
    wy_m: Any
    mode: Any = 0          # index into MODES

    @classmethod
    def of(cls, robot: Neighbour) -> Body:
        """A robot's columns; without a waypoint, its position stands for it."""
        wx, wy = robot.wp if robot.wp is not None else (robot.x_m, robot.y_m)
        return cls(robot.x_m, robot.y_m, robot.vx_mps, robot.vy_mps, wx, wy,
                   mode_code(robot.mode))

    def intended_velocity(self, moving_only: bool = False) -> tuple[Any, Any]:
        """Top speed toward the next waypoint while moving or paused (only while moving
        with ``moving_only``), else zero."""
        hx, hy = self.wx_m - self.x_m, self.wy_m - self.y_m
        norm = np.hypot(hx, hy)
        goes = np.asarray(self.mode) <= (0 if moving_only else 1)
        scale = np.where((norm > 1e-9) & goes, TOP_SPEED_MPS / np.maximum(norm, 1e-9), 0.0)
        return hx * scale, hy * scale


def _paper(own: Body, other: Body) -> list[Any]:
    dx, dy = other.x_m - own.x_m, other.y_m - own.y_m
    return [100.0 * np.hypot(dx, dy), np.arctan2(dy, dx), 100.0 * own.vx_mps,
            100.0 * own.vy_mps, 100.0 * (own.wx_m - own.x_m), 100.0 * (own.wy_m - own.y_m)]


def _relative(own: Body, other: Body) -> list[Any]:
    dx, dy = other.x_m - own.x_m, other.y_m - own.y_m
    ux, uy = own.intended_velocity()
    ox, oy = other.intended_velocity(moving_only=True)
    rvx, rvy = ox - ux, oy - uy
    rng = np.hypot(dx, dy)
    heading = np.arctan2(own.wy_m - own.y_m, own.wx_m - own.x_m)
    bearing = np.angle(np.exp(1j * (np.arctan2(dy, dx) - heading)))
    closing = -(dx * rvx + dy * rvy) / np.maximum(rng, 1e-9)
    tca, dca = closest_approach(dx, dy, rvx, rvy, HORIZON_S, signed=True)
    return [100.0 * rng, bearing, 100.0 * closing, tca, 100.0 * dca,
            np.asarray(other.mode, dtype=np.float64)]


@dataclass(frozen=True)
class FeatureSet:
    """Named features with units and descriptions, and the function that computes them."""

    name: str
    features: tuple[str, ...]
    units: dict[str, str]
    descriptions: dict[str, str]
    compute: Callable[[Body, Body], list[Any]]

    def vector(self, own: Body | Neighbour, other: Body | Neighbour) -> np.ndarray:
        """The features of ``own`` against ``other``, stacked on the last axis."""
        own, other = (b if isinstance(b, Body) else Body.of(b) for b in (own, other))
        return np.stack(np.broadcast_arrays(*self.compute(own, other)), axis=-1)


FEATURE_SETS: dict[str, FeatureSet] = {fs.name: fs for fs in (
    FeatureSet("paper", ("range_cm", "theta_rad", "vx_cmps", "vy_cmps", "hx_cm", "hy_cm"),
               {"range_cm": "cm", "theta_rad": "rad", "vx_cmps": "cm/s", "vy_cmps": "cm/s",
                "hx_cm": "cm", "hy_cm": "cm"},
               {"range_cm": "distance between the two robots",
                "theta_rad": "bearing from this robot to the other, arena frame, atan2(dy, dx)",
                "vx_cmps": "this robot's velocity, x",
                "vy_cmps": "this robot's velocity, y",
                "hx_cm": "this robot's vector to its next waypoint, x (waypoint - position)",
                "hy_cm": "this robot's vector to its next waypoint, y (waypoint - position)"},
               _paper),
    FeatureSet("relative", ("range_cm", "bearing_rad", "closing_cmps", "tca_s", "dca_cm",
                            "other_mode"),
               {"range_cm": "cm", "bearing_rad": "rad", "closing_cmps": "cm/s", "tca_s": "s",
                "dca_cm": "cm", "other_mode": "code"},
               {"range_cm": "distance between the two robots",
                "bearing_rad": "bearing to the other robot relative to this robot's heading "
                               "(its course to its next waypoint), -pi..pi, left positive",
                "closing_cmps": "closing speed, positive when approaching (this robot at "
                                "top speed on its course, the other as it moves)",
                "tca_s": "time of closest approach at constant velocities, "
                         f"-{HORIZON_S:g}..{HORIZON_S:g}, negative once past (receding)",
                "dca_cm": "distance of closest approach at constant velocities, the least "
                          "still to come (the distance now once past)",
                "other_mode": "the other robot's mode: " + ", ".join(
                    f"{i} {m}" for i, m in enumerate(MODES))},
               _relative),
)}
FEATURES = FEATURE_SETS[DEFAULT_SET].features


def feature_set(name: str) -> FeatureSet:
    """The feature set called ``name``; ValueError names the known ones."""
    try:
        return FEATURE_SETS[name]
    except KeyError:
        raise ValueError(f"feature set {name!r} unknown; expected one of "
                         f"{', '.join(FEATURE_SETS)}") from None


def mode_code(mode: str) -> int:
    return MODES.index(mode) if mode in MODES else 0


def state_vector(x_m: float, y_m: float, vx_mps: float, vy_mps: float,
                 wp: tuple[float, float] | None, other_x_m: float,
                 other_y_m: float) -> tuple[float, ...]:
    """The paper's vector of one robot against one other (scalars)."""
    wx, wy = (x_m, y_m) if wp is None else wp
    own = Body(x_m, y_m, vx_mps, vy_mps, wx, wy)
    other = Body(other_x_m, other_y_m, 0.0, 0.0, other_x_m, other_y_m)
    return tuple(float(v) for v in FEATURE_SETS["paper"].vector(own, other))


__all__ = ["FEATURES", "FEATURE_SETS", "HORIZON_S", "MODES", "Body", "FeatureSet",
           "feature_set", "mode_code", "state_vector"]
