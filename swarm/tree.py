"""A mined decision tree loaded from ``policy.json`` and evaluated on robots.

The paper's section 3.3: the learned C4.5-style tree "can be transcribed into a
sequence of nested if-then statements" inside the robot controller. This module
is the dependency-free model of that tree (standard library and
:mod:`swarm.features`), in the runtime's layer so that the runtime
(``swarm.policies.mined``), the miner and ``deploy`` all import it downward: it
validates a policy file written by the miner (``clickswarm mine``) and answers, for one
state vector (the paper's section 3.2, or the ``relative`` set: the file names
its feature set, :mod:`swarm.features`), whether the operator would have clicked.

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
from typing import Any

from swarm.features import DEFAULT_SET, FEATURE_SETS, FeatureSet, feature_set

__all__ = ["CLASSES", "MinedTree"]

CLASSES: tuple[str, str] = ("no_action", "action")
FORMAT = "clickswarm-policy"
FORMAT_VERSION = 1
LEAF = -1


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
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"policy file {path}: not readable JSON ({exc})") from None
        return cls.from_dict(doc, source=str(path))

    @classmethod
    def from_dict(cls, doc: Any, source: str = "<dict>") -> MinedTree:
        where = f"policy file {source}"
        if not isinstance(doc, dict):
            raise ValueError(f"{where}: expected a JSON object, got {type(doc).__name__}")
        if doc.get("format") != FORMAT:
            raise ValueError(f"{where}: format is {doc.get('format')!r}, expected {FORMAT!r}")
        fs = _feature_set(doc, where)
        classes = tuple(doc.get("classes") or ())
        if classes != CLASSES:
            raise ValueError(f"{where}: classes are {list(classes)}, expected {list(CLASSES)}")
        tree = doc.get("tree")
        if not isinstance(tree, dict):
            raise ValueError(f"{where}: 'tree' missing; expected the tree's arrays")
        arrays = {}
        for key in ("children_left", "children_right", "feature", "threshold", "class", "value"):
            value = tree.get(key)
            if not isinstance(value, list) or not value:
                raise ValueError(f"{where}: tree array {key!r} missing or empty")
            arrays[key] = value
        n = len(arrays["children_left"])
        for key, value in arrays.items():
            if len(value) != n:
                raise ValueError(f"{where}: tree array {key!r} has {len(value)} entries, "
                                 f"expected {n} (one per node)")
        return _checked(cls, arrays, fs, classes, where, source)


def _feature_set(doc: dict, where: str) -> FeatureSet:
    """The file's feature set (``feature_set``, else the one its names match, else the
    paper's), checked against its ``features``."""
    features = doc.get("features")
    names = tuple(f.get("name") if isinstance(f, dict) else f for f in features) \
        if isinstance(features, list) else None
    if "feature_set" in doc:
        try:
            fs = feature_set(doc["feature_set"])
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


def _checked(cls: type[MinedTree], arrays: dict[str, list], fs: FeatureSet,
             classes: tuple[str, ...], where: str, source: str) -> MinedTree:
    n, names = len(arrays["children_left"]), fs.features
    left = tuple(int(c) for c in arrays["children_left"])
    right = tuple(int(c) for c in arrays["children_right"])
    feature = tuple(int(f) for f in arrays["feature"])
    threshold = tuple(float(t) for t in arrays["threshold"])
    leaf_class = tuple(int(c) for c in arrays["class"])
    counts = tuple(tuple(float(v) for v in row) for row in arrays["value"])
    for i in range(n):
        if (left[i] == LEAF) != (right[i] == LEAF):
            raise ValueError(f"{where}: node {i} has one child; expected two or none")
        if left[i] == LEAF:
            if leaf_class[i] not in (0, 1):
                raise ValueError(f"{where}: leaf {i} has class {leaf_class[i]}, expected 0 or 1")
            continue
        if not (i < left[i] < n and i < right[i] < n):
            raise ValueError(f"{where}: node {i} has children {left[i]}, {right[i]}; "
                             f"expected node numbers after {i} and below {n}")
        if not 0 <= feature[i] < len(names):
            raise ValueError(f"{where}: node {i} tests feature {feature[i]}, "
                             f"expected 0..{len(names) - 1}")
        if not math.isfinite(threshold[i]):
            raise ValueError(f"{where}: node {i} has threshold {threshold[i]}, expected finite")
    return cls(features=names, classes=classes, children_left=left, children_right=right,
               feature=feature, threshold=threshold, leaf_class=leaf_class, counts=counts,
               feature_set=fs.name, source=source)


def collapse(tree: MinedTree) -> MinedTree:
    """The same decisions with fewer nodes: a subtree whose leaves all give one class
    becomes a leaf (C4.5's "collapse"); nodes renumbered depth first, left before right."""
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
