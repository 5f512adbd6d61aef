"""A mined decision tree loaded from ``policy.json`` and evaluated on robots.

The paper's section 3.3: the learned C4.5-style tree "can be transcribed into a
sequence of nested if-then statements" inside the robot controller. This module
is the model of that tree (the standard library, msgspec and
:mod:`swarm.features`), in the runtime's layer so that the runtime
(``swarm.policies.mined``), the miner and ``deploy`` all import it downward: it
validates a policy file written by the miner (``clickswarm mine``): msgspec Structs
for its shape, then what they cannot say (arrays of one length, child and feature
numbers in range); and answers, for one state vector (the paper's section 3.2, or
the ``relative`` set: the file names its feature set, :mod:`swarm.features`),
whether the operator would have clicked.

Exactness: scikit-learn casts inputs to float32 before comparing
``x[feature] <= threshold`` (threshold float64), so :meth:`MinedTree.predict`
rounds the vector to float32 first and gives the same decision as the trained
tree on every input.
"""

from __future__ import annotations

import json
import math
from array import array
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import msgspec
from msgspec import UNSET, UnsetType

from swarm.datafile import convert
from swarm.features import DEFAULT_SET, FEATURE_SETS, FeatureSet, feature_set

__all__ = ["CLASSES", "LEAF", "MinedTree", "merge_uniform_subtrees", "to_dict"]

CLASSES: tuple[str, str] = ("no_action", "action")
FORMAT = "clickswarm-policy"
FORMAT_VERSION = 1
LEAF = -1  # a leaf's children, as scikit-learn's tree_ has them (its TREE_LEAF)


@dataclass(frozen=True)
class MinedTree:
    """A binary decision tree: node i tests ``x[feature[i]] <= threshold[i]`` (float32 x)."""

    features: tuple[str, ...]
    classes: tuple[str, ...]
    children_left: tuple[int, ...]
    children_right: tuple[int, ...]
    feature: tuple[int, ...]
    threshold: tuple[float, ...]
    leaf_class: tuple[int, ...]
    counts: tuple[tuple[float, ...], ...]
    feature_set: str = DEFAULT_SET
    source: str = ""

    @property
    def features_of(self) -> FeatureSet:
        """The feature set the tree was mined on (its vectors come from there)."""
        return FEATURE_SETS[self.feature_set]

    @property
    def node_count(self) -> int:
        return len(self.children_left)

    @property
    def depth(self) -> int:
        depth, stack = 0, [(0, 0)]
        while stack:
            node, d = stack.pop()
            depth = max(depth, d)
            if self.children_left[node] != LEAF:
                stack += [(self.children_left[node], d + 1), (self.children_right[node], d + 1)]
        return depth

    @property
    def leaves(self) -> int:
        return sum(1 for c in self.children_left if c == LEAF)

    def predict(self, vector: Sequence[float]) -> bool:
        """True when the tree predicts a click (class ``action``) for this state vector."""
        x = array("f", vector)
        left, right, feature, threshold = (self.children_left, self.children_right,
                                           self.feature, self.threshold)
        node = 0
        while left[node] != LEAF:
            node = left[node] if x[feature[node]] <= threshold[node] else right[node]
        return self.leaf_class[node] == 1

    @classmethod
    def load(cls, path: str | Path) -> MinedTree:
        """Read and validate a policy file; ValueError names the file and what was wrong."""
        path = Path(path)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ValueError(f"policy file {path}: no such file") from None
        except OSError as exc:
            raise ValueError(f"policy file {path}: {(exc.strerror or str(exc)).lower()}") \
                from None
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"policy file {path}: not readable JSON ({exc})") from None
        return cls.from_dict(doc, source=str(path))

    @classmethod
    def from_dict(cls, doc: Any, source: str = "<dict>") -> MinedTree:
        """A policy document (as JSON parses it), checked; ValueError names ``source``, the
        path of the bad field and what was wrong."""
        where = f"policy file {source}"
        head = convert(doc, _Head, where)  # a policy file at all? (before its fields)
        if head.format != FORMAT:
            said = "format missing" if head.format is UNSET else f"format is {head.format!r}"
            raise ValueError(f"{where}: {said}, expected {FORMAT!r} (a policy file of "
                             "clickswarm mine)")
        policy = convert(doc, _Policy, where)
        fs = _feature_set(policy, where)
        classes = () if policy.classes is UNSET else tuple(policy.classes)
        if classes != CLASSES:
            raise ValueError(f"{where}: classes are {list(classes)}, expected {list(CLASSES)}")
        _check_nodes(policy.tree, len(fs.features), where)
        t = policy.tree
        return cls(features=fs.features, classes=classes, children_left=tuple(t.children_left),
                   children_right=tuple(t.children_right), feature=tuple(t.feature),
                   threshold=tuple(t.threshold), leaf_class=tuple(t.leaf_class),
                   counts=tuple(tuple(row) for row in t.value), feature_set=fs.name,
                   source=source)


# A policy file as msgspec checks it: its other fields (version, training, metrics...)
# are the miner's record, not the tree's, and are not read.
class _Head(msgspec.Struct):
    format: str | UnsetType = UNSET


class _Feature(msgspec.Struct):
    name: str


_Column = Annotated[list[int], msgspec.Meta(min_length=1)]


class _Arrays(msgspec.Struct):
    """The tree's arrays, an entry a node, as scikit-learn's ``tree_`` has them."""

    children_left: _Column
    children_right: _Column
    feature: _Column
    threshold: Annotated[list[float], msgspec.Meta(min_length=1)]
    leaf_class: _Column = msgspec.field(name="class")
    value: Annotated[list[list[float]], msgspec.Meta(min_length=1)]


