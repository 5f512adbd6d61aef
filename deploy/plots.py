"""The experiment's pictures: trajectories per configuration (the form of the paper's Figs. 4, 6)
and one comparison figure.

Trajectories: one panel per condition: walls, interest points as red X's, start
squares, and each robot's path read from the first game's recording, coloured by
its policy. Comparison: mission time and total pause time, a box per condition
and configuration, so the spread over games shows, and the mean with its 95 %
confidence interval as an error bar (:mod:`deploy.stats`). Sweeps: for the
conditions expanded from one list of parameter values, each metric against the
parameter, the mean and its 95 % interval per configuration.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from deploy import stats
from deploy.conditions import Condition, policy_kind


def read_paths(rrd: str | Path) -> dict[str, list[tuple[float, float]]]:
    """Each robot's path from a recording (.rrd or .jsonl): its truth poses (or tracked
    poses, if no truth)."""
    from miner.mine import read_recording
    from swarm import messages

    truth: dict[str, list[tuple[float, float]]] = {}
    pose: dict[str, list[tuple[float, float]]] = {}
    for key, msg in read_recording(rrd):
        if isinstance(msg, messages.Pose):
            into = truth if key.endswith("/truth") else pose
            into.setdefault(msg.robot, []).append((msg.x_m, msg.y_m))
    return {r: truth.get(r) or pose.get(r, []) for r in sorted({*truth, *pose})}


POLICY_COLOURS = {"mined": "c", "fixed": "tab:blue", "ttc": "tab:green", "none": "tab:gray"}
ROBOT_STYLES = ("-", "--", ":", "-.")


def plot_config(config: str, panels: Sequence[tuple[str, dict[str, str], str | None]],
                out: Path) -> None:
    """One figure for a configuration: a panel per (label, robot policies, recording)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarm.arena import load_game

    game = load_game(config)
    a = game.arena
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False)
    for ax, (label, team, rrd) in zip(axes[0], panels, strict=True):
        for w in a.walls:
            ax.plot([w.x0, w.x1], [w.y0, w.y1], color="k", lw=2.5, solid_capstyle="butt")
        for p in game.points:
            ax.plot(p.x_m, p.y_m, "x", color="red", ms=8, mew=2)
        for r in game.robots:
            ax.plot(r.x_m, r.y_m, "s", mfc="none", mec="k", ms=10)
        paths = read_paths(rrd) if rrd else {}
        for i, (rid, path) in enumerate(paths.items()):
            if not path:
                continue
            kind = policy_kind(team.get(rid, "none"))
            xs, ys = zip(*path, strict=True)
            ax.plot(xs, ys, ROBOT_STYLES[i % len(ROBOT_STYLES)],
                    color=POLICY_COLOURS.get(kind, "tab:purple"), lw=1.4, label=f"{rid} ({kind})")
        ax.set_title(f"{config}: {label}" + ("" if rrd else " (no recording)"), fontsize=10)
        ax.set_xlim(-0.05, a.width_m + 0.05)
        ax.set_ylim(-0.05, a.height_m + 0.05)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        if paths:
            ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)


COMPARISON_PNG = "comparison.png"
FIGURE_METRICS = (("sim_time_s", "mission time (s)"), ("pause_time_s", "total pause time (s)"))


