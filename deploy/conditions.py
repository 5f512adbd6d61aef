"""Experiment conditions: named team policy specs, parsed and checked before any game runs.

A condition is a team policy spec, optionally with a label, ``LABEL:=SPEC``:

- ``fixed`` -> ``all-fixed``, ``mined:FILE`` -> ``all-mined``, ``ttc`` -> ``ttc``;
- per robot, ``r1=mined:FILE,r2=fixed`` (robots not named get ``none``, as in
  ``clickswarm play``); ``*=POLICY`` names every other robot, so
  ``r1=mined:FILE,*=fixed`` is the paper's condition (b) in any configuration.
  A mined and a fixed team is ``one-of-each``; otherwise the label lists the
  policies (``mixed-fixed-ttc``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

DEFAULT_CONFIGS = ("A", "C", "D", "intersect", "close")
LABEL_SEP = ":="


@dataclass(frozen=True)
class Condition:
    """A named team policy spec (``spec`` may hold ``*=POLICY``)."""

    label: str
    spec: str

    def team(self, robots: Sequence[str]) -> str:
        """The spec as ``clickswarm play --policy`` takes it, for these robots."""
        if "=" not in self.spec:
            return self.spec
        named, default = [], None
        for part in self.spec.split(","):
            robot, _, policy = part.partition("=")
            if robot.strip() == "*":
                default = policy.strip()
            else:
                named.append((robot.strip(), policy.strip()))
        given = {r for r, _ in named}
        if default is not None:
            named += [(r, default) for r in robots if r not in given]
        return ",".join(f"{r}={p}" for r, p in named)


def policy_kind(policy: str) -> str:
    """``mined:FILE`` -> ``mined``; any other policy spec is its own kind."""
    return "mined" if policy.startswith("mined:") else policy


def default_label(spec: str) -> str:
    """``fixed`` -> all-fixed, ``mined:F`` -> all-mined, ``ttc`` -> ttc, mined + fixed ->
    one-of-each."""
    if "=" not in spec:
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
    """``SPEC[;SPEC...]``, each ``SPEC`` or ``LABEL:=SPEC``; ValueError says what is wrong."""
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
        for part in spec.split(",") if "=" in spec else []:
            if "=" not in part or not part.partition("=")[2].strip():
                raise ValueError(f"--policies: {part!r} in {spec!r} is not ROBOT=POLICY "
                                 "(or *=POLICY)")
        conditions.append(Condition(label or default_label(spec), spec))
    if not conditions:
        raise ValueError("--policies is empty; expected SPEC[;SPEC...], e.g. 'fixed;mined:p.json'")
    labels = [c.label for c in conditions]
    for label in labels:
        if labels.count(label) > 1:
            raise ValueError(f"--policies: two conditions are named {label!r}; give each a "
                             f"label, LABEL{LABEL_SEP}SPEC")
    return conditions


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
