"""State vectors and the balanced training set (the paper's section 3.2).

For every tick and unordered robot pair there are two vectors, one per robot:
the features of a feature set (:mod:`swarm.features`; the paper's
``<range_cm, theta_rad, vx_cmps, vy_cmps, hx_cm, hy_cm>`` by default: distance,
bearing to the other robot in the arena frame, own velocity, own vector to its
next waypoint) and ``clicked``, whether the operator clicked this robot at this
tick. The vectors come from the same function the deployed policy calls.

A click on robot r at tick k gives ONE click vector: r's vector against the
other robot the click is about. (Labelling r's vectors against every other
robot, a literal reading of the paper, marks far robots as reasons to click:
with three robots half the action vectors had a robot across the arena, range
fell out of the ranger persona's tree, and it split on the robot's own velocity
instead, so a paused robot, v = 0, always "clicked".) How a click is labelled
and which robot it is about depend on the feature set (:data:`LABELLING`):

- ``paper``: every click is an action (alpha = 1, "the human clicked on the
  robot in this state"), about the nearest other robot: the tree learns where
  the player clicks, pause or resume alike, as the paper's.
- ``relative``, mined for the policy as it is deployed, which holds a robot
  while the tree fires for it. A pause is an action; a release (a resume, or a
  toggle ending a pause) is the state where the player judged the danger past
  and let the robot go: a no-action vector. Either is about the robot of the
  closest approach still to come (least ``dca_cm``): the danger a pause is for,
  the one a release judges past. (With releases as actions the ranger persona's
  tree held a robot until the distance of closest approach passed the largest
  at a release, 26 cm: robots passing 22 cm apart, which the player let
  through, waited for the whole pass. A player who watches every pair, as the
  header persona, pauses for a pair that is not the nearest.)

Balancing, as the paper: for every click two no-click vectors are drawn "at
regular intervals in the log file", spread through the game; no vector comes
from a collision state (the pair closer than two radii, or a collision event).

Corrections (``clickswarm learn``, DAgger): a scripted player watches every tick, so
every tick of a game is labelled with what it decided, not only its clicks (Ross et al.
2011: the expert labels every state the learner visits). Under the hold semantics the
deployed tree is asked, each tick, "should this robot be paused now?", and the player
answered it each tick: a robot it let move (its policy let it go and the player did not
pause it) is no action against every other robot; a robot kept paused (paused by the
player, or held by its policy, and not yet released) is an action against the robot of
the closest approach to come (least ``dca_cm``, as a click); a pause click is an action
and a release click no action, as any click. The ticks from a click's view to its arrival
are no one's: the player decided nothing else meanwhile (its attention is on one robot)
and the clicked robot had not yet changed. (Mining only the clicks, balanced by two
no-click vectors drawn at regular intervals, gave ~10 action vectors a round against
no-click vectors of robots metres apart: the ranger's first tree held robots 30 cm apart
and receding, and each round's corrections taught it nothing about the states near the
boundary, where the player watched and let robots pass.) A game played under ``none``
is labelled the same way.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from miner.game import COLLISION_RANGE_M, Game, releases, tick_at
from swarm.features import DEFAULT_SET, FEATURE_SETS, Body, FeatureSet, feature_set, mode_code

log = logging.getLogger(__name__)

NO_CLICK_PER_CLICK = 2


@dataclass(frozen=True)
class Labelling:
    """How a feature set's click vectors are made: which robot a click is about (the
    least of ``about``), and whether a release is an action."""

    about: str
    release_is_action: bool


LABELLING = {"paper": Labelling("range_cm", release_is_action=True),
             "relative": Labelling("dca_cm", release_is_action=False)}


@dataclass
class Dataset:
    """A training set: rows of a feature set's features, label 1 = action (click), and where
    each came from."""

    X: np.ndarray            # (n, features) float64
    y: np.ndarray            # (n,) int 0/1
    game: np.ndarray         # (n,) index into sources
    seq: np.ndarray          # (n,) tick number
    t_s: np.ndarray          # (n,) world time
    robot: list[str]
    other: list[str]
    sources: list[str]
    candidates: int = 0      # state vectors built (all ticks, all pairs) before balancing
    clicks: int = 0          # clicks that gave a click vector (an action, or a release)
    releases: int = 0        # of those, releases labelled no action (the relative set)
    feature_set: str = DEFAULT_SET

    @property
    def features(self) -> FeatureSet:
        return feature_set(self.feature_set)

    @property
    def range_cm(self) -> np.ndarray:
        return self.X[:, self.features.features.index("range_cm")]

    def __len__(self) -> int:
        return len(self.y)


def _bodies(game: Game, idx: np.ndarray) -> Body:
    pos, vel, wp = game.pos_m[:, idx], game.vel_mps[:, idx], game.wp_m[:, idx]
    return Body(pos[..., 0], pos[..., 1], vel[..., 0], vel[..., 1], wp[..., 0], wp[..., 1],
                game.mode[:, idx])


def pair_vectors(game: Game, fs: FeatureSet = FEATURE_SETS[DEFAULT_SET]
                 ) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """All state vectors of a game: X (T, P, features) and valid (T, P) over ordered pairs."""
    R = len(game.robots)
    pairs = [(r, o) for r in range(R) for o in range(R) if o != r]
    T = len(game.seq)
    if not pairs:
        return np.zeros((T, 0, len(fs.features))), np.zeros((T, 0), dtype=bool), pairs
    r_idx = np.array([p[0] for p in pairs])
    o_idx = np.array([p[1] for p in pairs])
    X = fs.vector(_bodies(game, r_idx), _bodies(game, o_idx))
    d = game.pos_m[:, o_idx] - game.pos_m[:, r_idx]
    apart_cm = 100.0 * np.hypot(d[..., 0], d[..., 1])
    valid = game.have[:, r_idx] & game.have[:, o_idx] & (apart_cm >= 100.0 * COLLISION_RANGE_M)
    for i, a, b in game.collisions:
        for p, (r, o) in enumerate(pairs):
            if {r, o} == {a, b}:
                valid[i, p] = False
    for i in game.collision_ticks:
        valid[i, :] = False
    return X, valid, pairs


def training_set(games: Sequence[Game], operator: str | None = None,
                 features: str = DEFAULT_SET, dagger: bool = False) -> Dataset:
    """The balanced training set of ``games`` for one operator's clicks (None: everyone's).

    ``dagger``, as ``clickswarm learn`` mines (the ``relative`` set): every tick labelled
    with the player's decision, not balanced (the module's "Corrections")."""
    fs = feature_set(features)
    parts = [_game_rows(g, k, operator, fs, dagger) for k, g in enumerate(games)]
    rows = [r for part in parts for r in part[0]]
    X = np.array([r[0] for r in rows], dtype=np.float64).reshape(-1, len(fs.features))
    return Dataset(
        X=X, y=np.array([r[1] for r in rows], dtype=np.int64),
        game=np.array([r[2] for r in rows], dtype=np.int64),
        seq=np.array([r[3] for r in rows], dtype=np.int64),
        t_s=np.array([r[4] for r in rows], dtype=np.float64),
        robot=[r[5] for r in rows], other=[r[6] for r in rows],
        sources=[g.source for g in games],
        candidates=sum(p[1] for p in parts), clicks=sum(p[2] for p in parts),
        releases=sum(p[3] for p in parts), feature_set=fs.name)


def _dagger_rows(game: Game, k: int, operator: str | None,
                 fs: FeatureSet) -> tuple[list[tuple], int, int, int]:
    """Every tick labelled with the player's decision (the module's "Corrections")."""
    X, valid, pairs = pair_vectors(game, fs)
    T, R = game.have.shape
    about = X[..., fs.features.index(LABELLING[fs.name].about)]
    by_robot: dict[int, list[int]] = {}
    for p, (r, _) in enumerate(pairs):
        by_robot.setdefault(r, []).append(p)
    reverse = {(r, o): p for p, (r, o) in enumerate(pairs)}
    let_go = {(c.tick, c.robot) for c in releases(game.clicks)}
    t_list = game.t_s.tolist()
    busy = np.zeros(T, dtype=bool)  # a click on its way: the player decided nothing else
    skip: set[tuple[int, int]] = set()  # (tick, pair) no one's
    labels: dict[tuple[int, int], int] = {}  # (tick, pair) -> label
    clicks = released = 0
    for c in sorted(game.clicks, key=lambda c: c.t_s):
        sent = tick_at(t_list, c.t_s)
        busy[c.tick + 1:max(c.tick, sent if sent is not None else c.tick) + 2] = True
        if operator is not None and c.issued_by != operator:
            continue
        near = [p for p in by_robot.get(c.robot, []) if valid[c.tick, p]]
        if not near or (c.tick, near[0]) in labels:
            continue
        clicks += 1
        label = 0 if (c.tick, c.robot) in let_go else 1
        released += 1 - label
        best = min(near, key=lambda p: about[c.tick, p])
        for p in near:  # the clicked robot's other pairs say nothing of this click
            skip.add((c.tick, p))
        skip.add((c.tick, reverse[(pairs[best][1], c.robot)]))  # nor the other side's
        labels[(c.tick, best)] = label
    moving = game.mode == mode_code("moving") if game.mode.shape == (T, R) else game.have
    paused = game.mode == mode_code("paused") if game.mode.shape == (T, R) else \
        np.zeros((T, R), dtype=bool)
    for i in np.flatnonzero(~busy):
        for r in range(R):
            near = [p for p in by_robot.get(r, []) if valid[i, p] and (i, p) not in skip]
            if not near or any((i, p) in labels for p in by_robot.get(r, [])):
                continue
            if moving[i, r]:
                labels.update(((int(i), p), 0) for p in near)
            elif paused[i, r]:
                labels[(int(i), min(near, key=lambda p: about[i, p]))] = 1
    rows = [(X[i, p], label, k, int(game.seq[i]), float(game.t_s[i]),
             game.robots[pairs[p][0]], game.robots[pairs[p][1]])
            for (i, p), label in sorted(labels.items())]
    return rows, int(X.shape[0] * X.shape[1]), clicks, released


def _game_rows(game: Game, k: int, operator: str | None, fs: FeatureSet,
               dagger: bool = False) -> tuple[list[tuple], int, int, int]:
    if dagger and fs.name == "relative":
        return _dagger_rows(game, k, operator, fs)
    X, valid, pairs = pair_vectors(game, fs)
    labelling = LABELLING[fs.name]
    about = X[..., fs.features.index(labelling.about)]
    by_robot: dict[int, list[int]] = {}
    for p, (r, _) in enumerate(pairs):
        by_robot.setdefault(r, []).append(p)
    clicked_any = np.zeros(game.have.shape, dtype=bool)
    for c in game.clicks:
        clicked_any[c.tick, c.robot] = True
    release_label = int(labelling.release_is_action)
    let_go = {(c.tick, c.robot) for c in releases(game.clicks)}
    mine = sorted({(c.tick, c.robot) for c in game.clicks
                   if operator is None or c.issued_by == operator})
    picked: list[tuple[int, int, int]] = []       # (tick, pair, label)
    clicks = released = 0
    for i, r in mine:
        near = [p for p in by_robot.get(r, []) if valid[i, p]]
        if near:
            clicks += 1
            label = release_label if (i, r) in let_go else 1
            released += 1 - label
            picked.append((i, min(near, key=lambda p: about[i, p]), label))
    r_of_pair = np.array([r for r, _ in pairs], dtype=np.int64)
    if game.held.shape == clicked_any.shape:  # the player let the policy's pause stand
        clicked_any |= game.held
    if dagger and game.mode.shape == clicked_any.shape:
        clicked_any |= game.mode != mode_code("moving")
    free = valid & ~clicked_any[:, r_of_pair] if pairs else valid
    cand = np.flatnonzero(free.ravel())            # (tick, pair) in time order
    n = NO_CLICK_PER_CLICK * clicks
    if dagger:
        n = max(0, NO_CLICK_PER_CLICK * (clicks - released) - released)
    if n > len(cand):
        log.warning("%s: only %d no-click vectors for %d clicks", game.source, len(cand), clicks)
        n = len(cand)
    if n:
        chosen = cand[((np.arange(n) + 0.5) * len(cand) / n).astype(np.int64)]
        picked += [(int(c) // len(pairs), int(c) % len(pairs), 0) for c in chosen]
    picked.sort()
    rows = [(X[i, p], label, k, int(game.seq[i]), float(game.t_s[i]),
             game.robots[pairs[p][0]], game.robots[pairs[p][1]]) for i, p, label in picked]
    return rows, int(X.shape[0] * X.shape[1]), clicks, released
