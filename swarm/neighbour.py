"""Another robot as one robot, or an operator watching, knows it.

The one record of "what I know of another robot": where it is, how it moves, what it is
doing and where it heads next. The policies see the others as these
(``Observation.others``); the features take them (:meth:`swarm.features.FeatureSet.vector`);
the scripted operators perceive every robot as one (``swarm_operator.personas``). An agent
builds them from the states and poses the world relays it; a persona from what it sees,
with its noise. At the bottom of ``swarm``, beside the messages they come from, so each of
those imports it downward.
"""

from __future__ import annotations

from dataclasses import dataclass

from swarm.messages import PausedBy, RobotMode


@dataclass(frozen=True)
class Neighbour:
    """Another robot as known: its latest pose and state."""

    robot: str
    x_m: float
    y_m: float
    vx_mps: float  # its velocity as known (a persona's: the motion it sees, zero when stopped)
    vy_mps: float
    age_s: float = 0.0  # how old the pose is
    mode: RobotMode = "moving"  # from its RobotState
    paused_by: PausedBy = ""
    wp: tuple[float, float] | None = None  # its next waypoint; None when it has none

    @property
    def active(self) -> bool:
        """Still on its way to a goal (moving, or paused and about to move)."""
        return self.mode in ("moving", "paused") and self.paused_by != "operator"
