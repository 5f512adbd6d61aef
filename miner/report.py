"""The miner's outputs: policy.json, report.md, range.png and train.arff.

They follow the paper's section 4: Table 1 (training and stratified 10-fold
cross-validation: correct classifications, kappa, root mean squared error and
the cross-validation confusion matrix), the tree as rules (Fig. 3, printed the
way WEKA prints a J48/C4.5 tree), Table 4 (the minimum action range against the
fixed policy's 35 cm) and Fig. 7 (range per exemplar in training-set order,
clicks as red circles, the minimum action range as a blue line). train.arff is
exactly the training set, so WEKA's J48 can be run on the same data.
"""

from __future__ import annotations

import hashlib
import json
import platform
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from miner.paper import FIXED_RANGE_CM, PLAYERS
from miner.train import ALGORITHM, Result, Scores
from miner.vectors import LABELLING, Dataset
from swarm.mined_tree import CLASSES, FORMAT, FORMAT_VERSION


@dataclass(frozen=True)
class Source:
    """A recording the training set came from."""

    path: str
    sha256: str | None = None
    ticks: int = 0
    clicks: int = 0
    fleet_commands: int = 0

    def as_dict(self) -> dict:
        return {"path": self.path, "sha256": self.sha256, "ticks": self.ticks,
                "clicks": self.clicks, "fleet_commands_excluded": self.fleet_commands}


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def min_action_range_cm(ds: Dataset) -> float:
    return float(ds.range_cm[ds.y == 1].min())


def tree_arrays(result: Result) -> dict:
    t = result.tree.tree_
    value = t.value[:, 0, :]
    counts = np.rint(value * t.weighted_n_node_samples[:, None]).astype(np.int64)
    return {"children_left": t.children_left.tolist(), "children_right": t.children_right.tolist(),
            "feature": t.feature.tolist(), "threshold": [float(v) for v in t.threshold],
            "value": counts.tolist(), "class": value.argmax(axis=1).tolist()}


def policy_doc(result: Result, ds: Dataset, sources: Sequence[Source],
               operator: str | None, skipped: Sequence[Source] = ()) -> dict:
    import sklearn

    t = result.tree.tree_
    fs = ds.features
    return {
        "format": FORMAT, "version": FORMAT_VERSION,
        "operator": operator,
        "feature_set": fs.name,
        "features": [{"name": f, "unit": fs.units[f], "description": fs.descriptions[f]}
                     for f in fs.features],
        "classes": list(CLASSES),
        "tree": tree_arrays(result),
        "footprint": {"nodes": int(t.node_count), "leaves": int(t.n_leaves),
                      "depth": int(t.max_depth)},
        "training": {"algorithm": ALGORITHM,
                     "params": result.params, "instances": len(ds),
                     "actions": int(ds.y.sum()), "clicks": ds.clicks,
                     "state_vectors": ds.candidates,
                     **({} if LABELLING[fs.name].release_is_action else {"releases": ds.releases})},
        "sources": [s.as_dict() for s in sources],
        "skipped": [{**s.as_dict(), "reason": "no operator clicks"} for s in skipped],
        "libraries": {"python": platform.python_version(), "numpy": np.__version__,
                      "scikit-learn": sklearn.__version__},
        "metrics": {"training": result.training.as_dict(),
                    "cross_validation": {**result.cross_validation.as_dict(),
                                         "folds": result.folds, "stratified": True},
                    "min_action_range_cm": min_action_range_cm(ds),
                    "fixed_policy_range_cm": FIXED_RANGE_CM},
    }


def tree_rules(doc: dict) -> str:
    """The tree as WEKA prints a J48 tree: ``feature <= t`` lines, ``class (n/errors)`` leaves."""
    tree, names, classes = doc["tree"], [f["name"] for f in doc["features"]], doc["classes"]
    lines: list[str] = []

    def leaf(node: int) -> str:
        counts = tree["value"][node]
        cls = tree["class"][node]
        n, wrong = sum(counts), sum(counts) - counts[cls]
        return f"{classes[cls]} ({n}/{wrong})" if wrong else f"{classes[cls]} ({n})"

    def walk(node: int, depth: int) -> None:
        if tree["children_left"][node] == -1:
            if depth == 0:
                lines.append(f": {leaf(node)}")
            return
        name, thr = names[tree["feature"][node]], tree["threshold"][node]
        for op, child in (("<=", tree["children_left"][node]),
                          (">", tree["children_right"][node])):
            head = "|   " * depth + f"{name} {op} {thr:.4g}"
            if tree["children_left"][child] == -1:
                lines.append(f"{head}: {leaf(child)}")
            else:
                lines.append(head)
                walk(child, depth + 1)

    walk(0, 0)
    return "\n".join(lines)


def _pct(v: float) -> str:
    return f"{v:.2f} %"


