"""Experiment conditions: named team policy specs, parsed and checked before any game runs.

A condition is a team policy spec, optionally with a label, ``LABEL:=SPEC``:

- ``fixed`` -> ``all-fixed``, ``mined:FILE`` -> ``all-mined``, ``ttc`` -> ``ttc``;
- per robot, ``r1=mined:FILE,r2=fixed`` (robots not named get ``none``, as in
  ``clickswarm play``); ``*=POLICY`` names every other robot, so
  ``r1=mined:FILE,*=fixed`` is the paper's condition (b) in any configuration.
  A mined and a fixed team is ``one-of-each``; otherwise the label lists the
  policies (``mixed-fixed-ttc``);
- a player (the paper's Table 2): ``player:scripted:NAME`` -> ``player-NAME``, the
  persona plays with the robots on ``none``, as in training games;
  ``player:FILE.rrd[,FILE.rrd...]`` -> ``player-recorded``, recorded games whose
  figures are read from the files (:mod:`deploy.players`), no game is run.

A policy's parameters are set in its spec (``fixed:range_cm=25``); a list of values,
``fixed:range_cm=25,35,45`` or ``r1=ttc:horizon_s=2,4,*=fixed``, is one condition per value
(per combination, for several lists), labelled with what it sets:
``all-fixed[range_cm=25]``, ``mixed-fixed-ttc[r1.horizon_s=2]``; they form a sweep
(``Condition.family``, ``Condition.params``), which :mod:`deploy.plots` draws.

The paper's Tables 2 and 3 need conditions a user may not have listed: the policy
mined from a player on r1 only (the others ``none``), and one mined robot with a
fixed one on the test cases; :func:`paper_conditions` adds them.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from swarm.policies import PARAM_SEP, expand_team, is_team

DEFAULT_CONFIGS = ("A", "C", "D", "intersect", "close")
TEST_CASES = ("intersect", "close")  # the paper's Fig. 5 and Table 3
LABEL_SEP = ":="
PLAYER = "player:"
SCRIPTED = "scripted:"
RECORDING_SUFFIXES = (".rrd", ".jsonl")


@dataclass(frozen=True)
class Condition:
    """A named team policy spec (``spec`` may hold ``*=POLICY``)."""

    label: str
    spec: str
    configs: tuple[str, ...] | None = None  # run only on these (None: every configuration)
    family: str = ""  # the condition it was expanded from (a list of parameter values)
    params: tuple[tuple[str, str], ...] = ()  # the parameters the spec sets: (r1.)NAME, value

    @property
    def persona(self) -> str | None:
        """``NAME`` of a ``player:scripted:NAME`` condition."""
        rest = self.spec.removeprefix(PLAYER)
        return rest.removeprefix(SCRIPTED) if rest.startswith(SCRIPTED) else None

    @property
    def recordings(self) -> tuple[Path, ...]:
        """The files of a ``player:FILE,...`` condition."""
        if not self.spec.startswith(PLAYER) or self.persona is not None:
            return ()
        return tuple(Path(p.strip()) for p in self.spec.removeprefix(PLAYER).split(","))

    @property
    def mined_file(self) -> str | None:
        """``FILE`` of an every-robot ``mined:FILE`` condition."""
        return self.spec.removeprefix("mined:") if self.spec.startswith("mined:") else None

    def runs_on(self, config: str) -> bool:
        return self.configs is None or config in self.configs

    def team(self, robots: Sequence[str]) -> str:
        """The spec as ``clickswarm play --policy`` takes it, ``*=POLICY`` spelled out for
        these robots (each game's record names every robot's policy)."""
        return "none" if self.spec.startswith(PLAYER) else expand_team(self.spec, robots)


def policy_kind(policy: str) -> str:
    """``mined:FILE`` -> ``mined``, ``fixed:range_cm=25`` -> ``fixed``: the policy's name."""
    return policy.partition(":")[0]


