"""``clickswarm cmd``: the console's commands from a shell. The core (what goes on which
key, whether a state shows it, the line printed) on hand-made states; then the command
against a realtime game, seen in the robots' states and in the game's recording, and
against a bus with no game."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable

import pytest
from conftest import GOLDEN, Lines, clickswarm, stop_process

from swarm import bus
from swarm.command import (
    Awaiting,
    NoAnswer,
    command,
    outcome,
    policy_spec,
    request,
    shows,
    targets,
)
from swarm.messages import Command, Event, RobotState, Tick, decode, encode
from swarm.recording import reader

CLI = [sys.executable, "-m", "clickswarm"]
KEYS = bus.Keys()


def state(robot: str = "r1", t_s: float = 1.0, mode: str = "moving", paused_by: str = "",
          policy: str = "fixed") -> RobotState:
    return RobotState(robot=robot, seq=round(t_s * 10), t_s=t_s, mode=mode,  # type: ignore[arg-type]
                      paused_by=paused_by, policy=policy, goal="p1",  # type: ignore[arg-type]
                      remaining_m=1.0)


# ---- the core ---------------------------------------------------------------------------


def test_the_command_is_the_consoles_on_its_key():
    key, cmd = command(request("pause", "r1"), KEYS, 12.3)
    assert key == "clickswarm/default/robot/r1/cmd"
    assert encode(cmd) == (b'{"op":"pause","issued_by":"cli","t_s":12.3,"robot":"r1",'
                           b'"policy":"","view_t_s":null,"intervention":false,'
                           b'"policy_said":""}')
    key, cmd = command(request("set_policy", "all", "ttc", "script"), bus.Keys("lab"), 4.0)
    assert key == "clickswarm/lab/fleet/cmd"
    assert cmd == Command(op="set_policy", issued_by="script", t_s=4.0, robot="", policy="ttc")
    # what a script sends by hand with z_put: only op, issued_by and t_s are required
    assert decode(Command, b'{"op":"resume","issued_by":"sh","t_s":0}') == Command(
        op="resume", issued_by="sh", t_s=0.0)


@pytest.mark.parametrize("args, says", [
    (("set_policy", "r2", "psychic"), "policy 'psychic': unknown; expected one of"),
    (("set_policy", "r2", "mined"), "policy 'mined': expected mined:FILE"),
    (("set_policy", "r2", "fixed:x"), "policy 'fixed:x': fixed takes no argument"),
    (("set_policy", "r2", "r2=ttc"), "policy 'r2=ttc': expected one policy spec"),
    (("set_policy", "r2", "mined:/no/such.json"), "policy file /no/such.json: no such file"),
    (("pause", "r 1"), "robot 'r 1': expected all or a robot id"),
    (("pause", "1r"), "robot '1r': expected all or a robot id"),
    (("pause", "r1", "", ""), "--as '': expected a name of 1 to 256 characters"),
    (("pause", "r1", "", "x" * 257), "--as 'xxxxxxxx"),
    (("toggle", "r1"), "command 'toggle': expected one of pause, resume, set_policy"),
])
def test_a_bad_request_says_what_was_wrong(args, says):
    with pytest.raises(ValueError) as err:
        request(*args)
    assert str(err.value).startswith(says)


def test_a_mined_policy_file_goes_as_an_absolute_path(monkeypatch):
    monkeypatch.chdir(GOLDEN / "games")
    assert policy_spec("mined:ranger_policy.json@toggle") == \
        f"mined:{GOLDEN / 'games' / 'ranger_policy.json'}@toggle"
    assert policy_spec("orca") == "orca"


def test_targets_are_the_robot_or_every_one_seen():
    assert targets(request("pause", "all"), ["r2", "r1", "r2"]) == ["r1", "r2"]
    assert targets(request("pause", "r3"), []) == ["r3"]  # nobody seen: wait for it anyway
    with pytest.raises(NoAnswer, match=r"^robot r9: not among the live robots of this game "
                                       r"\(r1, r2\)$"):
        targets(request("pause", "r9"), ["r1", "r2"])
    with pytest.raises(NoAnswer, match="no robot in the game"):
        targets(request("pause", "all"), [])


@pytest.mark.parametrize("req, st, shown", [
    (request("pause", "r1"), state(paused_by="operator"), True),
    (request("pause", "r1"), state(mode="paused", paused_by="policy"), False),
    (request("pause", "r1"), state(mode="done"), True),  # no goal: cannot show a pause
    (request("resume", "r1"), state(mode="paused", paused_by="operator"), False),
    (request("resume", "r1"), state(mode="paused", paused_by="right_of_way"), True),
    (request("set_policy", "r1", "ttc"), state(policy="fixed"), False),
    (request("set_policy", "r1", "ttc"), state(policy="ttc"), True),
])
def test_a_state_shows_the_command_or_not(req, st, shown):
    _, cmd = command(req, KEYS, 0.5)
    assert shows(req, cmd, st) is shown
    older = state(t_s=0.5, mode=st.mode, paused_by=st.paused_by, policy=st.policy)
    assert not shows(req, cmd, older)  # a state of the command's own tick is older than it


def test_the_line_says_what_happened():
    pause, resume = request("pause", "r1"), request("resume", "r1")
    policy = request("set_policy", "r1", "ttc")
    assert outcome(pause, state(t_s=12.34, mode="paused", paused_by="operator"), None) == \
        "r1 paused (operator) at t 12.3 s"
    assert outcome(pause, state(t_s=3.0, mode="done"), None) == \
        "r1 done (no goal) at t 3.0 s: a pause shows once it has one"
    assert outcome(resume, state(t_s=2.0), None) == "r1 resumed at t 2.0 s (moving)"
    assert outcome(resume, state(t_s=2.0, mode="paused", paused_by="policy"), None) == \
        "r1 resumed at t 2.0 s (paused by policy)"
    assert outcome(policy, state(t_s=5.0, policy="ttc"), state(t_s=4.9)) == \
        "r1 policy fixed -> ttc at t 5.0 s"
    assert outcome(policy, state(t_s=5.0, policy="ttc"), None) == "r1 policy ttc at t 5.0 s"
    assert outcome(policy, state(t_s=5.0, policy="ttc"), state(t_s=4.9, policy="ttc")) == \
        "r1 already runs ttc at t 5.0 s"


def test_awaiting_every_robot_of_the_fleet():
    req = request("pause", "all")
    _, cmd = command(req, KEYS, 1.0)
    waiting = Awaiting(req, cmd, ["r1", "r2", "r3"])
    assert waiting.see(state("r1", 1.0, "paused", "operator")) is None  # the command's tick
    assert waiting.see(state("r1", 1.1, "paused", "operator")) == \
        "r1 paused (operator) at t 1.1 s"
    assert waiting.see(state("r1", 1.2, "paused", "operator")) is None  # once
    assert waiting.see(state("r9", 1.2, "paused", "operator")) is None  # not waited for
    assert waiting.see(state("r2", 1.1)) is None  # not yet
    assert not waiting.done
    assert waiting.missing(2.0, "clickswarm/default/fleet/cmd") == (
        "no state from r3; the states of r2 do not show it within 2 s of the pause on "
        "clickswarm/default/fleet/cmd (waited for paused_by operator after t 1.0 s)")
    assert waiting.see(state("r2", 1.2, "paused", "operator")) is not None
    assert waiting.see(state("r3", 1.2, "done")) is not None
    assert waiting.done


def test_a_set_policy_not_shown_says_why_it_may_be():
    req = request("set_policy", "r2", "ttc")
    _, cmd = command(req, KEYS, 1.0)
    waiting = Awaiting(req, cmd, ["r2"])
    waiting.see(state("r2", 1.1, policy="fixed"))
    assert waiting.missing(2.0, "K").startswith(
        "the states of r2 do not show it (an agent that cannot load a policy drops the "
        "command and counts it in its state's dropped) within 2 s of the set_policy on K "
        "(waited for policy ttc after t 1.0 s)")


# ---- on the bus -------------------------------------------------------------------------


def cmd(*args: str) -> tuple[subprocess.CompletedProcess, float]:
    """``clickswarm cmd ARGS`` run to its end, and how long it took (s)."""
    start = time.monotonic()
    done = subprocess.run([*CLI, "cmd", *args], capture_output=True, text=True, timeout=30)
    return done, time.monotonic() - start


class States:
    """The robots' states as the test hears them, read in the order they came."""

    def __init__(self, session) -> None:
        self.inbox = bus.Inbox(session)
        self.inbox.subscribe(KEYS.robot("*", "state"))

    def until(self, robot: str, wanted: Callable[[RobotState], bool],
              timeout: float = 5.0) -> RobotState:
        """The next state of ``robot`` that is ``wanted``, within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        for _ in range(100_000):
            item = self.inbox.get(timeout=max(0.0, deadline - time.monotonic()))
            if item is None:
                break
            st = decode(RobotState, item[2])
            if st.robot == robot and wanted(st):
                return st
        raise AssertionError(f"no state of {robot} as wanted within {timeout} s")


def test_commands_reach_a_running_game_and_its_recording(tmp_path):
    out = tmp_path / "game.rrd"
    play = clickswarm("play", "--config", "A", "--mode", "realtime", "--policy", "fixed",
                      "--record", str(out), "--max-sim-time", "60",
                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        endpoint = Lines(play.stderr).wait_for(
            r"^clickswarm: bus (tcp/127\.0\.0\.1:\d+) session default ", 60.0)[1]
        with bus.open_session(bus.BusOptions(connect=(endpoint,))) as session:
            states = States(session)
            try:  # the bus is up before the agents: the game is on once they report
                states.until("r3", lambda s: True, timeout=30.0)
                done, _ = cmd("pause", "r1", "--connect", endpoint)
                assert (done.returncode, done.stderr) == (0, "")
                assert done.stdout.endswith(" s\n") and \
                    done.stdout.startswith("r1 paused (operator) at t ")
                states.until("r1", lambda s: s.paused_by == "operator" and s.mode == "paused")

                done, _ = cmd("resume", "r1", "--connect", endpoint)
                assert (done.returncode, done.stderr) == (0, "")
                assert done.stdout.startswith("r1 resumed at t ")
                states.until("r1", lambda s: s.paused_by != "operator")

                done, _ = cmd("set-policy", "r2", "ttc", "--connect", endpoint)
                assert (done.returncode, done.stderr) == (0, "")
                assert done.stdout.startswith("r2 policy fixed -> ttc at t ")
                states.until("r2", lambda s: s.policy == "ttc")

                done, took = cmd("pause", "r9", "--connect", endpoint)
                assert (done.returncode, done.stdout) == (1, "") and took < 5
                assert done.stderr == ("clickswarm cmd: error: robot r9: not among the live "
                                       "robots of this game (r1, r2, r3)\n")

                done, _ = cmd("pause", "all", "--connect", endpoint, "--as", "script")
                assert (done.returncode, done.stderr) == (0, "")
                lines = sorted(done.stdout.splitlines())
                assert [line.split(" at t ")[0] for line in lines] == \
                    [f"r{i} paused (operator)" for i in (1, 2, 3)]
                for robot in ("r1", "r2", "r3"):
                    states.until(robot, lambda s: s.paused_by == "operator")
            finally:
                states.inbox.close()
        play.send_signal(signal.SIGTERM)
        play.wait(30)
    finally:
        stop_process(play)

    recorded = list(reader.read_messages(out))
    ticks = {msg.t_s for _, msg in recorded if isinstance(msg, Tick)}
    sent = [(key, msg) for key, msg in recorded if isinstance(msg, Command)]
    assert [(key, c.op, c.robot, c.policy, c.issued_by) for key, c in sent] == [
        ("robot/r1/cmd", "pause", "r1", "", "cli"),
        ("robot/r1/cmd", "resume", "r1", "", "cli"),
        ("robot/r2/cmd", "set_policy", "r2", "ttc", "cli"),
        ("fleet/cmd", "pause", "", "", "script"),
    ]
    assert all(c.t_s in ticks and c.view_t_s is None for _, c in sent)  # a tick of the game
    robot_states = [msg for _, msg in recorded if isinstance(msg, RobotState)]
    paused = [s for s in robot_states if s.paused_by == "operator"]
    assert {s.robot for s in paused} == {"r1", "r2", "r3"}
    r1 = [s.paused_by == "operator" for s in robot_states if s.robot == "r1"]
    assert (True, False) in zip(r1, r1[1:])  # paused, then resumed
    assert [s.t_s for s in robot_states if s.robot == "r2" and s.policy == "ttc"]
    changed = [e.detail for _, e in recorded if isinstance(e, Event)
               and e.kind == "policy_changed"]
    assert changed == [{"from": "fixed", "to": "ttc", "issued_by": "cli"}]


def test_no_game_on_the_bus_is_one_line_within_seconds(router):
    done, took = cmd("pause", "r1", "--connect", router)
    assert (done.returncode, done.stdout) == (1, "") and took < 5
    assert done.stderr == (f"clickswarm cmd: error: no game on {router} session default: "
                           "no clock tick on clickswarm/default/clock within 2 s\n")


@pytest.mark.parametrize("args, says", [
    (["set-policy", "r2", "psychic"], "policy 'psychic': unknown; expected one of "),
    (["set-policy", "r2", "r1=ttc,r2=fixed"], "policy 'r1=ttc,r2=fixed': expected one "),
    (["pause", "r1", "--timeout", "0"], "--timeout 0: expected 0 < seconds <= 60"),
    (["set-policy", "r2"], "set-policy: expected ROBOT POLICY"),
    (["pause", "r1", "ttc"], "pause r1 ttc: pause takes no policy"),
    (["pause", "r1", "-v", "--as", ""], "--as '': expected a name of 1 to 256 characters"),
])
def test_a_bad_command_line_is_one_line_status_2(args, says):
    done, _ = cmd(*args)
    assert (done.returncode, done.stdout) == (2, "")
    assert done.stderr.startswith(f"clickswarm cmd: error: {says}")
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
