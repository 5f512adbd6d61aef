"""``mined:FILE``: the decision tree mined from an operator's clicks (sections 3.3, 4).

Every tick the tree is evaluated on the robot's state vector against each other
robot (``swarm.features``). What a predicted click does is an option of the
spec, ``mined:FILE`` or ``mined:FILE@MODE``:

- ``hold`` (default): paused while the tree predicts a click for any neighbour;
- ``toggle``: as a human click, a predicted click pauses a moving robot and
  resumes a paused one.

Either way a state is kept at least ``DWELL_S`` against chattering. Under the
tree sits one fixed safety rule, because a tree mined from a few games can miss
a case its player never met: the robot never drives toward an active robot
closer than ``GUARD_M`` (it pauses; facing a paused robot, the lower id plans
around it instead). Against
deadlock: parked robots (done or lost) are left to the planner, which routes
around them; a neighbour that is itself paused by its policy and has a higher
id does not hold this robot (the lower id goes first); and a pause never lasts
more than ``MAX_PAUSE_S`` (then the robot goes for ``DWELL_S``).
"""

from __future__ import annotations

from swarm.arena import TOP_SPEED_MPS
from swarm.auction import robot_order
from swarm.features import state_vector
from swarm.policies import Decision, Neighbour, Observation, register
from swarm.tree import MinedTree

DWELL_S = 1.0
MAX_PAUSE_S = 5.0
GUARD_M = 0.25
MODES = ("hold", "toggle")


class MinedPolicy:
    def __init__(self, spec: str) -> None:
        path, _, mode = spec.partition("@")
        mode = mode or "hold"
        if mode not in MODES:
            raise ValueError(f"policy mined:{spec}: mode {mode!r}; expected one of {MODES}")
        self.name = f"mined:{spec}"
        self.tree = MinedTree.load(path)
        self.mode = mode
        self.reset()

    def reset(self, *, seed: int | None = None) -> None:
        self.paused = False
        self.since_s = -DWELL_S

    def _counts(self, obs: Observation, n: Neighbour) -> bool:
        if n.mode in ("done", "lost", "idle"):
            return False
        yields_to_me = n.mode == "paused" and n.paused_by == "policy" and \
            robot_order(obs.robot) < robot_order(n.robot)
        return not yields_to_me

    def _clicks(self, obs: Observation) -> bool:
        return any(self.tree.predict(state_vector(obs.x_m, obs.y_m, obs.vx_mps, obs.vy_mps,
                                                  obs.waypoint, n.x_m, n.y_m))
                   for n in obs.others.values() if self._counts(obs, n))

    def _guard(self, obs: Observation) -> Decision | None:
        """The safety rule: None when clear, else pause or go around a paused robot."""
        vx, vy = obs.intended_velocity(TOP_SPEED_MPS)
        around = []
        for n in obs.others.values():
            if n.mode in ("done", "lost", "idle") or obs.range_to(n) >= GUARD_M:
                continue
            if (n.x_m - obs.x_m) * vx + (n.y_m - obs.y_m) * vy <= 0:
                continue  # not driving toward it
            if n.mode == "paused" and robot_order(obs.robot) < robot_order(n.robot):
                around.append((n.x_m, n.y_m))
            else:
                return Decision(False, "policy")
        return Decision(True, avoid=tuple(around)) if around else None

    def decide(self, obs: Observation) -> Decision:
        if obs.waypoint is None:
            self.paused = False
            return Decision(True)
        decision = self._tree_decision(obs)
        if not decision.go:
            return decision
        return self._guard(obs) or decision

    def _tree_decision(self, obs: Observation) -> Decision:
        held = obs.t_s - self.since_s
        if self.paused and held >= MAX_PAUSE_S:
            self.paused, self.since_s = False, obs.t_s
        elif held >= DWELL_S:
            click = self._clicks(obs)
            want = (not self.paused) if (self.mode == "toggle" and click) else \
                self.paused if self.mode == "toggle" else click
            if want != self.paused:
                self.paused, self.since_s = want, obs.t_s
        return Decision(not self.paused, "policy")


register("mined", MinedPolicy, takes_argument=True,
         help="the mined decision tree: mined:FILE or mined:FILE@toggle")
