"""``orca``: Optimal Reciprocal Collision Avoidance, decentralized, through RVO2.

ORCA (van den Berg, Guy, Lin & Manocha, "Reciprocal n-body collision
avoidance", ISRR 2009; the RVO2 library) is the field's standard
velocity-modulating baseline, the comparison the paper names as future work.
Each robot, every tick, gives the velocity obstacle of every neighbour within
``NEIGHBOUR_M`` a half-plane of permitted velocities (taking half of the change
that avoids it, trusting the other to take the other half) and picks the
permitted velocity closest to its preferred one: toward its next waypoint at top
speed. How far ahead it looks for other robots is ``TIME_HORIZON_S`` (parameter
``time_horizon_s``, 3 s by default: ``orca:time_horizon_s=1``).

Decentralized: there is no shared simulator. Each agent runs RVO2 (``pyrvo``)
over what it knows from the bus: this robot (its pose and velocity) and its
neighbours' latest poses and velocities (``Observation.others``); only this
robot's new velocity is used, as ``Decision.velocity``, which the agent's
unicycle follows (:func:`swarm.drive.follow_velocity`). Both robots of a pair
see the same two poses and velocities (the ones of the last tick), so their
half-planes are the reciprocal pair ORCA's guarantee is about.

Sizes. ORCA keeps two robots' centres ``2 * RADIUS_M`` = 16 cm apart (the
keep-out of the other policies, ``KEEP_OUT_M``): the 6 cm robot radius plus a
2 cm margin for what ORCA's model does not have. ORCA assumes a robot moves at
the velocity it chose; ours is a unicycle, which drives while turning only
within 30 degrees of that velocity (``FOLLOW_TOLERANCE_RAD``): the tick's
displacement is then off by at most 0.12 m/s * 0.1 s * sin 30 deg = 6 mm, and
ORCA solves again from the true poses the next tick. The margin is three such
ticks of error per robot.

Walls. The planner's waypoints keep the centre 10 cm from walls
(``CLEARANCE_M``), but ORCA's velocity leaves the waypoint line, so the walls
are RVO2 obstacles: one rectangle per wall segment of the arena, with its
thickness. RVO2 never relaxes an obstacle's half-plane, so the chosen velocity
keeps the centre ``RADIUS_M`` (8 cm) from every wall surface within
``TIME_HORIZON_OBST_S`` while a line of the planner (10 cm) is always
permitted. That bounds the deviation by the walls themselves rather than by a
hand-set limit, the same for any arena file. When the robot has
been pushed out of sight of its waypoint (behind a doorway's edge), the
preferred velocity aims at the first waypoint of a path from where it is.

A neighbour that will not move (done, idle, lost, paused by the operator) is a
robot at rest to ORCA, which it still keeps 16 cm from; when it stands in the
way, the agent also plans around it (``Decision.avoid``), since ORCA alone
would stop behind a robot that sits on the straight line to the waypoint.
"""

from __future__ import annotations

import math

import pyrvo

from swarm.arena import TOP_SPEED_MPS, Arena, Wall
from swarm.neighbour import Neighbour
from swarm.planner import NoPath, line_of_sight, plan
from swarm.policies import GO, Decision, Entry, Observation, Param
from swarm.policies.geometry import KEEP_OUT_M

RADIUS_M = KEEP_OUT_M / 2  # robot radius 6 cm + 2 cm margin
NEIGHBOUR_M = 1.0
MAX_NEIGHBOURS = 10
TIME_HORIZON_S = 3.0
TIME_HORIZON_OBST_S = 1.0
DEFAULT_DT_S = 0.1  # the first tick has dt 0
STEERS_MPS = 1e-3  # a velocity this close to the preferred one is plain waypoint following


def wall_polygon(wall: Wall, thickness_m: float) -> list[tuple[float, float]]:
    """The wall segment as a rectangle of its thickness, square ends, counterclockwise."""
    dx, dy = wall.x1 - wall.x0, wall.y1 - wall.y0
    length = math.hypot(dx, dy)
    ux, uy = dx / length * thickness_m / 2, dy / length * thickness_m / 2
    nx, ny = -uy, ux
    return [(wall.x0 - ux - nx, wall.y0 - uy - ny), (wall.x1 + ux - nx, wall.y1 + uy - ny),
            (wall.x1 + ux + nx, wall.y1 + uy + ny), (wall.x0 - ux + nx, wall.y0 - uy + ny)]


def _towards(here: tuple[float, float], target: tuple[float, float], dt_s: float,
             speed: float = TOP_SPEED_MPS) -> tuple[float, float]:
    """Velocity toward ``target`` at ``speed``, slower on the last tick so as to stop on it."""
    dx, dy = target[0] - here[0], target[1] - here[1]
    d = math.hypot(dx, dy)
    if d < 1e-9:
        return 0.0, 0.0
    s = min(speed, d / dt_s)
    return s * dx / d, s * dy / d


