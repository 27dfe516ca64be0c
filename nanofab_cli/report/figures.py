"""The paper's figures from the report's statistics: matplotlib Figures without pyplot, saved as PNG.

Each function takes computed statistics and returns a `matplotlib.figure.Figure`; `save` writes it
at the report's resolution. Figures are built without pyplot, so no GUI backend or global state is involved.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from nanofab_cli.report.groups import GroupStatistics
from nanofab_cli.report.swarm import swarm_offsets

DPI = 150
COLORS = ("#1b6ca8", "#d1495b", "#edae49", "#00798c", "#66a182", "#8d5a97", "#2e4057", "#a05c34")
MARKER_DIAMETER_PT = 5.5
EPISODES_SIZE_IN = (7.5, 4.8)
RUPTURE_PANEL_IN = (7.5, 1.7)  # width, height per group; plus RUPTURE_EXTRA_IN for titles and axis
RUPTURE_EXTRA_IN = 1.5


def color(i: int) -> str:
    """The colour of the i-th group, the same in every figure."""
    return COLORS[i % len(COLORS)]


def save(figure: Figure, path: Path) -> Path:
    """Write the figure as PNG at DPI; the size in pixels is the figure's size in inches times DPI."""
    path = Path(path)
    figure.savefig(path, dpi=DPI, format="png")
    return path


def _percent(p: float | None) -> str:
    return "-" if p is None else f"{100 * p:.0f} %"


def episodes_figure(groups: Sequence[GroupStatistics], group_label: str = "agent variant") -> Figure:
    """Fig. 2D / 3A: episodes n to success of every experiment as a swarm per group.

    An experiment without success is drawn at the number of episodes it ran (the episode limit in a
    simulation) with its own marker; the agent-failure probability is written above each group.
    """
    fig = Figure(figsize=EPISODES_SIZE_IN, dpi=DPI)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.77, bottom=0.13)
    ax = fig.add_subplot()
    limits = [g.episode_limit for g in groups if g.episode_limit]
    heights = [v for g in groups for v in (g.episodes_performed + [n for n in g.n if n is not None])]
    top = max(limits + heights + [1])
    ax.set_xlim(-0.6, len(groups) - 0.4)
    ax.set_ylim(0, top * 1.1)
    # Offsets are computed in pixels of this axes, so the markers of one swarm just touch.
    box = ax.get_window_extent()
    px_per_y = box.height / (top * 1.1)
    x_per_px = (len(groups) - 0.4 + 0.6) / box.width
    diameter_px = MARKER_DIAMETER_PT * DPI / 72 * 1.05
    for i, g in enumerate(groups):
        failed = [p for n, p in zip(g.n, g.episodes_performed) if n is None]
        solved = [n for n in g.n if n is not None]
        values = np.array(solved + failed, dtype=float)
        dx = swarm_offsets(values * px_per_y, diameter_px) * x_per_px
        if len(dx) and np.abs(dx).max() > 0.42:  # a swarm wider than its slot is squeezed, not spilled
            dx *= 0.42 / np.abs(dx).max()
        k = len(solved)
        ax.scatter(i + dx[:k], values[:k], s=MARKER_DIAMETER_PT**2, color=color(i), edgecolors="none",
                   zorder=3, gid=f"solved:{g.name}")
        ax.scatter(i + dx[k:], values[k:], s=MARKER_DIAMETER_PT**2 * 1.6, marker="x", color="black",
                   linewidths=1.2, zorder=3, gid=f"failed:{g.name}")
        if g.summary["median"] is not None:
            ax.hlines(g.summary["median"], i - 0.2, i + 0.2, colors="black", linewidth=1.5, zorder=4)
        failures, experiments = g.summary["agent_failures"], g.summary["experiments"]
        ax.text(i, 1.02, f"agent failure\n{_percent(g.summary['agent_failure_probability'])} ({failures} of {experiments})",
                transform=blended_transform_factory(ax.transData, ax.transAxes), ha="center", va="bottom",
                fontsize=9, gid=f"failure:{g.name}")
    for limit in sorted(set(limits)):
        ax.axhline(limit, color="0.4", linestyle="--", linewidth=1, zorder=1)
    ax.set_xticks(range(len(groups)), [g.name for g in groups])
    ax.set_xlabel(group_label)
    ax.set_ylabel("episodes to success, n")
    ax.grid(axis="y", color="0.9", zorder=0)
    handles = [
        Line2D([], [], marker="o", linestyle="", color="0.35", markersize=MARKER_DIAMETER_PT, label="success after n episodes"),
        Line2D([], [], marker="x", linestyle="", color="black", markersize=MARKER_DIAMETER_PT * 1.2, label="agent failure"),
        Line2D([], [], color="black", linewidth=1.5, label="median n"),
    ]
    if limits:
        handles.append(Line2D([], [], color="0.4", linestyle="--", linewidth=1, label="episode limit"))
    fig.suptitle("Episodes needed per experiment (Fig. 2D)", y=0.985, va="top", fontsize=12)
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.93), ncol=len(handles), frameon=False, fontsize=8.5)
    return fig


def rupture_probability_figure(groups: Sequence[GroupStatistics]) -> Figure:
    """Fig. 1C / 2B: rupture probability per 0.5 Å interval of z, one panel per group on common axes.

    Intervals that no episode reached have no bar (their probability is undefined, not zero).
    """
    width, height = RUPTURE_PANEL_IN
    fig = Figure(figsize=(width, height * len(groups) + RUPTURE_EXTRA_IN), dpi=DPI, layout="constrained")
    axes = fig.subplots(len(groups), 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    z_top = max([len(g.rupture_probability.reached) * g.rupture_probability.width_angstrom for g in groups] + [0.5])
    handles = []
    for i, (ax, g) in enumerate(zip(axes, groups)):
        rp = g.rupture_probability
        shown = rp.reached > 0
        handles.append(ax.bar(rp.lower_angstrom[shown], rp.probability[shown], width=rp.width_angstrom, align="edge",
                              color=color(i), edgecolor="white", linewidth=0.5, gid=f"rupture:{g.name}", label=g.name))
        episodes = int(rp.reached[0]) if len(rp.reached) else 0
        ax.set_title(f"{g.name}: {int(rp.ruptures.sum())} ruptures in {episodes} episodes", loc="left", fontsize=9, pad=3)
        # Above the highest episode the probability is undefined, not zero: shade it.
        reached_top = len(rp.reached) * rp.width_angstrom
        if reached_top < z_top:
            ax.axvspan(reached_top, z_top, color="0.93", zorder=0, linewidth=0)
        ax.set_ylabel("P(rupture)")
        ax.grid(axis="y", color="0.9")
        ax.set_axisbelow(True)
    handles.append(Patch(color="0.93", label="no episode got this high"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 5), frameon=False, fontsize=9)
    axes[0].set_xlim(0, z_top)
    axes[0].set_ylim(0, min(1.05, 1.1 * max([float(np.nanmax(g.rupture_probability.probability, initial=0.0))
                                                for g in groups] + [0.1])))
    axes[-1].set_xlabel("tip height z (Å), intervals of 0.5 Å")
    fig.suptitle("Probability of bond rupture per 0.5 Å interval of z (Fig. 1C, 2B)\n"
                 "ruptures in the interval / episodes that reached it", fontsize=10.5)
    return fig
