"""Corrections as data (``clickswarm learn``): the scripted player corrects a policy and
says so in its commands, an operator resume overrides a policy's pause, the miner reads
the corrections back, and a short loop writes its rounds, runs each round's tree in the
next round and plays the same rounds for the same seeds."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from conftest import Relay

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "operator"))

from swarm_operator.personas import ScriptedPlayer, get_persona  # noqa: E402

from deploy.learn import LearnOptions, learn  # noqa: E402
from miner.game import game_from_messages  # noqa: E402
from miner.mine import load_game, read_recording  # noqa: E402
from miner.vectors import training_set  # noqa: E402
from swarm import bus, messages  # noqa: E402
from swarm.agent import Agent, AgentOptions  # noqa: E402
from swarm.arena import TOP_SPEED_MPS  # noqa: E402
from swarm.arena import load_game as load_config  # noqa: E402
from swarm.messages import Command, Pose, RobotState  # noqa: E402
from swarm.policies import Decision, Observation  # noqa: E402

KEYS = bus.Keys()
DT_S = 0.1


def seen(rid: str, seq: int, x: float, y: float, goal: tuple[float, float],
         paused_by: str = "", policy: str = "mined:p.json") -> tuple[Pose, RobotState]:
    hx, hy = goal[0] - x, goal[1] - y
    n = math.hypot(hx, hy)
    v = 0.0 if paused_by else TOP_SPEED_MPS
    pose = Pose(robot=rid, seq=seq, t_s=seq * DT_S, x_m=x, y_m=y, yaw_rad=math.atan2(hy, hx),
                vx_mps=v * hx / n, vy_mps=v * hy / n, source="sim")
    state = RobotState(robot=rid, seq=seq, t_s=seq * DT_S,
                       mode="paused" if paused_by else "moving",
                       paused_by=paused_by, policy=policy, goal="p",  # type: ignore[arg-type]
                       remaining_m=n, wp_x_m=goal[0], wp_y_m=goal[1])
    return pose, state


def play(player: ScriptedPlayer, robots: dict[str, tuple[Pose, RobotState]],
         ticks: int, start: int = 0) -> list[Command]:
    sent: list[Command] = []
    for k in range(start, start + ticks):
        sent += player.step(k * DT_S, {r: p for r, (p, _) in robots.items()},
                            {r: s for r, (_, s) in robots.items()})
    return sent


def test_player_releases_a_robot_the_policy_holds_without_danger() -> None:
    # r1 held by its policy, r2 far away going elsewhere: nothing to wait for
    robots = {"r1": seen("r1", 1, 1.0, 1.0, (2.0, 1.0), paused_by="policy"),
              "r2": seen("r2", 1, 3.0, 2.0, (3.0, 0.5))}
    sent = play(ScriptedPlayer(get_persona("ranger"), seed=1), robots, 10)
    assert [(c.op, c.robot, c.intervention, c.policy_said) for c in sent] == [
        ("resume", "r1", True, "pause")]


def test_player_lets_a_hold_stand_while_the_danger_lasts() -> None:
    # r2 comes straight at r1, which its policy holds: the player agrees, no click
    robots = {"r1": seen("r1", 1, 1.0, 1.0, (2.0, 1.0), paused_by="policy"),
              "r2": seen("r2", 1, 1.5, 1.0, (0.5, 1.0))}
    player = ScriptedPlayer(get_persona("ranger"), seed=1)
    sent = play(player, robots, 10)
    assert [(c.op, c.robot) for c in sent] == [("pause", "r2")]  # r2 is the danger it sees
    assert sent[0].intervention and sent[0].policy_said == "go"


def test_a_pause_the_policy_made_meanwhile_is_no_intervention() -> None:
    # r2 comes at r1; the player decides to pause r1 (a reaction time before it can send
    # it), and the policy, deciding from the same view, holds r1 first: the pause goes
    # out to a robot its policy holds and corrects nothing (issue 23: these counted as
    # corrections, about half of a round's)
    player = ScriptedPlayer(get_persona("ranger"), seed=1)
    robots = {"r1": seen("r1", 1, 1.0, 1.0, (2.0, 1.0)),
              "r2": seen("r2", 1, 1.5, 1.0, (0.5, 1.0))}
    assert play(player, robots, 1) == [] and player.pending is not None
    whom = player.pending.robot
    pose, state = robots[whom]
    robots[whom] = seen(whom, 2, pose.x_m, pose.y_m, (state.wp_x_m, state.wp_y_m),
                        paused_by="policy")
    sent = play(player, robots, 6, start=1)
    assert [(c.op, c.robot, c.policy_said, c.intervention) for c in sent][:1] == [
        ("pause", whom, "go", False)]
    assert player.interventions == 0


def test_under_none_a_pause_is_an_intervention_its_resume_ends_it() -> None:
    robots = {"r1": seen("r1", 1, 1.0, 1.0, (2.0, 1.0), policy="none"),
              "r2": seen("r2", 1, 1.5, 1.0, (0.5, 1.0), policy="none")}
    player = ScriptedPlayer(get_persona("ranger"), seed=1)
    pause = play(player, robots, 6)  # its reaction: 0.4 s
    assert [(c.op, c.intervention, c.policy_said) for c in pause] == [("pause", True, "go")]
    assert pause[0].robot == "r2"
    gone = {"r1": seen("r1", 20, 3.0, 2.5, (3.5, 2.5), policy="none"),  # r1 went away
            "r2": seen("r2", 20, 1.5, 1.0, (0.5, 1.0), paused_by="operator", policy="none")}
    resume = play(player, gone, 10, start=20)
    assert ("resume", "r2", False, "go") in [(c.op, c.robot, c.intervention, c.policy_said)
                                             for c in resume]  # it ends a pause
    assert player.interventions == sum(c.op == "pause" for c in pause + resume)


class Holds:
    """A policy that pauses while ``hold`` is set."""

    name = "holds"
    reach_m = math.inf

    def __init__(self) -> None:
        self.hold = True

    def decide(self, obs: Observation) -> Decision:
        return Decision(not self.hold, "policy")

    def reset(self, *, seed: int | None = None) -> None:
        pass


def test_operator_resume_overrides_the_policy_until_it_lets_go_by_itself() -> None:
    game = load_config("close")
    agent = Agent(AgentOptions("r1", "close"), game, KEYS)
    agent.policy = policy = Holds()
    points = [messages.Point(id=p.id, x_m=p.x_m, y_m=p.y_m) for p in game.points]
    agent.handle("data", KEYS.auction("announce"), messages.encode(
        messages.Announce(round=0, points=points, robots=[])))
    agent.handle("data", KEYS.auction("award"), messages.encode(
        messages.Award(round=0, point="p1", robot="r1", cost_m=0.0)))
    relay = Relay("close").assign(agent)
    by: list[str] = []
    for k in range(40):
        if k == 5:
            relay.take(KEYS.robot("r1", "cmd"), Command(op="resume", issued_by="t", t_s=0.5,
                                                        robot="r1"))
        policy.hold = not 15 <= k < 20  # lets go by itself for a while, then holds again
        relay.step(agent, k)
        states = [m for _, m in agent.out if isinstance(m, RobotState)]
        agent.out.clear()
        by.append(states[-1].paused_by if states[-1].mode == "paused" else "go")
    assert set(by[1:5]) == {"policy"}  # held
    assert set(by[5:15]) == {"go"}  # the resume (with tick 5) overrides the hold
    assert set(by[15:20]) == {"go"}  # the policy lets go: the override is over
    assert set(by[20:]) == {"policy"}  # a new hold holds


def test_old_commands_decode_without_the_new_fields() -> None:
    cmd = messages.decode(Command, b'{"op":"pause","issued_by":"web","t_s":1.0,"robot":"r1"}')
    assert not cmd.intervention and cmd.policy_said == ""


def test_miner_reads_interventions_and_leaves_agreed_holds_out_of_no_click_vectors() -> None:
    items: list[tuple[str, object]] = []
    for k in range(30):
        items.append(("clock", messages.Tick.nth(k, DT_S, "lockstep")))
        held = "policy" if k < 20 else ""
        for rid, (pose, state) in {
                "r1": seen("r1", k, 1.0, 1.0, (2.0, 1.0), paused_by=held),
                "r2": seen("r2", k, 1.0 + 0.01 * k, 1.6, (3.0, 1.6))}.items():
            items += [(f"robot/{rid}/state", state), (f"robot/{rid}/pose", pose)]
    items.append(("robot/r1/cmd", Command(op="resume", issued_by="p", t_s=2.0, robot="r1",
                                          view_t_s=1.9, intervention=True,
                                          policy_said="pause")))
    items.append(("robot/r2/cmd", Command(op="pause", issued_by="p", t_s=2.5, robot="r2",
                                          view_t_s=2.4, intervention=True, policy_said="go")))
    game = game_from_messages(items)
    assert [(c.op, c.intervention, c.policy_said) for c in game.clicks] == [
        ("resume", True, "pause"), ("pause", True, "go")]
    ds = training_set([game], None, "relative")
    r1_held = {(int(s), r) for s, r in zip(ds.seq, ds.robot, strict=True)
            if r == "r1" and s < 20}
    assert sorted(ds.y.tolist()) == [0, 0, 0, 0, 0, 1]  # release 0, pause 1, 4 no-click
    assert r1_held == {(19, "r1")}  # only the release: r1's held ticks are no no-click vectors
    loop = training_set([game], None, "relative", dagger=True)  # as clickswarm learn mines
    label = {(int(s), r): int(y) for s, r, y in zip(loop.seq, loop.robot, loop.y, strict=True)}
    assert {s for (s, r), y in label.items() if r == "r1" and y} == set(range(19))  # kept held
    assert label[(19, "r1")] == 0 and label[(24, "r2")] == 1  # the release, the pause
    assert {s for s, _ in label} == set(range(30)) - {20, 21, 25, 26}  # clicks on their way
    assert sum(label.values()) == 20


def test_dagger_labels_every_tick_with_the_players_decision() -> None:
    # The defect of issue 23: the loop mined only the clicks (about 10 action vectors a
    # round) and two no-click vectors per click drawn across the game, robots metres apart;
    # the near passes the player watched and let go were never in the data, nor the ticks
    # it kept a robot paused. r2 passes r1 30 cm off (the player lets it), then r3 comes
    # at r1 head on and the player pauses r1 until it has passed.
    items: list[tuple[str, object]] = []
    for k in range(60):
        items.append(("clock", messages.Tick.nth(k, DT_S, "lockstep")))
        paused = "operator" if 27 <= k < 50 else ""
        for rid, (pose, state) in {
                "r1": seen("r1", k, 1.0, 1.0, (2.0, 1.0), paused_by=paused, policy="none"),
                "r2": seen("r2", k, 0.2 + 0.03 * k, 1.3, (3.0, 1.3), policy="none"),
                "r3": seen("r3", k, 2.0 - 0.03 * k, 1.0, (0.0, 1.0), policy="none")}.items():
            items += [(f"robot/{rid}/state", state), (f"robot/{rid}/pose", pose)]
    items.append(("robot/r1/cmd", Command(op="pause", issued_by="p", t_s=2.7, robot="r1",
                                          view_t_s=2.2, intervention=True, policy_said="go")))
    items.append(("robot/r1/cmd", Command(op="resume", issued_by="p", t_s=5.0, robot="r1",
                                          view_t_s=4.5, policy_said="go")))
    ds = training_set([game_from_messages(items)], None, "relative", dagger=True)
    label = {(int(s), r, o): int(y) for s, r, o, y in zip(ds.seq, ds.robot, ds.other, ds.y,
                                                          strict=True)}
    near_pass = [y for (s, r, o), y in label.items() if {r, o} == {"r1", "r2"} and s < 22]
    assert len(near_pass) >= 40 and not any(near_pass)  # the pass it let go: no action
    kept = [s for (s, r, o), y in label.items() if r == "r1" and y]
    assert {29, *range(38, 45)} <= set(kept)  # the ticks it kept r1 paused: action
    assert label[(22, "r1", "r3")] == 1 and label[(45, "r1", "r3")] == 0  # pause, release
    assert not any(label.get((s, "r1", "r3")) for s in range(50, 60))


def comparable(rounds: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rounds]


def test_short_loop_runs_each_rounds_tree_and_plays_the_same_for_the_same_seeds(
        tmp_path: Path) -> None:
    o = LearnOptions(player="scripted:ranger", out=tmp_path / "a", rounds=2,
                     configs=("A",), seeds=(1,), eval_seeds=())
    rounds = learn(o)
    doc = json.loads((o.out / "rounds.json").read_text())
    assert doc == rounds and [r["round"] for r in doc] == [1, 2]
    for r in doc:
        assert {"interventions_per_min", "mission_time_s", "pause_time_s", "collisions",
                "agreement_pct"} <= set(r)
        assert r["games"] == 1 and r["collisions"] == 0
    assert (o.out / "learning.png").stat().st_size > 0
    assert doc[0]["policy"] == "none"
    assert doc[1]["policy"] == "mined:round-1/policy.json"
    ran = {m.policy for _, m in read_recording(o.out / "round-2" / "rrd" / "A-1.rrd")
           if isinstance(m, RobotState)}
    assert ran == {f"mined:{o.out / 'round-1' / 'policy.json'}"}
    free, _ = load_game(o.out / "round-1" / "rrd" / "A-1.rrd")
    pauses = [c for c in free.clicks if c.op == "pause"]
    assert pauses and all(c.intervention and c.policy_said == "go" for c in pauses)
    assert doc[0]["interventions"] == len(pauses)
    corrected, _ = load_game(o.out / "round-2" / "rrd" / "A-1.rrd")
    assert doc[1]["interventions"] == sum(c.intervention for c in corrected.clicks)
    assert all(c.policy_said in ("go", "pause") for c in corrected.clicks if c.intervention)
    again = LearnOptions(player="scripted:ranger", out=tmp_path / "b", rounds=2,
                         configs=("A",), seeds=(1,), eval_seeds=())
    assert comparable(learn(again)) == comparable(rounds)
