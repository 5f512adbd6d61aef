"""Collision-avoidance policies: conformance, determinism, the paper's fixed
range policy over the bus, run-time swap, no deadlock."""

from __future__ import annotations

import inspect
import json
import math
import threading
import time
from importlib.metadata import EntryPoint
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import Listener, game

from swarm import bus, messages, policies
from swarm.arena import load_game
from swarm.policies import Decision, Neighbour, Observation


@pytest.fixture(scope="module")
def tree_file(tmp_path_factory):
    """A small mined policy file: click when another robot is nearer than 30 cm."""
    from sklearn.tree import DecisionTreeClassifier

    from swarm.features import FEATURE_SETS
    from swarm.mined_tree import CLASSES, FORMAT, MinedTree

    rng = np.random.default_rng(0)
    X = rng.uniform([0, -3.2, -12, -12, -100, -100], [200, 3.2, 12, 12, 100, 100], (400, 6))
    y = (X[:, 0] < 30).astype(int)
    t = DecisionTreeClassifier(criterion="entropy", max_depth=3, random_state=0).fit(X, y).tree_
    units = FEATURE_SETS["paper"].units
    doc = {"format": FORMAT, "features": [{"name": f, "unit": u} for f, u in units.items()],
           "classes": list(CLASSES),
           "tree": {"children_left": t.children_left.tolist(),
                    "children_right": t.children_right.tolist(),
                    "feature": t.feature.tolist(), "threshold": t.threshold.tolist(),
                    "value": t.value[:, 0, :].tolist(),
                    "class": t.value[:, 0, :].argmax(axis=1).tolist()}}
    path = tmp_path_factory.mktemp("mined") / "policy.json"
    path.write_text(json.dumps(doc))
    MinedTree.load(path)
    return str(path)


def spec_for(name: str, tree_file: str) -> str:
    return f"{name}:{tree_file}" if name == "mined" else name


def observation(t_s: float, others: dict[str, Neighbour], **kw) -> Observation:
    base: dict[str, Any] = dict(
        robot="r1", t_s=t_s, dt_s=0.1, x_m=1.0, y_m=0.8, yaw_rad=0.0, vx_mps=0.12, vy_mps=0.0,
        waypoint=(2.0, 0.8), goal=(2.0, 0.8), remaining_m=1.0, others=others,
        grid=load_game("A").grid)
    base.update(kw)
    return Observation(**base)


def oncoming(x: float) -> dict[str, Neighbour]:
    return {"r2": Neighbour("r2", x, 0.8, -0.12, 0.0, 0.0, "moving", "", (0.5, 0.8))}


@pytest.mark.parametrize("name", policies.names())
def test_conformance(name, tree_file):
    policy = policies.make(spec_for(name, tree_file))
    policy.reset(seed=1)
    alone = policy.decide(observation(0.0, {}))
    assert isinstance(alone, Decision) and alone.go, "alone, every policy goes"
    done = policy.decide(observation(0.1, oncoming(1.1), waypoint=None, goal=None))
    assert done.go, "a robot with nothing to do is not paused"
    for msg in alone.send + done.send:
        assert isinstance(msg, messages.RightOfWay)


@pytest.mark.parametrize("name", policies.names())
def test_seeded_determinism(name, tree_file):
    def run():
        policy = policies.make(spec_for(name, tree_file))
        policy.reset(seed=7)
        out = []
        for k in range(40):
            d = policy.decide(observation(k * 0.1, oncoming(1.9 - 0.024 * k),
                                          x_m=1.0 + 0.0 * k))
            out.append((d.go, d.reason, tuple(messages.encode(m) for m in d.send)))
        return out

    assert run() == run()


def crowd(k: int, robots: int = 6) -> dict[str, Neighbour]:
    """Robots closing in on r1 from all round (a meeting, a click, a grown ORCA simulator)."""
    out = {}
    for i in range(robots):
        a = 2 * math.pi * i / robots
        x, y = 1.0 + (0.5 - 0.012 * k) * math.cos(a), 0.8 + (0.5 - 0.012 * k) * math.sin(a)
        out[f"r{i + 2}"] = Neighbour(f"r{i + 2}", x, y, -0.12 * math.cos(a), -0.12 * math.sin(a),
                                     0.0, "moving", "", (1.0, 0.8))
    return out


@pytest.mark.parametrize("name", policies.names())
def test_reset_restores_the_fresh_state(name, tree_file):
    """A policy that has decided for a while (a crowd closing in: meetings for fixed, clicks
    for mined, agents in ORCA's simulator) and is reset is a new one: the same state, and
    the same decisions on the same observations."""
    arena = load_game("A").arena
    used, fresh = (policies.make(spec_for(name, tree_file)) for _ in range(2))
    used.reset(seed=3)
    for k in range(30):
        used.decide(observation(k * 0.1, crowd(k), robot="r9", arena=arena))  # gives way
    used.reset(seed=3)
    fresh.reset(seed=3)
    assert vars(used) == vars(fresh)
    later = [observation(k * 0.1, oncoming(1.9 - 0.024 * k), arena=arena) for k in range(40)]
    assert [used.decide(o) for o in later] == [fresh.decide(o) for o in later]


@pytest.mark.parametrize("name", ["fixed", "ttc"])
def test_engineered_policies_pause_for_an_oncoming_robot(name):
    policy = policies.make(name)
    policy.reset(seed=0)
    decisions = [policy.decide(observation(k * 0.1, oncoming(1.25))) for k in range(3)]
    # it pauses, or (ttc, head on, the lower id) goes and plans around the other robot
    assert not all(d.go for d in decisions) or all(d.avoid for d in decisions)
    higher = policies.make(name)
    other = {"r0": Neighbour("r0", 1.25, 0.8, -0.12, 0.0, 0.0, "moving", "", (0.5, 0.8))}
    assert not all(higher.decide(observation(k * 0.1, other)).go for k in range(3))


def test_mined_pair_arbitration_one_pause_per_pair(tree_file):
    """Both trees fire (28 cm apart, the tree clicks under 30 cm), head on, so either one's
    stop leaves the same gap: only the higher id waits, and a neighbour that has given way
    does not hold the other."""
    low, high = policies.make(f"mined:{tree_file}"), policies.make(f"mined:{tree_file}")
    r2 = {"r2": Neighbour("r2", 1.28, 0.8, -0.12, 0.0, 0.0, "moving", "", (0.5, 0.8))}
    r1 = {"r1": Neighbour("r1", 1.0, 0.8, 0.12, 0.0, 0.0, "moving", "", (2.0, 0.8))}
    seen_by_r2 = dict(robot="r2", x_m=1.28, vx_mps=-0.12, waypoint=(0.5, 0.8), goal=(0.5, 0.8))
    assert [low.decide(observation(k * 0.1, r2)).go for k in range(3)] == [True] * 3
    assert [high.decide(observation(k * 0.1, r1, **seen_by_r2)).go for k in range(3)] == \
        [False] * 3
    gave_way = {"r2": Neighbour("r2", 1.28, 0.8, 0.0, 0.0, 0.0, "paused", "policy", (0.5, 0.8))}
    assert policies.make(f"mined:{tree_file}").decide(observation(0.0, gave_way)).go
    far = {"r2": Neighbour("r2", 1.5, 0.8, -0.12, 0.0, 0.0, "moving", "", (0.5, 0.8))}
    assert policies.make(f"mined:{tree_file}").decide(observation(0.0, far)).go


def test_mined_pair_arbitration_the_robot_whose_stop_leaves_the_wider_gap_waits(tree_file):
    """r2 crosses 25 cm ahead of r1: r1 standing, r2 passes it 25 cm off; r2 standing, r1
    would pass it 10 cm off. So r1 waits, though it has the lower id."""
    r1, r2 = policies.make(f"mined:{tree_file}"), policies.make(f"mined:{tree_file}")
    sees_r2 = {"r2": Neighbour("r2", 1.25, 0.7, 0.0, 0.12, 0.0, "moving", "", (1.25, 1.5))}
    sees_r1 = {"r1": Neighbour("r1", 1.0, 0.8, 0.12, 0.0, 0.0, "moving", "", (2.0, 0.8))}
    as_r2 = dict(robot="r2", x_m=1.25, y_m=0.7, vx_mps=0.0, vy_mps=0.12, waypoint=(1.25, 1.5),
                 goal=(1.25, 1.5))
    assert [r1.decide(observation(k * 0.1, sees_r2)).go for k in range(3)] == [False] * 3
    assert [r2.decide(observation(k * 0.1, sees_r1, **as_r2)).go for k in range(3)] == [True] * 3


@pytest.mark.parametrize("entry", [e for e in policies.entries() if e.params],
                         ids=lambda e: e.name)
def test_parameters_default_to_the_constants(entry):
    """A parameter's default is the factory's and the module's constant: the spec that spells
    it out makes the policy the bare name makes (so games without parameters are unchanged)."""
    plain = policies.make(entry.name)
    for name, param in entry.params.items():
        assert inspect.signature(entry.factory).parameters[name].default == param.default
        assert param.lo <= param.default <= param.hi and param.unit
        assert vars(policies.make(f"{entry.name}:{name}={param.default:g}")) == vars(plain)