def comparison_figure(rows: Sequence[dict[str, Any]], conditions: Sequence[Condition],
                      configs: Sequence[str], out: Path) -> None:
    """Mission time and total pause time per condition and configuration, one box (median,
    quartiles, whiskers to 1.5 IQR, each game a dot) per cell: the spread over games."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    width = 0.8 / max(1, len(conditions))
    colours = plt.get_cmap("tab10")
    legend_in = 1.8  # room for the legend, right of the plots
    size = (legend_in + max(5.0, len(configs) * (1 + 0.25 * len(conditions))), 6.0)
    fig, axes = plt.subplots(len(FIGURE_METRICS), 1, sharex=True, squeeze=False, figsize=size)
    for ax, (field, title) in zip(axes[:, 0], FIGURE_METRICS, strict=True):
        for i, c in enumerate(conditions):
            at, data = [], []
            for j, config in enumerate(configs):
                values = [float(r[field]) for r in ok
                          if r["condition"] == c.label and r["config"] == config]
                if values:
                    at.append(j - 0.4 + width * (i + 0.5))
                    data.append(values)
            if not data:
                continue
            colour = colours(i % 10)
            ax.boxplot(data, positions=at, widths=width * 0.8, patch_artist=True,
                       showfliers=False, boxprops={"facecolor": colour, "alpha": 0.45},
                       medianprops={"color": "k"})
            for x, values in zip(at, data, strict=True):
                ax.plot([x] * len(values), values, ".", color=colour, ms=4)
                _mean_with_ci(ax, x + width * 0.3, values)
            ax.plot([], [], "s", color=colour, alpha=0.6, label=c.label)
        ax.set_ylabel(title)
        ax.grid(axis="y", alpha=0.3)
    axes[-1, 0].set_xticks(range(len(configs)), list(configs))
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=8, loc="center right")
    fig.suptitle("Mission time and total pause time over games, per condition and "
                 "configuration\n(boxes: quartiles; diamonds: the mean, bars: its 95 % CI)",
                 fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0 - legend_in / size[0], 1.0))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)


def _mean_with_ci(ax: Any, x: float, values: Sequence[float]) -> None:
    """The mean as a diamond, its 95 % confidence interval as an error bar (none for one
    game)."""
    mean = sum(values) / len(values)
    ci = stats.mean_ci(values)
    err = [[mean - ci[0]], [ci[1] - mean]] if ci else None
    ax.errorbar([x], [mean], yerr=err, fmt="D", color="k", ms=3, capsize=2, lw=0.8)


SWEEP_METRICS = (("pauses", "number of pauses"), ("pause_time_s", "total pause time (s)"),
                 ("collisions", "collisions"), ("sim_time_s", "mission time (s)"))


def sweeps(conditions: Sequence[Condition]) -> list[tuple[str, str, list[Condition]]]:
    """(family, parameter, its conditions) for each parameter whose value differs among
    the conditions expanded from one spec."""
    families: dict[str, list[Condition]] = {}
    for c in conditions:
        if c.family:
            families.setdefault(c.family, []).append(c)
    out = []
    for family, members in families.items():
        for name in dict(members[0].params):
            if len({dict(c.params).get(name) for c in members}) > 1:
                out.append((family, name, members))
    return out


def param_of(c: Condition, name: str) -> Any:
    """The registry's :class:`swarm.policies.Param` of parameter ``name`` (``r1.horizon_s``)
    of ``c``'s spec, or None."""
    from swarm import policies

    robot, _, param = name.rpartition(".")
    specs = [part.partition("=")[2] for part in c.spec.split(",")
             if part.partition("=")[0] in (robot, "*")] if robot else [c.spec]
    for spec in specs:
        entry = policies.registry().get(spec.partition(":")[0])
        if entry is not None and param in entry.params:
            return entry.params[param]
    return None


def sweep_figures(rows: Sequence[dict[str, Any]], conditions: Sequence[Condition],
                  configs: Sequence[str], out: Path) -> list[Path]:
    """``sweep_<family>_<parameter>.png`` for each sweep: every metric against the
    parameter, the mean over games and its 95 % CI, a line per configuration (and per
    value of any other parameter swept with it)."""
    import re

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    paths = []
    for family, name, members in sweeps(conditions):
        param = param_of(members[0], name)
        fig, axes = plt.subplots(1, len(SWEEP_METRICS), figsize=(4.0 * len(SWEEP_METRICS), 3.4),
                                 squeeze=False)
        for ax, (field, title) in zip(axes[0], SWEEP_METRICS, strict=True):
            for config in configs:
                series: dict[str, list[tuple[float, list[float]]]] = {}
                for c in members:
                    others = ",".join(f"{k}={v}" for k, v in c.params if k != name)
                    values = [float(r[field]) for r in ok
                              if r["condition"] == c.label and r["config"] == config]
                    if values:
                        series.setdefault(others, []).append((float(dict(c.params)[name]),
                                                              values))
                for others, points in series.items():
                    points.sort()
                    xs = [x for x, _ in points]
                    means = [sum(v) / len(v) for _, v in points]
                    cis = [stats.mean_ci(v) for _, v in points]
                    err = [[m - (ci[0] if ci else m) for m, ci in zip(means, cis, strict=True)],
                           [(ci[1] if ci else m) - m for m, ci in zip(means, cis, strict=True)]]
                    ax.errorbar(xs, means, yerr=err, fmt="o-", capsize=3, ms=4,
                                label=config + (f" ({others})" if others else ""))
            if param is not None:  # the default: the module's constant, as the paper ran it
                ax.axvline(param.default, color="gray", ls=":", lw=1)
            ax.set_xlabel(f"{name} ({param.unit}; dotted: the default, {param.default:g})"
                          if param is not None else name, fontsize=9)
            ax.set_title(title, fontsize=10)
            ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize=7)
        fig.suptitle(f"{family}: mean over games and its 95 % CI against {name}", fontsize=10)
        fig.tight_layout()
        path = out / ("sweep_" + re.sub(r"[^A-Za-z0-9_.=+-]", "_",
                                        f"{family}_{name}") + ".png")
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths
