"""The report's maps: V on the trajectory's plane (Fig. 2C), where successes cross z = 2 Å (Fig. 3B)
and where early episodes ruptured (Fig. 3C). Panels per snapshot or per group, common scales."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from matplotlib.colors import Normalize, TwoSlopeNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from nanofab_cli.report import statistics as st
from nanofab_cli.report.figures import DPI, color
from nanofab_cli.report.groups import GroupStatistics
from nanofab_cli.report.value import ValuePlane

VALUE_PANEL_IN = (3.6, 3.0)
MAP_PANEL_IN = 3.3
MAP_EXTRA_IN = (1.3, 1.2)  # width for the colorbar or margins, height for titles
MAP_MIN_WIDTH_IN = 6.0
QUADRANT_TEXT = {"x<0,y<0": (0.03, 0.03, "left", "bottom"), "x>0,y<0": (0.97, 0.03, "right", "bottom"),
                 "x<0,y>0": (0.03, 0.97, "left", "top"), "x>0,y>0": (0.97, 0.97, "right", "top")}


def _plane_name(direction_xy: tuple[float, float]) -> str:
    ux, uy = direction_xy
    if math.isclose(ux, uy, abs_tol=1e-9):
        return "x = y"
    if math.isclose(ux, -uy, abs_tol=1e-9):
        return "x = -y"
    return f"along ({ux:.2f}, {uy:.2f})"


def _direction_label(direction_xy: tuple[float, float]) -> str:
    ux, uy = direction_xy
    s = 2**-0.5
    for vx, vy, text in ((-s, -s, "(-1, -1)/√2"), (s, s, "(1, 1)/√2"), (-s, s, "(-1, 1)/√2"), (s, -s, "(1, -1)/√2")):
        if math.isclose(ux, vx, abs_tol=1e-9) and math.isclose(uy, vy, abs_tol=1e-9):
            return text
    return f"({ux:.2f}, {uy:.2f})"


def _grid(panels: int) -> tuple[int, int]:
    """Rows and columns: up to three panels in a row, four as 2 x 2, more in rows of three."""
    panels = max(panels, 1)
    columns = panels if panels <= 3 else 2 if panels == 4 else 3
    return math.ceil(panels / columns), columns


def value_figure(plane: ValuePlane) -> Figure:
    """Fig. 2C: V after each snapshot episode on the trajectory's vertical plane, that episode's path and rupture
    (or another quantity of an agent's snapshots on the same plane: the corridor planner's bond-holding probability)."""
    rows, columns = _grid(len(plane.episodes))
    w, h = VALUE_PANEL_IN
    fig = Figure(figsize=(w * columns + 1.0, h * rows + 0.8), dpi=DPI, layout="constrained")
    # Equal-aspect panels let the constrained layout push the first column's z label off the canvas.
    fig.get_layout_engine().set(rect=(0.025, 0.0, 0.975, 1.0))
    axes = fig.subplots(rows, columns, sharex=True, sharey=True, squeeze=False)
    low, high = float(np.nanmin(plane.values)), float(np.nanmax(plane.values))
    # Diverging around V = 0 when V takes both signs (rupture -1 against success +1), else a plain scale.
    norm = TwoSlopeNorm(0.0, min(low, -1e-6), max(high, 1e-6)) if low < 0 < high else Normalize(low, high)
    step = plane.d_angstrom[1] - plane.d_angstrom[0] if len(plane.d_angstrom) > 1 else 0.1
    extent = (plane.d_angstrom[0] - step / 2, plane.d_angstrom[-1] + step / 2,
              plane.z_angstrom[0] - step / 2, plane.z_angstrom[-1] + step / 2)
    image = None
    for k, ax in enumerate(axes.flat):
        if k >= len(plane.episodes):
            ax.set_visible(False)
            continue
        image = ax.imshow(plane.values[k], origin="lower", extent=extent, cmap="RdBu", norm=norm,
                          aspect="equal", interpolation="nearest", gid=f"value:{plane.episodes[k]}")
        trajectory = plane.trajectories[k]
        if trajectory is not None:
            ax.plot(trajectory[:, 0], trajectory[:, 1], color="black", linewidth=1.3, gid=f"trajectory:{plane.episodes[k]}")
        if plane.ruptures[k] is not None:
            ax.plot(*plane.ruptures[k], marker="x", color="black", markersize=9, markeredgewidth=2.2, linestyle="",
                    gid=f"rupture:{plane.episodes[k]}")
        ax.text(0.97, 0.96, f"episode {plane.episodes[k]}", transform=ax.transAxes, ha="right", va="top", fontsize=9,
                bbox=dict(boxstyle="round,pad=0.2", facecolor="white", edgecolor="none", alpha=0.8))
        if k % columns == 0:
            ax.set_ylabel("z (Å)")
        if k // columns == rows - 1 or k + columns >= len(plane.episodes):
            ax.set_xlabel(f"D along {_direction_label(plane.direction_xy)} (Å)")
            ax.xaxis.set_tick_params(labelbottom=True)
    fig.colorbar(image, ax=axes, label=plane.quantity, shrink=0.85)
    handles = [Line2D([], [], color="black", linewidth=1.3, label="trajectory of that episode"),
               Line2D([], [], color="black", marker="x", linestyle="", markersize=8, markeredgewidth=2, label="rupture")]
    fig.legend(handles=handles, loc="outside lower center", ncol=2, frameon=False, fontsize=9)
    fig.suptitle(f"{plane.title} after the episode shown\n"
                 f"(on the plane {_plane_name(plane.direction_xy)}; {plane.group}, {plane.experiment}; {plane.reference})",
                 fontsize=11)
    return fig


def _map_figure(groups: Sequence[GroupStatistics], colorbar: bool) -> tuple[Figure, np.ndarray]:
    rows, columns = _grid(len(groups))
    # At least MAP_MIN_WIDTH_IN wide, so that the title of a single panel fits.
    width = max(MAP_MIN_WIDTH_IN, MAP_PANEL_IN * columns + (MAP_EXTRA_IN[0] if colorbar else 0.4))
    fig = Figure(figsize=(width, MAP_PANEL_IN * rows + MAP_EXTRA_IN[1]), dpi=DPI, layout="constrained")
    axes = fig.subplots(rows, columns, sharex=True, sharey=True, squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= len(groups):
            ax.set_visible(False)
            continue
        ax.axhline(0, color="0.6", linewidth=0.8, zorder=1)
        ax.axvline(0, color="0.6", linewidth=0.8, zorder=1)
        ax.set_aspect("equal")
        if k + columns >= len(groups):  # no panel below this one
            ax.set_xlabel("x (Å)")
            ax.xaxis.set_tick_params(labelbottom=True)
        if k % columns == 0:
            ax.set_ylabel("y (Å)")
    return fig, axes


def _count(k: int, one: str, many: str) -> str:
    return f"{k} {one if k == 1 else many}"


def _symmetric_limit(points: list[np.ndarray], minimum: float) -> float:
    extent = max([minimum] + [float(np.abs(p).max()) for p in points if len(p)])
    return math.ceil((extent + 0.3) * 2) / 2


def crossing_density_figure(groups: Sequence[GroupStatistics], height_angstrom: float = st.CROSSING_HEIGHT_ANGSTROM) -> Figure:
    """Fig. 3B: per group, the share of its successful trajectories crossing z = 2 Å in each (x, y) bin."""
    fig, axes = _map_figure(groups, colorbar=True)
    shares = [100 * g.crossings.fraction for g in groups]
    vmax = max([float(s.max()) for s in shares if s.size] + [1.0])
    norm = Normalize(0.0, vmax)
    mesh = None
    for k, (ax, g) in enumerate(zip(axes.flat, groups)):
        d = g.crossings
        share = np.ma.masked_equal(shares[k], 0.0)  # empty bins stay white
        mesh = ax.pcolormesh(d.x_edges, d.y_edges, share.T, cmap="viridis", norm=norm, gid=f"density:{g.name}")
        ax.set_title(f"{g.name} ({_count(len(d.points), 'trajectory', 'trajectories')})", fontsize=10)
        if not len(d.points):
            ax.text(0.5, 0.5, "no successful trajectory", transform=ax.transAxes, ha="center", va="center", color="0.3",
                    bbox=dict(boxstyle="round,pad=0.3", facecolor="white", edgecolor="0.8"))
    limit = _symmetric_limit([g.crossings.points for g in groups], 1.5)
    axes.flat[0].set_xlim(-limit, limit)
    axes.flat[0].set_ylim(-limit, limit)
    fig.colorbar(mesh, ax=axes, label="share of the group's successful trajectories (%)", shrink=0.9)
    fig.suptitle(f"Where successful trajectories cross z = {height_angstrom:g} Å (Fig. 3B)\n"
                 f"share per {st.CROSSING_BIN_ANGSTROM:g} Å x {st.CROSSING_BIN_ANGSTROM:g} Å bin", fontsize=11)
    return fig


def _size_pt2(z: np.ndarray) -> np.ndarray:
    return 12.0 + 9.0 * np.asarray(z, dtype=float)


def early_ruptures_figure(groups: Sequence[GroupStatistics], first: int = st.EARLY_EPISODES) -> Figure:
    """Fig. 3C: (x, y) of the ruptures in each experiment's first ten episodes, cross size by z, quadrant shares."""
    fig, axes = _map_figure(groups, colorbar=False)
    for k, (ax, g) in enumerate(zip(axes.flat, groups)):
        p = g.early_ruptures
        ax.scatter(p[:, 0], p[:, 1], s=_size_pt2(p[:, 2]), marker="x", color=color(k), linewidths=0.9, alpha=0.75,
                   zorder=3, gid=f"early:{g.name}")
        for quadrant, (tx, ty, ha, va) in QUADRANT_TEXT.items():
            share = g.early_quadrants[quadrant]
            ax.text(tx, ty, "-" if share is None else f"{share:.0f} %", transform=ax.transAxes, ha=ha, va=va,
                    fontsize=12, fontweight="bold", color="0.15", gid=f"quadrant:{g.name}:{quadrant}",
                    bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor="none", alpha=0.75), zorder=4)
        ax.set_title(f"{g.name} ({_count(len(p), 'rupture', 'ruptures')})", fontsize=10)
    limit = _symmetric_limit([g.early_ruptures[:, :2] for g in groups], 1.5)
    axes.flat[0].set_xlim(-limit, limit)
    axes.flat[0].set_ylim(-limit, limit)
    handles = [Line2D([], [], marker="x", linestyle="", color="0.3", markersize=math.sqrt(_size_pt2(z)),
                      label=f"rupture at z = {z:g} Å") for z in (1, 3, 6)]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, frameon=False, fontsize=9,
               title="cross size: rupture height; a point on an axis counts half to each neighbouring quadrant",
               title_fontsize=9)
    fig.suptitle(f"Ruptures in the first {first} episodes of each experiment (Fig. 3C)\n"
                 "with the share of them in each quadrant", fontsize=11)
    return fig
