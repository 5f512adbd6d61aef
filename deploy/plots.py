"""The experiment's pictures: trajectories per configuration (the form of the paper's Figs. 4, 6)
and one comparison figure.

Trajectories: one panel per condition: walls, interest points as red X's, start
squares, and each robot's path read from the first game's recording, coloured by
its policy. Comparison: mission time and total pause time, a box per condition
and configuration, so the spread over games shows.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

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
            ax.plot([], [], "s", color=colour, alpha=0.6, label=c.label)
        ax.set_ylabel(title)
        ax.grid(axis="y", alpha=0.3)
    axes[-1, 0].set_xticks(range(len(configs)), list(configs))
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=8, loc="center right")
    fig.suptitle("Mission time and total pause time over games, per condition and "
                 "configuration", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0 - legend_in / size[0], 1.0))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