def default_label(spec: str) -> str:
    """``fixed`` -> all-fixed, ``mined:F`` -> all-mined, ``ttc`` -> ttc, mined + fixed ->
    one-of-each, ``player:scripted:NAME`` -> player-NAME, ``player:FILES`` -> player-recorded."""
    if spec.startswith(PLAYER):
        persona = Condition("", spec).persona
        return f"player-{persona}" if persona else "player-recorded"
    if not is_team(spec):
        kinds = {policy_kind(spec)}
    else:
        kinds = {policy_kind(part.partition("=")[2].strip()) for part in spec.split(",")}
    if kinds == {"ttc"}:
        return "ttc"
    if len(kinds) == 1:
        return f"all-{kinds.pop()}"
    if kinds == {"mined", "fixed"}:
        return "one-of-each"
    return "mixed-" + "-".join(sorted(kinds))


def parse_conditions(text: str) -> list[Condition]:
    """``SPEC[;SPEC...]``, each ``SPEC`` or ``LABEL:=SPEC``, a list of parameter values one
    condition per value; ValueError says what is wrong."""
    conditions = []
    for raw in text.split(";"):
        raw = raw.strip()
        if not raw:
            continue
        label, sep, spec = raw.partition(LABEL_SEP)
        if not sep:
            label, spec = "", raw
        label, spec = label.strip(), spec.strip()
        if not spec:
            raise ValueError(f"--policies: condition {raw!r} has no policy spec")
        if spec.startswith(PLAYER):
            check_player(spec)
            conditions.append(Condition(label or default_label(spec), spec))
            continue
        expanded = expand(spec)
        base = label or default_label(expanded[0][0])
        for one, params in expanded:
            named = label if label and len(expanded) == 1 else base + (
                "[" + ",".join(f"{k}={v}" for k, v in params) + "]" if params else "")
            conditions.append(Condition(named, one, family=raw if len(expanded) > 1 else "",
                                        params=params))
    if not conditions:
        raise ValueError("--policies is empty; expected SPEC[;SPEC...], e.g. 'fixed;mined:p.json'")
    labels = [c.label for c in conditions]
    for label in labels:
        if labels.count(label) > 1:
            raise ValueError(f"--policies: two conditions are named {label!r}; give each a "
                             f"label, LABEL{LABEL_SEP}SPEC")
    return conditions


def team_parts(spec: str) -> list[tuple[str, str]]:
    """``r1=ttc:horizon_s=2,4,*=fixed`` -> [(r1, ttc:horizon_s=2,4), (*, fixed)]: a part
    without ``=`` is one more value of the part before's last parameter."""
    parts: list[tuple[str, str]] = []
    for part in spec.split(","):
        robot, sep, policy = part.partition("=")
        if not sep and parts and "=" in parts[-1][1]:
            parts[-1] = (parts[-1][0], f"{parts[-1][1]},{part.strip()}")
            continue
        if not sep or not policy.strip():
            raise ValueError(f"--policies: {part!r} in {spec!r} is not ROBOT=POLICY "
                             "(or *=POLICY)")
        parts.append((robot.strip(), policy.strip()))
    return parts


def expand(spec: str) -> list[tuple[str, tuple[tuple[str, str], ...]]]:
    """Each spec a spec with lists of parameter values stands for, with the parameters it
    sets (``r1.`` before a parameter of one robot's policy)."""
    if not is_team(spec):
        return _expand_policy(spec, "")
    robots = [[(f"{robot}={one}", params) for one, params in _expand_policy(policy, robot)]
              for robot, policy in team_parts(spec)]
    return [(",".join(s for s, _ in combo), tuple(p for _, ps in combo for p in ps))
            for combo in itertools.product(*robots)]


PARAM = re.compile(r"^([a-z][a-z0-9_]*)=(.+)$")


def _expand_policy(policy: str, robot: str) -> list[tuple[str, tuple[tuple[str, str], ...]]]:
    from swarm import policies

    name, _, rest = policy.partition(":")
    entry = policies.registry().get(name)
    if entry is None or entry.takes_argument or not rest:
        return [(policy, ())]  # checked as a spec later (check_plan)
    lists = []
    for item in rest.split(PARAM_SEP):
        m = PARAM.match(item.strip())
        values = [v.strip() for v in m.group(2).split(",")] if m else []
        if m is None or not all(values):
            raise ValueError(f"--policies: {item!r} in {policy!r} is not PARAM=VALUE[,VALUE...] "
                             f"(parameters of {name}: {entry.describe_params() or 'none'})")
        lists.append([(m.group(1), v) for v in values])
    out = []
    for combo in itertools.product(*lists):
        given = tuple((f"{robot}.{k}" if robot else k, v) for k, v in combo)
        out.append((f"{name}:" + PARAM_SEP.join(f"{k}={v}" for k, v in combo), given))
    return out


