"""How ``clickswarm experiment`` plays its games: sequentially, ``--jobs 2``, on a Dask
cluster and on Dask workers on two network-namespace hosts the same games; a run killed
halfway and resumed gives the tables of a run in one go; a changed policy file is played
again; a failed game is reported and played again on --resume; parameters as conditions;
bad input one line."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import psutil
import pytest
from conftest import GOLDEN
from test_experiment_paper import one_split_policy

from deploy import runner
from deploy.conditions import parse_conditions
from deploy.experiment import Run, run_experiment
from deploy.store import GAMES_JSONL
from swarm.localhost import wait_for
from swarm.netns import Hosts, netns_available
from swarm_launch.launch import comparable

CONFIG = "intersect"
SEED_BASE = 6  # seeds 6 and 7; 7 is the seed of the golden games (test_games_unchanged)


def run_cli(*args: str, timeout: float = 300.0, env: dict | None = None
            ) -> subprocess.CompletedProcess:
    env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "clickswarm", *args], env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)


def same_game(summary: dict) -> dict:
    """What the game was: comparable()'s, without how many messages the recorder caught
    (it depends on when the recorder joined and left, not on the game)."""
    s = comparable(summary)
    s.pop("recorder", None)
    return s


def games_of(out: Path) -> dict[tuple[str, str, int], dict]:
    return {(d["condition"], d["config"], d["seed"]): same_game(d["summary"])
            for d in json.loads((out / "games.json").read_text())}


def experiment(out: Path, *flags: str, policies: str = "fixed;ttc", games: int = 2,
               timeout: float = 300.0) -> subprocess.CompletedProcess:
    done = run_cli("experiment", "--policies", policies, "--configs", CONFIG, "--games",
                   str(games), "--seed-base", str(SEED_BASE), "--no-record", "--out", str(out),
                   *flags, timeout=timeout)
    assert done.returncode == 0, done.stderr
    return done


@pytest.fixture(scope="module")
def sequential(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sequential")
    experiment(out)
    return out


def test_jobs_and_dask_play_the_games_sequential_play(sequential, tmp_path):
    from distributed import LocalCluster

    jobs = experiment(tmp_path / "jobs", "--jobs", "2")
    assert "(4 played, 0 kept from games.jsonl, 0 failed)" in jobs.stderr
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        experiment(tmp_path / "dask", "--dask", cluster.scheduler_address)
    want = games_of(sequential)
    assert set(want) == {(c, CONFIG, s) for c in ("all-fixed", "ttc") for s in (6, 7)}
    for where in ("jobs", "dask"):
        got = games_of(tmp_path / where)
        assert got == want, f"{where}: {differences(got, want)}"
        assert (tmp_path / where / "tables.md").read_text() == \
            (sequential / "tables.md").read_text()
        # the first seed's game is recorded, for the trajectories, wherever it was played
        assert (tmp_path / where / "rrd" / "all-fixed_intersect_6.rrd").stat().st_size > 0
    for condition, policy in (("all-fixed", "fixed"), ("ttc", "ttc")):
        golden = json.loads((GOLDEN / "games" / f"{CONFIG}-{policy}.json").read_text())
        assert want[(condition, CONFIG, 7)] == golden  # its own bus session: the same game


def test_dask_workers_on_two_namespace_hosts_play_the_same_games(sequential, tmp_path):
    """The scheduler on host r, a worker on each of hosts a and b (each game played there,
    on that host's loopback), the experiment here: the sequential run's games."""
    why = netns_available()
    if why:
        pytest.skip(why)
    hosts, port = Hosts(("a", "b")), 18786
    try:
        hosts.build()
        dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
        hosts.exec("r", [*dask, "--host", "0.0.0.0", "--port", str(port), "--no-dashboard"],
                   tmp_path / "scheduler.log")
        for h in ("a", "b"):
            hosts.exec(h, [sys.executable, "-m", "distributed.cli.dask_worker",
                           f"tcp://{hosts.addr(h, 1)}:{port}", "--nworkers", "1",
                           "--nthreads", "1", "--no-dashboard", "--name", f"host-{h}"],
                       tmp_path / f"worker-{h}.log")
        address = f"tcp://{hosts.addr('t', 1)}:{port}"  # the scheduler, from here
        with wait_for(lambda: _client(address), 60.0, "no Dask scheduler answered") as client:
            client.wait_for_workers(2, timeout=60)
            where = {w["name"]: w["host"] for w in client.scheduler_info()["workers"].values()}
        assert where == {"host-a": hosts.addr("a", 2), "host-b": hosts.addr("b", 2)}
        experiment(tmp_path / "hosts", "--dask", address)
    finally:
        hosts.destroy()
    got = games_of(tmp_path / "hosts")
    assert got == games_of(sequential), differences(got, games_of(sequential))
    assert (tmp_path / "hosts" / "rrd" / "all-fixed_intersect_6.rrd").stat().st_size > 0


def _client(address: str) -> Any:
    """A Dask client of the scheduler at ``address`` once it answers, else None."""
    from distributed import Client

    try:
        return Client(address, timeout="2s")
    except OSError:
        return None


def differences(got: dict, want: dict, at: str = "") -> dict[str, tuple]:
    """Where two nested dicts differ, path -> (got, wanted): what a failure shows (a lockstep
    game only differs if a robot was lost, e.g. stalled BARRIER_TIMEOUT_S on a loaded host)."""
    out: dict[str, tuple] = {}
    for k in got.keys() | want.keys():
        a, b = got.get(k), want.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out.update(differences(a, b, f"{at}{k}."))
        elif a != b:
            out[f"{at}{k}"] = (a, b)
    return out


def records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / GAMES_JSONL).read_text().splitlines()]


def wait_for_records(out: Path, n: int, proc: subprocess.Popen, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        path = out / GAMES_JSONL
        if path.exists() and path.read_bytes().count(b"\n") >= n:
            return
        assert proc.poll() is None, "the experiment ended before it was killed"
        time.sleep(0.1)
    raise TimeoutError(f"no {n} game(s) in {path} within {timeout_s} s")


def test_a_killed_run_resumed_gives_the_tables_of_a_run_in_one_go(sequential, tmp_path):
    out = tmp_path / "killed"
    argv = [sys.executable, "-m", "clickswarm", "experiment", "--policies", "fixed;ttc",
            "--configs", CONFIG, "--games", "2", "--seed-base", str(SEED_BASE),
            "--no-record", "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        wait_for_records(out, 1, proc, 180.0)
    finally:  # the whole run, its games' processes too, at once
        group = [p for p in psutil.process_iter() if _group(p.pid) == proc.pid]
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
        psutil.wait_procs(group, timeout=10)
    assert not [p for p in group if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    finished = records(out)
    assert 1 <= len(finished) < 4
    with (out / GAMES_JSONL).open("a") as f:  # as if it was killed while writing a record
        f.write('{"condition": "ttc", "config": "inters')
    done = experiment(out, "--resume")
    assert "is not a whole game record" in done.stderr
    n = len(finished)
    assert f"({4 - n} played, {n} kept from games.jsonl, 0 failed)" in done.stderr
    keys = [(r["condition"], r["config"], r["seed"]) for r in records(out)]
    assert len(keys) == len(set(keys)) == 4  # no finished game played again; no cut line
    assert records(out)[:len(finished)] == finished
    assert (out / "tables.md").read_text() == (sequential / "tables.md").read_text()
    assert games_of(out) == games_of(sequential), differences(games_of(out),
                                                               games_of(sequential))


def _group(pid: int) -> int | None:
    try:
        return os.getpgid(pid)
    except ProcessLookupError:
        return None


def test_a_changed_policy_file_is_played_again(tmp_path):
    policy = one_split_policy(tmp_path / "policy.json", range_cm=30.0)
    out = tmp_path / "run"
    flags = ("--no-paper-conditions",)
    experiment(out, *flags, policies=f"mined:{policy}", games=1)
    first = records(out)
    one_split_policy(tmp_path / "policy.json", range_cm=20.0)
    done = experiment(out, "--resume", *flags, policies=f"mined:{policy}", games=1)
    assert ("all-mined: 1 game(s) in games.jsonl were played with another policy or "
            "--max-sim-time or --mode than now (a policy file changed?); they are stale and "
            "are played again") in done.stderr
    assert "(1 played, 0 kept from games.jsonl, 0 failed)" in done.stderr
    old, new = records(out)
    assert old == first[0] and old["policy"]["r1"] != new["policy"]["r1"]
    assert new["policy"]["r1"].startswith("mined:sha256:")
    done = experiment(out, "--resume", *flags, policies=f"mined:{policy}", games=1)
    assert "(0 played, 1 kept from games.jsonl, 0 failed)" in done.stderr


def test_realtime_games_are_kept_apart_from_lockstep_ones_on_resume(tmp_path):
    out = tmp_path / "run"
    flags = ("--no-paper-conditions", "--mode", "realtime", "--speed", "8")
    experiment(out, *flags, policies="fixed", games=1)
    (first,) = records(out)
    assert first["mode"] == "realtime x8" and first["summary"]["mode"] == "realtime"
    assert first["summary"]["mission_complete"] is True
    done = experiment(out, "--resume", "--no-paper-conditions", policies="fixed", games=1)
    assert "(1 played, 0 kept from games.jsonl, 0 failed)" in done.stderr  # lockstep now
    assert [r["mode"] for r in records(out)] == ["realtime x8", "lockstep"]


def test_a_failed_game_is_one_line_and_played_again_on_resume(tmp_path, monkeypatch, caplog):
    real, played = runner.play_local, []

    def flaky(task: runner.GameTask, out: Path) -> runner.Played:
        played.append(task.seed)
        if task.seed == SEED_BASE + 1 and played.count(task.seed) == 1:
            return runner.Played(task, None, "world exited with status 1: no room")
        return real(task, out)

    monkeypatch.setattr(runner, "play_local", flaky)
    conditions = parse_conditions("fixed")
    result = run_experiment(conditions, [CONFIG], 2, tmp_path, SEED_BASE, record=False)
    assert (result.played, result.failed) == (2, 1)
    assert [r["status"] for r in result.rows] == [
        "ok", "error: world exited with status 1: no room"]
    said = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert said == ["all-fixed intersect seed 7 failed: world exited with status 1: no room"]
    again = run_experiment(conditions, [CONFIG], 2, tmp_path, SEED_BASE, record=False,
                           run=Run(resume=True))
    assert (again.played, again.kept, again.failed) == (1, 1, 0)
    assert played == [6, 7, 7] and [r["status"] for r in again.rows] == ["ok", "ok"]


def test_parameters_are_conditions_and_the_default_is_the_game_itself(tmp_path):
    out = tmp_path / "sweep"
    done = experiment(out, "--no-paper-conditions", policies="fixed;fixed:range_cm=35,60",
                      games=1, timeout=240.0)
    seed = SEED_BASE
    games = {k[0]: g for k, g in games_of(out).items()}
    assert set(games) == {"all-fixed", "all-fixed[range_cm=35]", "all-fixed[range_cm=60]"}
    at_35 = games["all-fixed[range_cm=35]"]
    assert {r["policy"] for r in at_35["robots"].values()} == {"fixed:range_cm=35"}
    for r in at_35["robots"].values():
        r["policy"] = "fixed"
    assert at_35 == games["all-fixed"]  # the default value is the constant: the same game
    far = games["all-fixed[range_cm=60]"]
    assert far != games["all-fixed"]  # the range reached the robots' policies
    assert (out / "sweep_fixed_range_cm=35_60_range_cm.png").read_bytes()[:4] == b"\x89PNG"
    assert "| | all-fixed[range_cm=60] |" in (out / "tables.md").read_text()
    assert f"all-fixed[range_cm=60] {CONFIG} seed {seed}:" in done.stderr


@pytest.mark.parametrize("args, says", [
    (["experiment", "--policies", "fixed:range_cm=500"], "range_cm=500 cm is out of bounds; "
     "expected 12 to 150 cm"),
    (["experiment", "--policies", "fixed:radius_cm=3,4"], "fixed has no parameter "
     "'radius_cm'; expected one of range_cm (cm, 12 to 150, default 35)"),
    (["experiment", "--policies", "ttc:horizon_s=2,x"], "horizon_s='x' is not a number"),
    (["experiment", "--policies", "fixed", "--jobs", "0"], "--jobs is 0, expected at least 1"),
    (["experiment", "--policies", "fixed", "--speed", "4"], "--speed 4 in lockstep games"),
    (["experiment", "--policies", "fixed", "--jobs", "2", "--dask", "tcp://127.0.0.1:1"],
     "--jobs 2 with --dask tcp://127.0.0.1:1"),
    (["experiment", "--policies", "fixed", "--configs", CONFIG, "--dask", "tcp://127.0.0.1:1"],
     "--dask tcp://127.0.0.1:1: no Dask scheduler answered"),
    (["play", "--policy", "ttc:horizon_s=0.1"], "horizon_s=0.1 s is out of bounds"),
    (["play", "--policy", "r1=orca:time_horizon_s=99"], "time_horizon_s=99 s is out of bounds"),
    (["cmd", "set-policy", "r1", "fixed:range_cm=5"], "range_cm=5 cm is out of bounds"),
    (["cmd", "set-policy", "r1", "fixed:" + "range_cm=25:" * 30], "characters; a policy spec "
     "travels on the bus, which carries at most 256"),
])
def test_bad_parameters_are_one_line_and_exit_2(tmp_path, args, says):
    out = ["--out", str(tmp_path / "x")] if args[0] == "experiment" else []
    done = run_cli(*args, *out, timeout=60.0)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], done.stderr
    assert not (tmp_path / "x" / "games.csv").exists()


def test_without_dask_the_flag_says_what_to_install(tmp_path):
    (tmp_path / "distributed").mkdir()  # a dask.distributed that cannot be imported
    (tmp_path / "distributed" / "__init__.py").write_text("raise ImportError('not here')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get(
        "PYTHONPATH", "")]))
    done = run_cli("experiment", "--policies", "fixed", "--configs", CONFIG, "--dask",
                   "tcp://127.0.0.1:8786", "--out", str(tmp_path / "x"), timeout=60.0, env=env)
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "clickswarm experiment: error: --dask needs dask.distributed, which is not installed: "
        "pip install 'clickswarm[cluster]' (or 'dask[distributed]')")


def _fake(lost_in: list[bool], speed: float | None = None):
    """A task and a play_once whose games lose a robot as ``lost_in`` says, one a try."""
    task = runner.GameTask(label="fixed", config="A", seed=1, team="fixed", persona=None,
                           max_sim_time_s=60.0, session="s", rrd=None, speed=speed)
    tries: list[int] = []

    def play_once(t: runner.GameTask) -> runner.Played:
        lost = lost_in[len(tries)]
        tries.append(len(tries))
        return runner.Played(t, {"robots": {"r1": {"lost": False}, "r2": {"lost": lost}},
                                 "try": len(tries)})
    return task, play_once, tries


@pytest.mark.parametrize(("lost_in", "speed", "plays", "kept_try"), [
    ([False], None, 1, 1),  # a clean game is played once
    ([True, False], None, 2, 2),  # a robot lost: played again, the clean one kept
    ([True, True, True], None, 3, 3),  # lost every time: the last kept, no fourth try
    ([True], 4.0, 1, 1),  # realtime: a lost robot is what happened, not played again
])
def test_a_lockstep_game_with_a_lost_robot_is_played_again(lost_in, speed, plays, kept_try,
                                                          caplog):
    task, play_once, tries = _fake(lost_in, speed)
    played = runner.replaying_lost(play_once, task)
    assert len(tries) == plays and played.summary["try"] == kept_try
    said = [r.getMessage() for r in caplog.records if r.name == "deploy.runner"]
    assert len(said) == (plays if lost_in[-1] else plays - 1) * (speed is None)
    if said:
        assert said[0] == "fixed A seed 1: robot(s) r2 lost (a stalled process or link); " \
                          "playing it again"
