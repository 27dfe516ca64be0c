"""The corridor of a simulated tip, drawn so that a reader sees what a run was up against.

Two views of where the tip-molecule bond holds (the tip's corridor, drivers/simulated/tip.py):

- **a cut along its path**: at each height z, the vertical line through the z axis in the direction the
  reference path heads at that height (the unit vector from the axis to the path's point at z). For a
  path in one vertical plane (the built-in one: x = y) this is that plane; for a path whose heading turns
  with height the cut follows it, unrolled. The coordinate along the line is D (Å), D > 0 on the path's
  side.
- **horizontal slices seen from above**: the outline of where the bond holds at a few heights from the
  origin to the success height (SLICE_HEIGHTS_ANGSTROM), with the path's footprint.

The computation is a pure function of the tip (`corridor_sections`); the figure draws its result.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from drivers import task
from drivers.simulated.tip import TRANSFORMS, SimulatedTip

CUT_STEP_ANGSTROM = 0.1
FOOTPRINT_STEP_ANGSTROM = 0.2
MARGIN_ANGSTROM = 4.0
"""How far beyond the reference path (and the origin) the views reach."""
TOP_ANGSTROM = task.SUCCESS_HEIGHT_ANGSTROM + 1.0
SLICE_HEIGHTS_ANGSTROM = (1.0, 3.0, 5.0, 8.0, 11.0, task.SUCCESS_HEIGHT_ANGSTROM)
"""The heights of the slices: below and in the lower narrow band (3-5 Å from the origin), the widening
middle, and the success height (in the upper narrow band)."""
HEADING_MIN_LATERAL_ANGSTROM = 0.3
"""Below this lateral distance from the axis the path's heading is undefined (it climbs nearly straight
up); there the cut takes the heading of the first height where the path is this far out."""


class CorridorSections(NamedTuple):
    """Where the bond holds, in the cut along the path and seen from above, with the path itself."""

    d_angstrom: np.ndarray  # (nd,) along the heading at each height
    z_angstrom: np.ndarray  # (nz,)
    heading_xy: np.ndarray  # (nz, 2) unit vectors: the cut's direction at each height
    along_path: np.ndarray  # (nz, nd) bool: the bond holds
    x_angstrom: np.ndarray  # (nx,)
    y_angstrom: np.ndarray  # (ny,)
    slices: np.ndarray  # (len(SLICE_HEIGHTS_ANGSTROM), ny, nx) bool: the bond holds at (x, y, height)
    path: np.ndarray  # (N, 3) the reference path, Å
    path_d_angstrom: np.ndarray  # (N,) the path's own coordinate in the cut: its lateral distance


def path_points(tip: SimulatedTip) -> np.ndarray:
    """The reference path the tip's corridor follows (Å), as the corridor keeps it."""
    return np.asarray(tip.corridor.polyline, dtype=float)


def headings(path: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The unit lateral direction of the path at each height z: (len(z), 2)."""
    dense = _densify(path)
    lateral = np.linalg.norm(dense[:, :2], axis=1)
    out = dense[np.argmin(np.abs(dense[:, 2][None, :] - z[:, None]), axis=1), :2]
    far = lateral >= HEADING_MIN_LATERAL_ANGSTROM
    if not far.any():  # a path that never leaves the axis: any direction is the path's
        return np.tile([1.0, 0.0], (len(z), 1))
    first = dense[np.argmax(far), :2]
    near_axis = np.linalg.norm(out, axis=1) < HEADING_MIN_LATERAL_ANGSTROM
    out[near_axis] = first
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _densify(path: np.ndarray, step: float = 0.05) -> np.ndarray:
    pieces = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        pieces.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.concatenate(pieces)


def corridor_sections(tip: SimulatedTip, cut_step: float = CUT_STEP_ANGSTROM,
                      footprint_step: float = FOOTPRINT_STEP_ANGSTROM) -> CorridorSections:
    """The two views of the tip's corridor, from the origin to TOP_ANGSTROM."""
    path = path_points(tip)
    below_top = path[path[:, 2] <= TOP_ANGSTROM + 2.0]
    lateral = np.linalg.norm(below_top[:, :2], axis=1)
    z = np.arange(0.0, TOP_ANGSTROM + cut_step / 2, cut_step)
    d = np.arange(-MARGIN_ANGSTROM, lateral.max() + MARGIN_ANGSTROM + cut_step / 2, cut_step)
    u = headings(path, z)
    cut = np.stack([d[None, :] * u[:, :1], d[None, :] * u[:, 1:], np.broadcast_to(z[:, None], (len(z), len(d)))],
                   axis=-1)
    along = tip.bond_holds(cut.reshape(-1, 3)).reshape(len(z), len(d))

    low = np.minimum(below_top[:, :2].min(axis=0), 0.0) - MARGIN_ANGSTROM
    high = np.maximum(below_top[:, :2].max(axis=0), 0.0) + MARGIN_ANGSTROM
    x = np.arange(low[0], high[0] + footprint_step / 2, footprint_step)
    y = np.arange(low[1], high[1] + footprint_step / 2, footprint_step)
    xx, yy = np.meshgrid(x, y)
    slices = np.stack([
        tip.bond_holds(np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, level)], axis=1)).reshape(xx.shape)
        for level in SLICE_HEIGHTS_ANGSTROM  # one height at a time: bounded memory
    ])
    return CorridorSections(d, z, u, along, x, y, slices, path, np.linalg.norm(path[:, :2], axis=1))