class _Policy(msgspec.Struct):
    tree: _Arrays
    feature_set: str | UnsetType = UNSET
    features: list[_Feature | str] | UnsetType = UNSET  # {"name": ..., "unit": ...} or names
    classes: list[str] | UnsetType = UNSET


def _feature_set(policy: _Policy, where: str) -> FeatureSet:
    """The file's feature set (``feature_set``, else the one its names match, else the
    paper's), checked against its ``features``."""
    names = None if policy.features is UNSET else tuple(
        f if isinstance(f, str) else f.name for f in policy.features)
    if policy.feature_set is not UNSET:
        try:
            fs = feature_set(policy.feature_set)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
    else:
        fs = next((f for f in FEATURE_SETS.values() if f.features == names),
                  FEATURE_SETS[DEFAULT_SET])
    expected = f"expected the {len(fs.features)} features of the {fs.name} state vector"
    if names is None:
        raise ValueError(f"{where}: 'features' missing; {expected}")
    for want in fs.features:
        if want not in names:
            raise ValueError(f"{where}: feature {want!r} missing; {expected}")
    if names != fs.features:
        raise ValueError(f"{where}: features are {list(names)}, expected {list(fs.features)} "
                         "in this order")
    return fs


def _check_nodes(t: _Arrays, features: int, where: str) -> None:
    """What msgspec cannot say of the arrays: one entry a node in each; a node has two
    children, numbered after it, or none (a leaf: class 0 or 1); a test's feature is one
    of ``features`` and its threshold finite."""
    n = len(t.children_left)
    for f in msgspec.structs.fields(t):
        if len(column := getattr(t, f.name)) != n:
            raise ValueError(f"{where}: $.tree.{f.encode_name} has {len(column)} entries, "
                             f"expected {n} (one per node, as $.tree.children_left)")
    left, right = t.children_left, t.children_right
    for i in range(n):
        if left[i] == right[i] == LEAF:
            if t.leaf_class[i] not in (0, 1):
                raise ValueError(f"{where}: $.tree.class[{i}]: leaf {i} has class "
                                 f"{t.leaf_class[i]}, expected 0 or 1")
            continue
        if not (i < left[i] < n and i < right[i] < n):
            side = "children_right" if i < left[i] < n else "children_left"
            raise ValueError(f"{where}: $.tree.{side}[{i}]: node {i} has children {left[i]}, "
                             f"{right[i]}; expected node numbers after {i} and below {n} "
                             f"(or {LEAF}, {LEAF}: a leaf)")
        if not 0 <= t.feature[i] < features:
            raise ValueError(f"{where}: $.tree.feature[{i}]: node {i} tests feature "
                             f"{t.feature[i]}, expected 0..{features - 1}")
        if not math.isfinite(t.threshold[i]):
            raise ValueError(f"{where}: $.tree.threshold[{i}]: node {i} has threshold "
                             f"{t.threshold[i]}, expected finite")


def merge_uniform_subtrees(tree: MinedTree) -> MinedTree:
    """The same decisions with fewer nodes: a subtree whose leaves all give one class
    becomes one leaf of that class (with the subtree's counts); nodes renumbered depth
    first, left before right. No decision changes, unlike C4.5's "collapse"
    (:mod:`miner.prune`), which cuts a subtree that makes no fewer training errors than
    a leaf."""
    left: list[int] = []
    right: list[int] = []
    feature: list[int] = []
    threshold: list[float] = []
    cls: list[int] = []
    counts: list[tuple[float, ...]] = []

    def uniform(node: int) -> int | None:
        if tree.children_left[node] == LEAF:
            return tree.leaf_class[node]
        a, b = uniform(tree.children_left[node]), uniform(tree.children_right[node])
        return a if a is not None and a == b else None

    def emit(node: int) -> int:
        me = len(left)
        left.append(LEAF)
        right.append(LEAF)
        feature.append(-2)
        threshold.append(-2.0)
        counts.append(tree.counts[node])
        only = uniform(node)
        if only is not None:
            cls.append(only)
            return me
        cls.append(tree.leaf_class[node])
        feature[me], threshold[me] = tree.feature[node], tree.threshold[node]
        left[me] = emit(tree.children_left[node])
        right[me] = emit(tree.children_right[node])
        return me

    emit(0)
    return MinedTree(features=tree.features, classes=tree.classes, children_left=tuple(left),
                     children_right=tuple(right), feature=tuple(feature),
                     threshold=tuple(threshold), leaf_class=tuple(cls), counts=tuple(counts),
                     feature_set=tree.feature_set, source=tree.source)


def to_dict(tree: MinedTree) -> dict[str, Any]:
    """The tree as a minimal policy document (loads back with :meth:`MinedTree.from_dict`)."""
    units = tree.features_of.units
    return {"format": FORMAT, "version": FORMAT_VERSION, "feature_set": tree.feature_set,
            "features": [{"name": f, "unit": units[f]} for f in tree.features],
            "classes": list(tree.classes),
            "tree": {"children_left": list(tree.children_left),
                     "children_right": list(tree.children_right),
                     "feature": list(tree.feature), "threshold": list(tree.threshold),
                     "value": [list(c) for c in tree.counts], "class": list(tree.leaf_class)},
            "footprint": {"nodes": tree.node_count, "leaves": tree.leaves, "depth": tree.depth}}
