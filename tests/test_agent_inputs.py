"""Lockstep exactness, checked by each agent: a live robot's state (with its pose) of
tick k-1 must be in when tick k comes; one that is not (lost on the bus) is counted and
reported."""

from __future__ import annotations

from swarm import bus, messages
from swarm.agent import Agent, AgentOptions
from swarm.arena import load_game

KEYS = bus.Keys()


def feed(agent: Agent, key: str, msg) -> None:
    agent.handle("data", key, messages.encode(msg))


def tick(agent: Agent, k: int, mode: str = "lockstep") -> messages.RobotState:
    feed(agent, KEYS.clock, messages.Tick(seq=k, t_s=k * 0.1, dt_s=0.1, mode=mode))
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