def is_reference(c: Condition) -> bool:
    """Every robot on ``fixed`` at its default parameters: what the statistics compare to."""
    from swarm import policies

    if c.recordings or c.persona or is_team(c.spec) or policy_kind(c.spec) != "fixed":
        return False
    try:
        entry, _, values = policies.parse_spec(c.spec)
    except ValueError:
        return False
    return all(values[k] == p.default for k, p in entry.params.items() if k in values)


def check_player(spec: str) -> None:
    """A ``player:`` spec names a known persona or recordings; ValueError says what is wrong."""
    c = Condition("", spec)
    if c.persona is not None:
        from swarm_operator.personas import get_persona

        try:
            get_persona(c.persona)
        except ValueError as exc:
            raise ValueError(f"--policies: {spec!r}: {exc}") from None
        return
    for path in c.recordings:
        if not str(path).endswith(RECORDING_SUFFIXES):
            raise ValueError(f"--policies: {spec!r}: {str(path)!r} is not a recording; "
                             "expected player:scripted:NAME or player:FILE.rrd[,FILE.rrd...]")


def find(conditions: Sequence[Condition], spec: str) -> Condition | None:
    """The condition with this spec (spaces aside), if any."""
    want = spec.replace(" ", "")
    return next((c for c in conditions if c.spec.replace(" ", "") == want), None)


def r1_mined_spec(mined_file: str) -> str:
    """The paper's Table 2 deployment: r1 on the mined policy, the others on ``none``."""
    return f"r1=mined:{mined_file}"


def one_of_each_spec(mined_file: str) -> str:
    """The paper's Table 3 condition (b): r1 mined, the others fixed."""
    return f"r1=mined:{mined_file},*=fixed"


def paper_conditions(conditions: Sequence[Condition], configs: Sequence[str],
                     players: Sequence[tuple[Condition, Condition, tuple[str, ...] | None]]
                     ) -> list[Condition]:
    """The conditions Tables 2 and 3 need that are not in ``conditions``: for each
    (player, every-robot mined condition, player's configurations), r1 alone mined on the
    player's configurations; for each every-robot mined condition, one of each on the test
    cases among ``configs``."""
    added: list[Condition] = []
    labels = {c.label for c in conditions}

    def add(spec: str, label: str, on: tuple[str, ...] | None) -> None:
        if find([*conditions, *added], spec) is None:
            while label in labels:
                label += "+"
            labels.add(label)
            added.append(Condition(label, spec, on))

    for _, mined, on in players:
        assert mined.mined_file is not None
        add(r1_mined_spec(mined.mined_file), "r1-" + mined.label.removeprefix("all-"), on)
    cases = tuple(k for k in configs if k in TEST_CASES)
    for mined in conditions:
        if mined.mined_file is not None and cases:
            add(one_of_each_spec(mined.mined_file),
                "one-of-each" if mined.label == "all-mined" else f"{mined.label}-one-of-each",
                cases)
    return added


def parse_configs(text: str) -> list[str]:
    configs = [c.strip() for c in text.split(",") if c.strip()]
    if not configs:
        raise ValueError("--configs is empty; expected e.g. A,C,D,intersect,close")
    if len(set(configs)) != len(configs):
        raise ValueError(f"--configs {text!r} names a configuration twice")
    return configs


def check_plan(conditions: Sequence[Condition], configs: Sequence[str]) -> dict[str, list[str]]:
    """Load every configuration and check every condition's team spec against it, before any
    game runs; returns each configuration's robot ids."""
    from swarm import policies
    from swarm.arena import load_game

    robots = {}
    for config in configs:
        robots[config] = [r.id for r in load_game(config).robots]
        for c in conditions:
            try:
                policies.parse_team(c.team(robots[config]), robots[config])
            except ValueError as exc:
                raise ValueError(f"condition {c.label} on config {config}: {exc}") from None
    return robots