def _table1(training: Scores, cv: Scores, instances: int, folds: int) -> list[str]:
    """Ours beside the paper's two human players (training | cross-validation each)."""
    head = "| | ours: training | ours: CV | " + " | ".join(
        f"paper {p.name[6:]}: training | paper {p.name[6:]}: CV" for p in PLAYERS) + " |"
    rows: list[tuple[str, tuple[float, float], Callable[[float], str],
                     list[tuple[float, float]]]] = [
            ("instances", (instances, instances), lambda v: f"{v:.0f}",
             [(p.instances, p.instances) for p in PLAYERS]),
            ("correct classifications", (training.correct_pct, cv.correct_pct), _pct,
             [p.correct_pct for p in PLAYERS]),
            ("Kappa statistic", (training.kappa, cv.kappa), lambda v: f"{v:.2f}",
             [p.kappa for p in PLAYERS]),
            ("root mean squared error", (training.rmse, cv.rmse), lambda v: f"{v:.2f}",
             [p.rmse for p in PLAYERS])]
    lines = [head, "|---|" + "---:|" * (2 + 2 * len(PLAYERS))]
    for name, mine, fmt, papers in rows:
        cells = [fmt(v) for pair in (mine, *papers) for v in pair]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Confusion matrix (stratified {folds}-fold cross-validation), ours and the paper's:",
        "",
        "| classified as → | ours: no action | ours: action | " + " | ".join(
            f"paper {p.name[6:]}: no action | paper {p.name[6:]}: action" for p in PLAYERS)
        + " |",
        "|---|" + "---:|" * (2 + 2 * len(PLAYERS)),
    ]
    for i, actual in enumerate(("no action", "action")):
        counts = [*cv.confusion[i], *[v for p in PLAYERS for v in p.confusion[i]]]
        lines.append(f"| {actual} | " + " | ".join(str(c) for c in counts) + " |")
    return lines


def report_md(doc: dict, result: Result, title: str) -> str:
    m, tr = doc["metrics"], doc["training"]
    fp = doc["footprint"]
    lines = [
        f"# Mined policy: {title}",
        "",
        f"{tr['instances']} instances ({tr['actions']} action, "
        f"{tr['instances'] - tr['actions']} no action) from {tr['clicks']} clicks in "
        f"{len(doc['sources'])} recording(s); {tr['state_vectors']} state vectors before "
        "balancing." + (f" The {tr['releases']} releases among the clicks (a resume, or a "
                        "toggle ending a pause: where the player let the robot go) are "
                        "no-action vectors." if "releases" in tr else ""),
        "",
        f"Feature set: {doc['feature_set']} (" + ", ".join(
            f"{f['name']} ({f['unit']})" for f in doc["features"]) + ").",
        "",
        "| recording | sha256 | ticks | clicks | fleet commands (excluded) |",
        "|---|---|---:|---:|---:|",
    ]
    for s in doc["sources"]:
        sha = (s["sha256"] or "-")[:12]
        lines.append(f"| {Path(s['path']).name} | {sha} | {s['ticks']} | {s['clicks']} | "
                     f"{s['fleet_commands_excluded']} |")
    if doc.get("skipped"):
        lines += ["", "Skipped, no operator clicks: " + ", ".join(
            f"{Path(s['path']).name} ({s['ticks']} ticks)" for s in doc["skipped"]) + "."]
    lines += ["", "## Table 1: training and cross-validation (beside the paper's)", ""]
    lines += _table1(result.training, result.cross_validation, tr["instances"], result.folds)
    lines += [
        "", "## Table 4: minimum action range (beside the paper's)", "",
        "| policy | minimum action range (cm) |", "|---|---:|",
        f"| {title} | {m['min_action_range_cm']:.2f} |",
        *[f"| paper: {p.name} | {p.min_action_range_cm:.2f} |" for p in PLAYERS],
        f"| fixed-range policy (section 5) | {m['fixed_policy_range_cm']:.2f} |",
        "", "## The tree as rules (Fig. 3)", "",
        f"{tr['algorithm']}: {_params(tr['params'])}; {fp['nodes']} nodes, "
        f"{fp['leaves']} leaves, depth {fp['depth']}.",
        "", "```", tree_rules(doc), "```", "",
        "Range per exemplar (Fig. 7): range.png. Training set for WEKA J48: train.arff.", "",
    ]
    return "\n".join(lines)


def _params(params: dict) -> str:
    return ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                     for k, v in params.items())


def train_arff(ds: Dataset, relation: str = "clickswarm-train") -> str:
    lines = [f"@relation {relation}", ""]
    lines += [f"@attribute {f} numeric" for f in ds.features.features]
    lines += ["@attribute clicked {" + ",".join(CLASSES) + "}", "", "@data"]
    for row, label in zip(ds.X.tolist(), ds.y.tolist(), strict=True):
        lines.append(",".join(repr(float(v)) for v in row) + "," + CLASSES[label])
    return "\n".join(lines) + "\n"


def range_png(ds: Dataset, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.5), dpi=100)
    idx = np.arange(len(ds))
    ax.plot(idx, ds.range_cm, color="0.6", lw=0.8, label="range")
    act = ds.y == 1
    ax.scatter(idx[act], ds.range_cm[act], s=28, facecolors="none", edgecolors="red",
               label="action (click)")
    ax.axhline(min_action_range_cm(ds), color="blue", label="minimum action range")
    ax.axhline(FIXED_RANGE_CM, color="0.3", ls="--", lw=0.8, label="fixed policy 35 cm")
    ax.set_xlabel("exemplar (training-set order)")
    ax.set_ylabel("range (cm)")
    ax.set_title(f"Range and action values in training data: {title}")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_outputs(out: Path, result: Result, ds: Dataset, sources: Sequence[Source],
                  operator: str | None, skipped: Sequence[Source] = ()) -> dict:
    """Write the four outputs into ``out``; return the policy document. ``skipped``: the
    recordings given that held no operator click."""
    out.mkdir(parents=True, exist_ok=True)
    title = operator or "all operators"
    doc = policy_doc(result, ds, sources, operator, skipped)
    (out / "policy.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    (out / "report.md").write_text(report_md(doc, result, title), encoding="utf-8")
    (out / "train.arff").write_text(train_arff(ds), encoding="utf-8")
    range_png(ds, out / "range.png", title)
    return doc
