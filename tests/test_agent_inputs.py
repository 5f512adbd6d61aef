"""What an agent steps by: the world's ``robot/<id>/@tick``, with the states of the robots
within the robot's reach and of every parked one (while it has a point to go to), the right
of way and commands for it;
every policy decides alike without the robots beyond its reach (so the relay misses
nobody); robots that cannot come within reach step several ticks at once; and a relayed
state older than the tick before is counted in lockstep."""

from __future__ import annotations

import json
import math
import random

import pytest
from conftest import Relay

from swarm import bus, messages
from swarm.agent import Agent, AgentOptions
from swarm.arena import TOP_SPEED_MPS, load_game
from swarm.auction import announced
from swarm.mined_tree import MinedTree
from swarm.policies import Neighbour, Observation, make
from swarm.policies.mined import MinedPolicy, tree_reach_m
from swarm.world import RELAY_MARGIN_M, World, WorldOptions

KEYS = bus.Keys()


def state(robot: str, k: int, x: float, y: float = 1.0, mode: str = "moving",
          reach_m: float | None = 0.5) -> messages.RobotState:
    return messages.RobotState(
        robot=robot, seq=k, t_s=k * 0.1, mode=mode, paused_by="", policy="none",  # type: ignore[arg-type]
        goal="p", remaining_m=1.0, reach_m=reach_m, pose=messages.Pose(
            robot=robot, seq=k, t_s=k * 0.1, x_m=x, y_m=y, yaw_rad=0.0, vx_mps=0.1,
            vy_mps=0.0, source="sim"))


def test_each_robot_gets_the_others_within_its_reach_the_parked_ones_and_its_mail():
    relay = Relay("D", robots=6)
    reach = 0.37 + RELAY_MARGIN_M
    placed = {"r1": (1.0, "moving", 0.37), "r2": (1.0 + reach - 0.01, "moving", None),
              "r3": (1.0 + reach + 0.01, "moving", 0.37), "r4": (4.0, "done", 0.37),
              "r5": (4.2, "moving", 0.37), "r6": (2.5, "done", 0.37)}
    for robot, (x, mode, r) in placed.items():
        relay.take(KEYS.robot(robot, "state"), state(robot, 4, x, mode=mode, reach_m=r))
    relay.world.robots["r5"].lost = True
    relay.take(KEYS.robot("r2", "row"), messages.RightOfWay(
        robot="r2", other="r1", kind="claim", remaining_m=1.0, alteration_cost_m=0.0, t_s=0.4))
    relay.take(KEYS.robot("r1", "cmd"), messages.Command(op="pause", issued_by="op", t_s=0.4,
                                                         robot="r1"))
    relay.take(KEYS.fleet_cmd, messages.Command(op="resume", issued_by="op", t_s=0.4))
    relay.take(KEYS.robot("r3", "pose"), messages.Pose(
        robot="r3", seq=4, t_s=0.4, x_m=2.2, y_m=1.0, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0,
        source="tracker"))
    relay.world.robots["r1"].assigned = ["p3", "p1"]
    ticks = relay.tick(5)
    assert set(ticks) == {r.id for r in relay.world.game.robots}  # every robot, lost or not
    doc = json.loads(ticks["r1"])  # read with a plain JSON decoder, as an outsider would
    assert doc["tick"] == {"seq": 5, "t_s": 0.5, "dt_s": 0.1, "mode": "lockstep"}
    assert [s["robot"] for s in doc["others"]] == ["r2", "r4", "r5", "r6"]  # not r3: beyond
    # a parked robot with no point left plans no more: only who is within its reach (r5)
    assert [s.robot for s in messages.decode(messages.RobotTick, ticks["r4"]).others] == ["r5"]
    assert [(r["robot"], r["kind"]) for r in doc["rows"]] == [("r2", "claim")]
    assert [c["op"] for c in doc["commands"]] == ["pause", "resume"]
    assert doc["poses"] == [] and doc["assigned"] == ["p3", "p1"] and doc["lost"] == ["r5"]
    r2 = messages.decode(messages.RobotTick, ticks["r2"])  # its reach is unbounded: everyone
    assert [s.robot for s in r2.others] == ["r1", "r3", "r4", "r5", "r6"]
    assert r2.rows == [] and [c.op for c in r2.commands] == ["resume"]
    r3 = messages.decode(messages.RobotTick, ticks["r3"])
    assert [p.source for p in r3.poses] == ["tracker"] and r3.poses[0].x_m == 2.2
    assert relay.tick(6)["r1"] == relay.tick(6)["r1"]
    assert json.loads(relay.tick(6)["r1"])["commands"] == []  # each command goes once
    # a policy swap: its tick has everyone (the new policy's reach comes with its next state)
    relay.take(KEYS.robot("r1", "cmd"), messages.Command(op="set_policy", issued_by="op",
                                                         t_s=0.6, robot="r1", policy="ttc"))
    swap = json.loads(relay.tick(7)["r1"])
    assert [s["robot"] for s in swap["others"]] == ["r2", "r3", "r4", "r5", "r6"]
    assert [s["robot"] for s in json.loads(relay.tick(8)["r1"])["others"]] == ["r2", "r4", "r5",
                                                                               "r6"]
    relay.world.robots["r4"].assigned = ["p2"]  # a lost robot's point, auctioned again
    assert [s["robot"] for s in json.loads(relay.tick(9)["r4"])["others"]] == ["r5", "r6"]


