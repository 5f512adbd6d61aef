"""Lockstep exactness, checked by each agent: a live robot's state (with its pose) of
tick k-1 must be in when tick k comes; one that is not (lost on the bus) is counted and
reported."""

from __future__ import annotations

import pytest

from swarm import bus, messages
from swarm.agent import Agent, AgentOptions
from swarm.arena import load_game

KEYS = bus.Keys()


def feed(agent: Agent, key: str, msg) -> None:
    agent.handle("data", key, messages.encode(msg))


def tick(agent: Agent, k: int, mode: str = "lockstep") -> messages.RobotState:
    """Tick k, stepped at once (as the agent's loop does when the inputs are overdue)."""
    feed(agent, KEYS.clock, messages.Tick(seq=k, t_s=k * 0.1, dt_s=0.1, mode=mode))
    if agent.pending is not None:
        agent.step_overdue()
    states = [m for _, m in agent.out if isinstance(m, messages.RobotState)]
    agent.out.clear()
    return states[-1]


def state(robot: str, k: int) -> messages.RobotState:
    return messages.RobotState(
        robot=robot, seq=k, t_s=k * 0.1, mode="moving", paused_by="", policy="none", goal="p",
        remaining_m=1.0, pose=messages.Pose(robot=robot, seq=k, t_s=k * 0.1, x_m=1.0 + k * 0.01,
                                            y_m=2.0, yaw_rad=0.0, vx_mps=0.1, vy_mps=0.0,
                                            source="sim"))


def test_a_missing_state_of_the_tick_before_is_counted_and_a_lost_robot_is_not():
    agent = Agent(AgentOptions("r1", "A"), load_game("A"), KEYS)
    assert tick(agent, 0).late_inputs == 0
    for k in (0, 1):
        feed(agent, KEYS.robot("r2", "state"), state("r2", k))
        feed(agent, KEYS.robot("r3", "state"), state("r3", k))
        assert tick(agent, k + 1).late_inputs == 0
    feed(agent, KEYS.robot("r2", "state"), state("r2", 2))     # r3's state of tick 2 is lost
    assert tick(agent, 3).late_inputs == 1
    assert tick(agent, 4).late_inputs == 3                      # both missing now
    feed(agent, KEYS.event, messages.Event(kind="robot_lost", t_s=0.4, robots=["r3"]))
    feed(agent, KEYS.robot("r2", "state"), state("r2", 4))
    assert tick(agent, 5).late_inputs == 3                      # a lost robot is not waited for


def test_realtime_ticks_are_not_checked():
    agent = Agent(AgentOptions("r1", "A"), load_game("A"), KEYS)
    feed(agent, KEYS.robot("r2", "state"), state("r2", 0))
    for k in range(5):
        assert tick(agent, k, mode="realtime").late_inputs == 0


def test_a_tick_waits_for_a_state_that_it_overtook_and_keeps_the_next_ones_for_later():
    agent = Agent(AgentOptions("r1", "A"), load_game("A"), KEYS)
    seen = []  # where each decision saw r2
    decide = agent.policy.decide
    agent.policy.decide = lambda obs: (  # type: ignore[method-assign]
        seen.append(obs.others["r2"].x_m if "r2" in obs.others else None), decide(obs))[1]
    feed(agent, KEYS.auction("announce"), messages.Announce(
        round=0, points=[messages.Point(id="p1", x_m=2.0, y_m=2.0)], robots=[]))
    feed(agent, KEYS.auction("award"), messages.Award(round=0, point="p1", robot="r1",
                                                      cost_m=0.0))
    tick(agent, 0)
    feed(agent, KEYS.robot("r2", "state"), state("r2", 0))
    feed(agent, KEYS.robot("r3", "state"), state("r3", 0))
    tick(agent, 1)
    feed(agent, KEYS.robot("r2", "state"), state("r2", 1))
    feed(agent, KEYS.clock, messages.Tick(seq=2, t_s=0.2, dt_s=0.1, mode="lockstep"))
    assert agent.pending is not None and agent.out == []  # r3's state of tick 1 is not in
    feed(agent, KEYS.robot("r2", "state"), state("r2", 2))  # r2 already stepped tick 2
    feed(agent, KEYS.robot("r3", "state"), state("r3", 1))
    assert agent.pending is None
    out = [m for _, m in agent.out if isinstance(m, messages.RobotState)]
    assert out[-1].seq == 2 and out[-1].late_inputs == 0
    assert seen[-1] == pytest.approx(1.01)  # r2 as of tick 1, not its later state of tick 2
    assert agent.others["r2"].state.seq == 2  # taken after the step
