"""``mined:FILE``: the decision tree mined from an operator's clicks (sections 3.3, 4).

Every tick the tree is evaluated on the robot's state vector against each other
robot, with the feature set the policy file names (:mod:`swarm.features`, the
same code the miner used). What a predicted click does is an option of the
spec, ``mined:FILE`` or ``mined:FILE@MODE``:

- ``hold`` (default): paused while the tree holds it for some neighbour;
- ``toggle``: as a human click, a predicted click pauses a moving robot and
  resumes a paused one.

Pair arbitration. A click in the training data is about one robot of a pair:
the player paused that one and let the other go. Deployed on every robot, both
trees may fire for the same pair, and two robots that each hold for the other
never move. So a pair gets one pause: this robot evaluates the tree for the
pair from both sides (its own vector against the neighbour, and the
neighbour's against it, from the neighbour's pose, velocity, waypoint and
mode on the bus) and holds only if its own side fires and either the other
side does not, or both do and this robot is the one to wait: as the scripted
players choose whom to pause, the robot whose standing still leaves the wider
gap (the distance of closest approach, within ``features.HORIZON_S``, of the
other on its course past this one standing), and with gaps within
``TIE_M`` the one second in the right-of-way order of ``fixed`` (the lower
robot id goes first). A neighbour that is
already paused has given way (to this robot or another) and does not hold
this robot; nor does a parked one (done, lost, idle: the planner routes
around it).

Either way a state is kept at least ``DWELL_S`` against chattering. Under the
tree sits one fixed safety rule, because a tree mined from a few games can miss
a case its player never met: the robot never drives toward an active robot
closer than ``GUARD_M`` (it pauses; facing a paused robot, the lower id plans
around it instead). No other hand rule sits on top of the tree.
"""

from __future__ import annotations

import math

from swarm.approach import closest_approach
from swarm.arena import TOP_SPEED_MPS
from swarm.auction import robot_order
from swarm.features import HORIZON_S, Body
from swarm.mined_tree import LEAF, MinedTree
from swarm.neighbour import Neighbour
from swarm.policies import Decision, Entry, Observation

DWELL_S = 1.0
GUARD_M = 0.25
TIE_M = 0.02
MODES = ("hold", "toggle")


def me(obs: Observation) -> Neighbour:
    """This robot as the others know it: its pose, velocity, mode and next waypoint."""
    return Neighbour(obs.robot, obs.x_m, obs.y_m, obs.vx_mps, obs.vy_mps,
                     mode="paused" if obs.paused else "moving", wp=obs.waypoint)


def tree_reach_m(tree: MinedTree) -> float:
    """How far the other robot of a pair can be when the tree clicks (m): the most, over
    its click leaves, of the bound that the tests on the way there put on the range (the
    range, or, in the relative set, the closest approach still to come: the range now is
    at most that plus the closing of two robots at top speed until then); math.inf when
    a click leaf bounds neither."""
    names, reach = tree.features, 0.0
    stack: list[tuple[int, dict[str, float]]] = [(0, {})]
    while stack:
        node, upper = stack.pop()
        if tree.children_left[node] == LEAF:
            if tree.leaf_class[node] == 1:
                bound = upper.get("range_cm", math.inf) / 100
                if "dca_cm" in upper:
                    tca = min(max(upper.get("tca_s", HORIZON_S), 0.0), HORIZON_S)
                    bound = min(bound, upper["dca_cm"] / 100 + 2 * TOP_SPEED_MPS * tca)
                reach = max(reach, bound)
            continue
        name, threshold = names[tree.feature[node]], tree.threshold[node]
        stack.append((tree.children_left[node],
                      {**upper, name: min(threshold, upper.get(name, math.inf))}))
        stack.append((tree.children_right[node], upper))
    return reach


def gap_standing(still: Neighbour, goes: Neighbour) -> float:
    """How near ``goes``, on its course at top speed, comes to ``still`` standing (m)."""
    vx, vy = Body.of(goes).intended_velocity()
    return float(closest_approach(still.x_m - goes.x_m, still.y_m - goes.y_m, -vx, -vy,
                                  HORIZON_S, signed=True).d_m)


class MinedPolicy:
    def __init__(self, spec: str) -> None:
        path, _, mode = spec.partition("@")
        mode = mode or "hold"
        if mode not in MODES:
            raise ValueError(f"policy mined:{spec}: mode {mode!r}; expected one of {MODES}")
        self.name = f"mined:{spec}"
        self.tree = MinedTree.load(path)
        self.features = self.tree.features_of
        self.reach_m = max(GUARD_M, tree_reach_m(self.tree))
        self.mode = mode
        self.reset()

    def reset(self, *, seed: int | None = None) -> None:
        self.paused = False
        self.since_s = -DWELL_S

    def fires(self, own: Neighbour, other: Neighbour) -> bool:
        """The tree's verdict for ``own`` against ``other``: would the player click ``own``?"""
        return self.tree.predict(self.features.vector(own, other).tolist())

    def holds(self, obs: Observation, own: Neighbour, n: Neighbour) -> bool:
        """The pair arbitration: does the pair (this robot, n) make this robot wait?"""
        if n.mode != "moving":
            return False          # paused: it gave way already; parked: planned around
        if not self.fires(own, n):
            return False
        if not self.fires(n, own):
            return True
        mine, theirs = gap_standing(own, n), gap_standing(n, own)
        if abs(mine - theirs) > TIE_M:
            return mine > theirs
        return robot_order(obs.robot) > robot_order(n.robot)

    def _clicks(self, obs: Observation) -> bool:
        own = me(obs)
        return any(self.holds(obs, own, n) for n in obs.others.values())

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
        if obs.t_s - self.since_s >= DWELL_S:
            click = self._clicks(obs)
            want = (not self.paused) if (self.mode == "toggle" and click) else \
                self.paused if self.mode == "toggle" else click
            if want != self.paused:
                self.paused, self.since_s = want, obs.t_s
        return Decision(not self.paused, "policy")


POLICY = Entry("mined", MinedPolicy, key="m", takes_argument=True,
               help="the mined decision tree: mined:FILE or mined:FILE@toggle")