def test_an_agent_decides_by_the_states_of_its_tick_and_counts_stale_ones():
    relay = Relay("A")
    agent = Agent(AgentOptions("r1", "A", policy="ttc"), load_game("A"), KEYS)  # reach 1 m
    seen = []  # where each decision saw r2
    decide = agent.policy.decide
    agent.policy.decide = lambda obs: (  # type: ignore[method-assign]
        seen.append(obs.others["r2"].x_m if "r2" in obs.others else None), decide(obs))[1]
    here = agent.drive.state()
    for k in range(3):
        relay.take(KEYS.robot("r2", "state"), state("r2", k, here.x_m + 0.3 + k * 0.01,
                                                    here.y_m))
        relay.take(KEYS.robot("r3", "state"), state("r3", min(k, 1), here.x_m + 0.4,
                                                    here.y_m))
        relay.step(agent, k + 1)
    assert seen == pytest.approx([here.x_m + 0.30, here.x_m + 0.31, here.x_m + 0.32])
    out = [m for _, m in agent.out if isinstance(m, messages.RobotState)]
    assert out[-1].seq == 3 and out[-1].late_inputs == 1  # r3's state of tick 2 never came
    relay.world.robots["r3"].lost = True
    relay.take(KEYS.robot("r2", "state"), state("r2", 3, here.x_m + 0.33, here.y_m))
    relay.step(agent, 4)
    out = [m for _, m in agent.out if isinstance(m, messages.RobotState)]
    assert out[-1].late_inputs == 1  # a lost robot is not counted
    assert agent.others["r3"].lost and agent.lost == {"r3"}
    assert agent.handle("data", KEYS.relay("r2"), relay.tick(5)["r2"]) is None
    assert agent.t_s == pytest.approx(0.4)  # another robot's tick is not its own


def test_a_tick_ahead_of_the_announce_sets_the_robot_off_all_the_same():
    """The announce and the awards come on another subscription than the tick, handled on
    another of the agent's threads: tick 0 may come first. Its ``assigned`` is enough for
    the robot to set off at tick 0, so a game of pre-assigned points (intersect: no bids
    hold tick 0 back) is one game however those threads ran."""
    relay = Relay("intersect")
    relay.world.robots["r1"].assigned = ["p1"]
    agent = Agent(AgentOptions("r1", "intersect", policy="fixed"), load_game("intersect"),
                  KEYS)
    relay.step(agent, 0)
    first = [m for _, m in agent.out if isinstance(m, messages.RobotState)]
    assert [(s.seq, s.mode, s.goal) for s in first] == [(0, "moving", "p1")]
    announce = messages.Announce(round=0, robots=[],
                                 points=[announced(p) for p in agent.game.points])
    agent.handle("data", KEYS.auction("announce"), messages.encode(announce))
    agent.handle("data", KEYS.auction("award"), messages.encode(
        messages.Award(round=0, point="p1", robot="r1", cost_m=0.0)))
    assert agent.tour == ["p1"] and agent.goal == "p1"  # the late ones change nothing