def tip_of_results(settings: dict[str, Any], population: dict[str, Any] | None = None
                   ) -> tuple[SimulatedTip | None, str | None, str | None]:
    """The simulated tip a results file describes, what it is, or None and why its corridor is not drawn.

    A single tip is the one its settings describe (trajectory, strength and transforms); in a population
    every run had its own, and run 0's is drawn. Returns (tip, what it is, note)."""
    strength = settings.get("tip_strength", 1.0)
    transforms = {name: settings[name] for name in TRANSFORMS if name in settings}
    what = "the tip the runs lifted with"
    if settings.get("tips") == "population" and population:
        first = min(population.get("tips") or [{}], key=lambda tip: tip.get("run", 0))
        if "strength" not in first:
            return None, None, "the population's tips are not recorded; no corridor is drawn"
        strength = first["strength"]
        transforms = {name: first[name] for name in TRANSFORMS if name in first}
        what = "run 0's tip (each run had its own)"
    if not isinstance(strength, (int, float)) or isinstance(strength, bool) or not strength > 0:
        return None, None, "the results name no usable tip strength; the corridor is not drawn"
    try:
        return SimulatedTip.load(settings.get("trajectory"), float(strength), **transforms), what, None
    except (ValueError, OSError) as exc:  # TrajectoryError is a ValueError
        return None, None, f"the corridor is not drawn: its tip could not be made again ({exc})"


def corridor_figure(sections: CorridorSections, title: str):
    """The cut along the path (left) and the slices seen from above (right), with the reference path."""
    from matplotlib.cm import viridis
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from nanofab_cli.report.figures import DPI

    fig = Figure(figsize=(10.0, 4.4), dpi=DPI, layout="constrained")
    cut, top = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.15, 1.0]})
    s = sections
    cut.pcolormesh(s.d_angstrom, s.z_angstrom, s.along_path.astype(float), shading="nearest",
                   cmap=ListedColormap(["#f4d6cc", "#cfe3f1"]), vmin=0.0, vmax=1.0, rasterized=True)
    reach = s.path[:, 2] <= TOP_ANGSTROM
    cut.plot(s.path_d_angstrom[reach], s.path[reach, 2], color="black", linewidth=1.2, label="reference path")
    cut.axhline(task.SUCCESS_HEIGHT_ANGSTROM, color="0.3", linestyle="--", linewidth=1, label="success height")
    cut.set_xlabel("D along the path's heading at each height (Å)")
    cut.set_ylabel("z (Å)")
    cut.set_title("cut along the path: bond holds (blue), ruptures (red)", fontsize=9.5)
    cut.set_aspect("equal")
    cut.legend(loc="lower right", fontsize=8, frameon=True, framealpha=0.9)

    colours = viridis(np.linspace(0.0, 0.9, len(SLICE_HEIGHTS_ANGSTROM)))
    handles = []
    for height, holds, colour in zip(SLICE_HEIGHTS_ANGSTROM, s.slices, colours):
        if holds.any() and not holds.all():
            top.contour(s.x_angstrom, s.y_angstrom, holds.astype(float), levels=[0.5], colors=[colour], linewidths=1.3)
        handles.append(Line2D([], [], color=colour, linewidth=1.3, label=f"z = {height:g} Å"))
    top.plot(s.path[reach, 0], s.path[reach, 1], color="black", linewidth=1.0, linestyle=":")
    top.plot([0.0], [0.0], marker="+", color="black", markersize=9)
    handles.append(Line2D([], [], color="black", linewidth=1.0, linestyle=":", label="reference path"))
    top.set_xlabel("x (Å)")
    top.set_ylabel("y (Å)")
    top.set_aspect("equal")
    top.set_title("from above: where the bond holds at each height (inside the outline)", fontsize=9.5)
    top.legend(handles=handles, loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=11)
    return fig
