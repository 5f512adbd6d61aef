"""Scripted operators' decisions on synthetic robot states (no bus)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
from conftest import drive_straight

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "operator"))

from swarm_operator.personas import PERSONAS, ScriptedPlayer, get_persona  # noqa: E402

from swarm.arena import TOP_SPEED_MPS  # noqa: E402
from swarm.messages import Pose, RobotState  # noqa: E402

DT_S = 0.1


def robot(rid: str, seq: int, x: float, y: float, goal: tuple[float, float],
          paused: bool = False) -> tuple[Pose, RobotState]:
    hx, hy = goal[0] - x, goal[1] - y
    n = math.hypot(hx, hy) or 1.0
    v = 0.0 if paused else TOP_SPEED_MPS
    pose = Pose(robot=rid, seq=seq, t_s=seq * DT_S, x_m=x, y_m=y, yaw_rad=math.atan2(hy, hx),
                vx_mps=v * hx / n, vy_mps=v * hy / n, source="sim")
    state = RobotState(robot=rid, seq=seq, t_s=seq * DT_S,
                       mode="paused" if paused else "moving",
                       paused_by="operator" if paused else "", policy="none", goal="p",
                       remaining_m=n, wp_x_m=goal[0], wp_y_m=goal[1])
    return pose, state


def crossing(player: ScriptedPlayer, ticks: int) -> tuple[list, float]:
    """r1 and r2 on paths that cross at (2.4, 0.8) at the same moment; the player may pause.

    Returns the commands with their tick times and the closest the two came."""
    starts = {"r1": (1.95, 0.35), "r2": (1.95, 1.25)}
    goals = {"r1": (2.85, 1.25), "r2": (2.85, 0.35)}
    pos = dict(starts)
    paused = {"r1": False, "r2": False}
    sent, closest = [], math.inf
    for seq in range(ticks):
        seen = {rid: robot(rid, seq, *pos[rid], goals[rid], paused[rid]) for rid in pos}
        cmds = player.step((seq + 1) * DT_S, {r: p for r, (p, _) in seen.items()},
                           {r: s for r, (_, s) in seen.items()})
        for c in cmds:
            sent.append(c)
            paused[c.robot] = c.op == "pause"
        drive_straight(pos, goals, paused, DT_S)
        closest = min(closest, math.dist(pos["r1"], pos["r2"]))
    return sent, closest


@pytest.mark.parametrize("name", sorted(PERSONAS))
def test_persona_pauses_one_robot_on_a_collision_course_then_resumes_it(name: str) -> None:
    persona = PERSONAS[name]
    sent, closest = crossing(ScriptedPlayer(persona, seed=3), ticks=200)
    assert [c.op for c in sent][:2] == ["pause", "resume"]
    pause, resume = sent[0], sent[1]
    assert pause.robot == resume.robot
    assert pause.issued_by == f"scripted:{name}"
    # sent one reaction time after what it saw
    assert pause.t_s - pause.view_t_s == pytest.approx(persona.reaction_s + DT_S, abs=DT_S)
    assert closest > 0.12 + 0.02, "the pause came too late: the robots touched"
    assert resume.t_s > pause.t_s + 1.0


def test_without_an_operator_the_crossing_robots_collide() -> None:
    class Nobody(ScriptedPlayer):
        def step(self, t_s, poses, states):  # type: ignore[override]
            return []

    _, closest = crossing(Nobody(PERSONAS["ranger"]), ticks=200)
    assert closest < 0.12


def test_persona_waits_its_reaction_time_and_attends_to_one_action_at_a_time() -> None:
    player = ScriptedPlayer(PERSONAS["header"], seed=0)
    a = robot("r1", 10, 2.25, 0.65, (2.85, 1.25))  # 0.21 m from the crossing
    b = robot("r2", 10, 2.25, 0.95, (2.85, 0.35))
    poses, states = {"r1": a[0], "r2": b[0]}, {"r1": a[1], "r2": b[1]}
    t0 = 1.1
    first = player.step(t0, poses, states)
    assert first == [] and player.pending is not None
    steps = []
    for k in range(1, 20):
        steps.append(player.step(t0 + k * DT_S, poses, states))
        if steps[-1]:
            break
    waited = len(steps) * DT_S
    assert [c.op for c in steps[-1]] == ["pause"]
    assert waited == pytest.approx(PERSONAS["header"].reaction_s, abs=DT_S + 1e-9)


def test_same_seed_same_decisions_other_seed_other_noise() -> None:
    def run(seed: int) -> list[tuple[str, str, float]]:
        sent, _ = crossing(ScriptedPlayer(PERSONAS["ranger"], seed=seed), ticks=150)
        return [(c.op, c.robot, c.t_s) for c in sent]

    assert run(5) == run(5)
    p1, p2 = ScriptedPlayer(PERSONAS["ranger"], seed=1), ScriptedPlayer(PERSONAS["ranger"],
                                                                          seed=2)
    assert p1.rng.normal() != p2.rng.normal()


def test_unknown_persona_names_the_choices() -> None:
    assert get_persona("scripted:ranger").name == "ranger"
    with pytest.raises(ValueError, match="scripted:ranger"):
        get_persona("nobody")


@pytest.mark.parametrize("name", sorted(PERSONAS))
def test_scripted_player_keeps_policy_free_robots_apart(name: str) -> None:
    """A real game (``play --operator scripted:NAME``): robots with no policy of their
    own cross on ``intersect``; without an operator they collide (test_game.py)."""
    from conftest import game

    for seed in (1, 2, 3):
        s = game(config="intersect", policy="none", seed=seed, operator=f"scripted:{name}")
        assert s["collisions"] == 0 and s["mission_complete"], (name, seed)
        assert s["operators"][f"scripted-{name}"]["commands"] >= 1