def test_a_window_lasts_until_two_robots_could_come_within_reach_or_one_be_done():
    relay = Relay("D", robots=2)
    world = relay.world
    world.seq, world.t_s = 5, 0.5
    for robot in world.robots.values():
        robot.alive = True
    world.robots["r1"].assigned, world.robots["r2"].assigned = ["p1", "p2"], ["p3", "p4"]

    def place(x2: float, reach: float | None = 0.37, remaining: float = 2.0) -> int:
        relay.take(KEYS.robot("r1", "state"), state("r1", 4, 1.0, reach_m=reach))
        relay.take(KEYS.robot("r2", "state"), messages.RobotState(
            **{**messages.to_dict(state("r2", 4, x2, reach_m=0.37)), "goal": "p3",
               "remaining_m": remaining, "pose": state("r2", 4, x2).pose}))
        return world.window()

    step = 2 * TOP_SPEED_MPS * 0.1  # both at top speed, straight at each other
    gap = 0.37 + RELAY_MARGIN_M
    assert place(1.0 + gap + 4.5 * step) == 5  # tick 5 + 4 hears the states of 5 + 3
    assert place(1.0 + gap + 0.5 * step) == 1
    assert place(1.0 + gap - 0.01) == 1
    assert place(4.0) == 10  # --lookahead: at most 10
    assert place(4.0, reach=None) == 1  # an unbounded reach hears everyone, every tick
    world.robots["r2"].assigned = ["p3"]  # its last point, 0.3 m away: done in 24 ticks
    assert place(4.0, remaining=0.3 + 0.01) == 10
    assert place(4.0, remaining=0.06 + 0.01 + 1e-9) == 5
    relay.take(KEYS.fleet_cmd, messages.Command(op="pause", issued_by="op", t_s=0.4))
    assert place(4.0) == 1  # a command for it: from the next tick on
    relay.tick(5)
    world.alive_others.add("operator:web")
    assert place(4.0) == 1  # an operator may send one at any time


class _Inbox:
    """Hands the world what it is given, one item a get (nothing more: a timeout)."""

    def __init__(self, *items: tuple[str, str, bytes]) -> None:
        self.items = list(items)

    def get(self, timeout: float) -> tuple[str, str, bytes] | None:
        return self.items.pop(0) if self.items else None


def test_a_lagging_recorder_delays_a_window_and_does_not_shorten_it():
    """A window's length comes from the game alone: with the recorder behind, the world
    waits for its report and then sends the window the game gives (a window cut short to
    the recorder's lag made a recorded game on a busy host another game than its run)."""
    world = World(WorldOptions("D", 2, wait_for=("recorder",)), load_game("D", 2), KEYS,
                  lambda k, m: None, inbox=None)
    world.seq, world.t_s = 5, 0.5
    for robot in world.robots.values():
        robot.alive = True
    world.robots["r1"].assigned, world.robots["r2"].assigned = ["p1", "p2"], ["p3", "p4"]
    for robot, x in (("r1", 1.0), ("r2", 4.0)):
        world.handle("data", KEYS.robot(robot, "state"),
                     messages.encode(state(robot, 4, x, reach_m=0.37)))
    slack = world.barrier.slack
    world.barrier.up.add("recorder")
    world.barrier.ack("recorder", 4 - slack)  # on disk: what tick 5 needs, no more
    report = messages.RecorderStatus(seq=4, t_s=0.4)  # all of the tick before on disk
    world.inbox = _Inbox(("data", KEYS("recorder/status"), messages.encode(report)))
    half = slack // 2  # with a recorder, a window is at most half its slack
    assert world.window() == half < 10
    assert world.barrier.acks["recorder"] == 4 and not world.inbox.items  # it waited
    world.barrier.ack("recorder", 5 + half - 1 - slack)  # just enough on disk: no wait
    world.inbox = _Inbox(("data", KEYS("recorder/status"), messages.encode(report)))
    assert world.window() == half and world.inbox.items