def _parked(k: int) -> tuple[float, float]:
    """Where an unused agent of the simulator waits: far from the arena and each other."""
    return -1000.0 - 10.0 * k, -1000.0


class Orca:
    name = "orca"
    reach_m = NEIGHBOUR_M  # its neighbours, and (within 2 * KEEP_OUT_M) the parked in the way

    def __init__(self, time_horizon_s: float = TIME_HORIZON_S) -> None:
        self.time_horizon_s = time_horizon_s
        self.reset()

    def reset(self, *, seed: int | None = None) -> None:
        """Forget the simulator: the next decision builds a fresh one, as a new policy's."""
        self._sim: pyrvo.RVOSimulator | None = None
        self._arena: Arena | None = None

    def _simulator(self, arena: Arena | None) -> pyrvo.RVOSimulator:
        """One RVO2 simulator per arena (a new one after a reset), its walls processed once.
        Its agents are kept and moved each tick, never removed: pyrvo 0.4.3's
        ``clear_agents`` frees the agents but leaves them in RVO2's k-d tree, which only
        ever appends, so the next step reads freed memory."""
        if self._sim is None or arena != self._arena:
            sim = pyrvo.RVOSimulator()
            for wall in arena.walls if arena is not None else ():
                sim.add_obstacle(wall_polygon(wall, arena.wall_thickness_m))  # type: ignore[union-attr]
            sim.process_obstacles()
            self._sim, self._arena = sim, arena
        return self._sim

    def _target(self, obs: Observation) -> tuple[float, float]:
        """The next waypoint, or, out of its sight, the first waypoint of a path to it."""
        assert obs.waypoint is not None
        here = (obs.x_m, obs.y_m)
        if obs.grid is None or line_of_sight(obs.grid, here, obs.waypoint):
            return obs.waypoint
        try:
            return plan(obs.grid, here, obs.waypoint).waypoints[0]
        except NoPath:
            return obs.waypoint

    def decide(self, obs: Observation) -> Decision:
        if obs.waypoint is None:
            return GO
        dt = obs.dt_s or DEFAULT_DT_S
        here = (obs.x_m, obs.y_m)
        target = self._target(obs)
        preferred = _towards(here, target, dt)
        near = [n for n in obs.others.values() if obs.range_to(n) < NEIGHBOUR_M]
        sim = self._simulator(obs.arena)
        sim.set_time_step(dt)
        self._place(sim, 0, here, (obs.vx_mps, obs.vy_mps), preferred)
        for k, n in enumerate(near, start=1):
            v = (n.vx_mps, n.vy_mps) if n.active else (0.0, 0.0)
            self._place(sim, k, (n.x_m, n.y_m), v, v)
        for k in range(len(near) + 1, sim.get_num_agents()):
            self._place(sim, k, _parked(k), (0.0, 0.0), (0.0, 0.0))
        sim.do_step()
        velocity = sim.get_agent_velocity(0).to_tuple()
        avoid = tuple((n.x_m, n.y_m) for n in near if self._in_the_way(obs, n, preferred))
        if target == obs.waypoint and math.dist(velocity, preferred) < STEERS_MPS:
            return Decision(True, avoid=avoid)
        return Decision(True, avoid=avoid, velocity=(float(velocity[0]), float(velocity[1])))

    def _place(self, sim: pyrvo.RVOSimulator, k: int, position: tuple[float, float],
               velocity: tuple[float, float], preferred: tuple[float, float]) -> None:
        """Agent ``k`` of the simulator (added on first need) at this pose and velocity."""
        while sim.get_num_agents() <= k:
            sim.add_agent(_parked(sim.get_num_agents()), NEIGHBOUR_M, MAX_NEIGHBOURS,
                          self.time_horizon_s, TIME_HORIZON_OBST_S, RADIUS_M, TOP_SPEED_MPS)
        sim.set_agent_position(k, position)
        sim.set_agent_velocity(k, velocity)
        sim.set_agent_pref_velocity(k, preferred)

    @staticmethod
    def _in_the_way(obs: Observation, n: Neighbour, preferred: tuple[float, float]) -> bool:
        """A robot that will not move, near and ahead on the way to the waypoint."""
        if n.active or obs.range_to(n) > 2 * KEEP_OUT_M:
            return False
        return (n.x_m - obs.x_m) * preferred[0] + (n.y_m - obs.y_m) * preferred[1] > 0


def factory(_argument: str, *, time_horizon_s: float = TIME_HORIZON_S) -> Orca:
    return Orca(time_horizon_s)


POLICY = Entry("orca", factory, key="o",
               help="ORCA (RVO2) over the neighbours known from the bus; steers a velocity",
               params={"time_horizon_s": Param(TIME_HORIZON_S, "s", 0.5, 30.0)})