def test_a_parameter_reaches_the_policy():
    from swarm.policies import fixed, orca, ttc

    assert (policies.make("fixed").range_m, fixed.RANGE_M) == (0.35, 0.35)
    near = policies.make("fixed:range_cm=25")
    assert near.range_m == 0.25 and near.reach_m == pytest.approx(0.27)
    assert policies.make("ttc:horizon_s=2").horizon_s == 2.0 and ttc.HORIZON_S == 4.0
    assert policies.make("orca:time_horizon_s=1").time_horizon_s == 1.0
    assert orca.TIME_HORIZON_S == 3.0
    # a robot 30 cm ahead: inside the paper's 35 cm, outside 25 cm
    assert not policies.make("fixed").decide(observation(0.0, oncoming(1.3))).go
    assert near.decide(observation(0.0, oncoming(1.3))).go
    assert policies.parse_team("r1=fixed:range_cm=25,r2=ttc", ["r1", "r2", "r3"]) == {
        "r1": "fixed:range_cm=25", "r2": "ttc", "r3": "none"}
    assert [policies.is_team(s) for s in ("fixed:range_cm=25", "mined:a=b.json", "r1=ttc")] \
        == [False, False, True]


@pytest.mark.parametrize("spec, says", [
    ("fixed:range_cm=200", "policy 'fixed:range_cm=200': range_cm=200 cm is out of bounds; "
     "expected 12 to 150 cm"),
    ("fixed:range", "policy 'fixed:range': fixed takes no argument; its parameters: "
     "fixed:PARAM=VALUE[:...], PARAM one of range_cm (cm, 12 to 150, default 35)"),
    ("ttc:range_cm=20", "policy 'ttc:range_cm=20': ttc has no parameter 'range_cm'; expected "
     "one of horizon_s (s, 0.5 to 30, default 4)"),
    ("orca:time_horizon_s=inf", "time_horizon_s=inf s is out of bounds; expected 0.5 to 30 s"),
    ("ttc:horizon_s=2:horizon_s=3", "horizon_s given twice"),
    ("none:x=1", "policy 'none:x=1': none takes no argument"),
    ("mined:" + "p" * 260, "266 characters; a policy spec travels on the bus, which carries "
     f"at most {messages.NAME_MAX_CHARS}"),
])
def test_a_bad_parameter_says_what_was_wrong(spec, says):
    with pytest.raises(ValueError) as err:
        policies.make(spec)
    assert str(err.value).endswith(says)


def test_unknown_policy_names_the_choices():
    with pytest.raises(ValueError, match="expected one of fixed, mined:FILE, none, orca, ttc"):
        policies.make("rvo")
    with pytest.raises(ValueError, match="expected mined:FILE"):
        policies.make("mined")