def _scene(rng: random.Random) -> Observation:
    g = load_game("D")
    x, y = rng.uniform(0.5, 4.3), rng.uniform(0.5, 2.7)
    wp = (x + rng.uniform(-0.5, 0.5), y + rng.uniform(-0.5, 0.5))
    others = {}
    for i in range(8):
        ox, oy = x + rng.uniform(-1.6, 1.6), y + rng.uniform(-1.6, 1.6)
        heading, speed = rng.uniform(-math.pi, math.pi), rng.choice([0.0, TOP_SPEED_MPS])
        mode = rng.choice(["moving", "moving", "paused", "idle", "done"])
        others[f"r{i + 2}"] = Neighbour(f"r{i + 2}", ox, oy, speed * math.cos(heading),
                                        speed * math.sin(heading), 0.0, mode, "",
                                        (ox + rng.uniform(-0.4, 0.4), oy + rng.uniform(-0.4, 0.4)))
    return Observation(robot="r1", t_s=5.0, dt_s=0.1, x_m=x, y_m=y, yaw_rad=0.0,
                       vx_mps=0.0, vy_mps=0.0, waypoint=wp, goal=wp, remaining_m=1.0,
                       others=others, grid=g.grid, arena=g.arena)


def _tree(path, features: list[str], feature: list[int], threshold: list[float],
          cls: list[int], left: list[int], right: list[int]) -> str:
    doc = {"format": "clickswarm-policy", "version": 1, "features": features,
           "classes": ["no_action", "action"],
           "tree": {"children_left": left, "children_right": right, "feature": feature,
                    "threshold": threshold, "value": [[1, 1]] * len(left), "class": cls}}
    path.write_text(json.dumps(doc))
    return str(path)


RELATIVE = ["range_cm", "bearing_rad", "closing_cmps", "tca_s", "dca_cm", "other_mode"]


def test_no_policy_looks_beyond_its_reach(tmp_path):
    # relative: dca_cm <= 20 and tca_s <= 3 -> action, so the range is at most
    # 0.20 + 2 x 0.12 m/s x 3 s = 0.92 m
    near_miss = _tree(tmp_path / "rel.json", RELATIVE, [4, 3, -2, -2, -2], [20, 3, -2, -2, -2],
                      [0, 0, 1, 0, 0], [1, 2, -1, -1, -1], [4, 3, -1, -1, -1])
    paper = _tree(tmp_path / "paper.json", ["range_cm", "theta_rad", "vx_cmps", "vy_cmps",
                                            "hx_cm", "hy_cm"],
                  [0, -2, -2], [45, -2, -2], [0, 1, 0], [1, -1, -1], [2, -1, -1])
    unbounded = _tree(tmp_path / "any.json", RELATIVE, [1, -2, -2], [0, -2, -2], [0, 1, 1],
                      [1, -1, -1], [2, -1, -1])
    assert tree_reach_m(MinedTree.load(near_miss)) == pytest.approx(0.92)
    assert MinedPolicy(paper).reach_m == pytest.approx(0.45)
    assert math.isinf(MinedPolicy(unbounded).reach_m)
    rng = random.Random(7)
    specs = ["none", "fixed", "ttc", "orca", f"mined:{near_miss}", f"mined:{paper}"]
    differs = dict.fromkeys(specs, 0)
    for _ in range(150):
        obs = _scene(rng)
        for spec in specs:
            reach = make(spec).reach_m
            within = {r: n for r, n in obs.others.items()
                      if obs.range_to(n) <= reach or n.mode in ("done", "lost")}
            full, cut = make(spec), make(spec)
            a = full.decide(obs)
            b = cut.decide(Observation(**{**obs.__dict__, "others": within}))
            assert a == b, (spec, obs)
            differs[spec] += len(within) != len(obs.others)
    assert all(differs[s] > 50 for s in specs), differs  # the cut did leave robots out