def test_a_policy_of_another_package_is_found_by_its_entry_point(tmp_path: Path,
                                                                 monkeypatch) -> None:
    """A lab's package names its policy's Entry under the entry points of group
    ``clickswarm.policies``; an entry that is not one, or takes a key in use, is refused
    with where it came from."""
    (tmp_path / "lab_policy.py").write_text(
        "from swarm.policies import GO, Entry\n"
        "class Wait:\n"
        "    name, reach_m = 'wait', 0.0\n"
        "    def decide(self, obs):\n        return GO\n"
        "    def reset(self, *, seed=None):\n        pass\n"
        "POLICY = Entry('wait', lambda _arg: Wait(), key='w', help='a lab policy')\n"
        "CLASH = Entry('clash', lambda _arg: Wait(), key='f', help='takes fixed key')\n"
        "NOT_ONE = 3\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    points: list[EntryPoint] = []
    monkeypatch.setattr(policies, "entry_points",
                        lambda group: points if group == policies.ENTRY_POINTS else [])
    try:
        points[:] = [EntryPoint("wait", "lab_policy:POLICY", policies.ENTRY_POINTS)]
        policies.registry.cache_clear()
        assert policies.names() == ["fixed", "mined", "none", "orca", "ttc", "wait"]
        assert policies.make("wait").decide(observation(0.0, oncoming(1.1))).go
        for value, error in (("CLASH", "key 'f'; module swarm.policies.fixed has name "
                                       "'fixed', key 'f'"),
                             ("NOT_ONE", "expected a swarm.policies.Entry, got int")):
            points[:] = [EntryPoint(value.lower(), f"lab_policy:{value}", policies.ENTRY_POINTS)]
            policies.registry.cache_clear()
            with pytest.raises(ValueError, match=f"entry point {value.lower()} = "
                               f"lab_policy:{value} .*{error}"):
                policies.names()
    finally:
        policies.registry.cache_clear()


@pytest.mark.parametrize("config", ["intersect", "close", "A", "C", "D"])
def test_fixed_never_collides(config):
    seeds = range(1, 11) if config in ("intersect", "close") else range(1, 4)
    for seed in seeds:
        s = game(config=config, policy="fixed", seed=seed)
        assert s["collisions"] == 0, (config, seed, s["min_pair_distance_m"])
        assert s["mission_complete"], (config, seed)


def test_heterogeneous_team_completes():
    s = game(config="A", policy="r1=fixed,r2=ttc,r3=none", seed=1)
    assert [r["policy"] for r in s["robots"].values()] == ["fixed", "ttc", "none"]
    assert s["mission_complete"] and s["collisions"] == 0


def test_no_deadlock_with_five_robots_on_d(tree_file):
    base = game(config="D", robots=5, policy="none", seed=1)
    assert base["mission_complete"]
    for name in policies.names():
        s = game(config="D", robots=5, policy=spec_for(name, tree_file), seed=1)
        assert s["mission_complete"], name
        assert s["sim_time_s"] <= 3 * base["sim_time_s"], (name, s["sim_time_s"])


def test_fixed_meeting_on_the_bus_lower_cost_moves_first(router):
    keys = bus.Keys()
    with bus.open_session(bus.BusOptions(connect=(router,))) as session:
        listen = Listener(session, keys, ["robot/*/row", "robot/*/pose"])
        listen.wait_subscribed(router)
        s = game(config="intersect", policy="fixed", seed=3, connect=router)
        listen.close()
    assert s["collisions"] == 0
    claims = [m for m in listen.of(messages.RightOfWay) if m.kind == "claim"]
    first = {(m.robot, m.other): m for m in reversed(claims)}
    assert ("r1", "r2") in first and ("r2", "r1") in first, claims
    a, b = first[("r1", "r2")], first[("r2", "r1")]
    assert a.t_s == b.t_s, "both robots claim on the tick they meet"
    key = lambda m: (m.alteration_cost_m, m.remaining_m, m.robot)  # noqa: E731
    winner, loser = (a, b) if key(a) < key(b) else (b, a)
    poses = {}
    for p in listen.of(messages.Pose):
        poses.setdefault(p.robot, []).append(p)

    def moved_after(robot: str, t: float) -> float | None:
        track = [p for p in poses[robot] if p.t_s >= t]
        for p in track:
            if math.hypot(p.x_m - track[0].x_m, p.y_m - track[0].y_m) > 0.02:
                return p.t_s
        return None

    tw, tl = moved_after(winner.robot, a.t_s), moved_after(loser.robot, a.t_s)
    assert tw is not None and tl is not None
    assert tw < tl, f"{winner.robot} (lower cost) moved at {tw}, {loser.robot} at {tl}"
    yields = [m for m in listen.of(messages.RightOfWay) if m.kind == "yield"]
    assert yields and yields[0].robot == loser.robot


SWAPPED = "fixed:range_cm=30"  # a spec with a parameter, as cmd set-policy sends it


def test_set_policy_command_swaps_next_tick(router):
    keys = bus.Keys()
    with bus.open_session(bus.BusOptions(connect=(router,))) as session:
        listen = Listener(session, keys, ["robot/r1/state", "event"])
        swapped = {}

        def swap():
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                states = listen.of(messages.RobotState)
                if states and states[-1].seq >= 30:
                    session.put(keys.robot("r1", "cmd"), messages.encode(messages.Command(
                        op="set_policy", policy=SWAPPED, issued_by="test", t_s=0.0,
                        robot="r1")))
                    swapped["seq"] = states[-1].seq
                    return
                time.sleep(0.001)

        listen.wait_subscribed(router)
        t = threading.Thread(target=swap)
        t.start()
        s = game(config="A", policy="none", seed=1, connect=router, mode="realtime",
                 max_sim_time_s=5.0)
        t.join(5)
        listen.close()
    states = listen.of(messages.RobotState)
    before = [m.policy for m in states if m.seq <= swapped["seq"]]
    assert set(before) == {"none"}
    changed = next(m for m in states if m.policy == SWAPPED)
    assert changed.seq <= swapped["seq"] + 2, "the swap takes effect from the next tick"
    assert all(m.policy == SWAPPED for m in states if m.seq >= changed.seq)
    events = [e for e in listen.of(messages.Event) if e.kind == "policy_changed"]
    assert events and events[0].detail["to"] == SWAPPED and events[0].robots == ["r1"]
    assert s["robots"]["r1"]["policy"] == SWAPPED
