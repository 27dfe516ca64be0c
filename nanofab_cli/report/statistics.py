"""The statistics behind the report's figures, as plain functions of arrays (Å throughout).

Nothing here knows where the numbers come from: the simulate adapter and the tip adapter both
reduce their records to per-episode maximum heights, rupture positions, trajectories and n, and
call these functions.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, NamedTuple, Sequence

import numpy as np

from nanofab_cli.benchmark.results import episode_statistics

RUPTURE_INTERVAL_ANGSTROM = 0.5
"""Width of the z intervals of the rupture probability (paper Fig. 1C, 2B)."""

CROSSING_HEIGHT_ANGSTROM = 2.0
"""The height of highest rupture probability where Fig. 3B looks at successful trajectories."""

CROSSING_BIN_ANGSTROM = 0.3
"""Bin width of the crossing density: one lateral step, so that lattice positions are bin centres."""

EARLY_EPISODES = 10
"""Fig. 3C looks at the ruptures of the first ten episodes of each experiment."""

AXIS_TOLERANCE_ANGSTROM = 1e-6
"""A coordinate closer than this to 0 counts as lying on the axis."""

# Heights on the 0.1 Å lattice are sums of float steps (0.1 * 25 may print as 2.4999999); without this
# slack a point that sits on an interval's edge could fall into the interval below it.
_EDGE_SLACK = 1e-6

QUADRANTS = ("x<0,y<0", "x>0,y<0", "x<0,y>0", "x>0,y>0")
"""Quadrant names, the lower-left one (the built-in trajectory's) first."""


def n_statistics(ns: Sequence[int | None]) -> dict[str, Any]:
    """Experiments, successes, agent failures and the distribution of n; None in `ns` is a failed experiment."""
    stats = dict(episode_statistics(list(ns)))
    experiments = stats.pop("runs")
    return {"experiments": experiments, "agent_failures": experiments - stats["successes"], **stats}


class RuptureProbability(NamedTuple):
    """Per z interval [lower[i], lower[i] + width): ruptures, episodes that reached it, and their ratio."""

    lower_angstrom: np.ndarray
    width_angstrom: float
    ruptures: np.ndarray
    reached: np.ndarray
    probability: np.ndarray  # NaN where no episode reached the interval

    def as_dict(self) -> dict[str, Any]:
        return {
            "interval_width_angstrom": self.width_angstrom,
            "lower_edge_angstrom": json_floats(self.lower_angstrom),
            "ruptures": self.ruptures.astype(int).tolist(),
            "episodes_reached": self.reached.astype(int).tolist(),
            "probability": json_floats(self.probability),
        }


def _interval_index(z: np.ndarray, width: float) -> np.ndarray:
    # Heights below 0 (a real tip may start slightly under its reference) belong to the first interval.
    return np.maximum(np.floor(z / width + _EDGE_SLACK), 0).astype(int)


def rupture_probability(
    episode_max_z: Iterable[float], rupture_z: Iterable[float], width: float = RUPTURE_INTERVAL_ANGSTROM
) -> RuptureProbability:
    """Ruptures whose z falls in each interval over the episodes whose maximum z reached the interval's lower edge.

    Intervals start at z = 0 and cover every episode; an episode that ruptured at z reached z, so
    every rupture is also counted among the episodes that reached its interval.
    """
    max_z = np.asarray(list(episode_max_z), dtype=float)
    rz = np.asarray(list(rupture_z), dtype=float)
    if not width > 0:
        raise ValueError(f"interval width must be positive, got {width}")
    if len(rz) and (not len(max_z) or rz.max() > max_z.max() + _EDGE_SLACK):
        raise ValueError("a rupture lies above every episode's maximum height")
    top = _interval_index(max_z, width)
    count = int(top.max()) + 1 if len(top) else 0
    # reached[i] = episodes whose top interval is i or higher: a reversed cumulative sum of the tops.
    reached = np.bincount(top, minlength=count)[::-1].cumsum()[::-1] if count else np.zeros(0, int)
    ruptures = np.bincount(_interval_index(rz, width), minlength=count)[:count] if len(rz) else np.zeros(count, int)
    with np.errstate(invalid="ignore", divide="ignore"):
        probability = np.where(reached > 0, ruptures / np.maximum(reached, 1), np.nan)
    return RuptureProbability(np.arange(count) * width, width, ruptures, reached, probability)


def crossing_points(trajectories: Iterable[Sequence[Sequence[float]]], z: float = CROSSING_HEIGHT_ANGSTROM) -> np.ndarray:
    """(N, 2) array of the (x, y) where each trajectory first rises through height z.

    Between the two points bracketing z the position is interpolated linearly; a trajectory that
    never reaches z gives no point.
    """
    out = []
    for trajectory in trajectories:
        p = np.asarray(trajectory, dtype=float).reshape(-1, 3)
        if len(p) == 0:
            continue
        at_or_above = np.nonzero(p[:, 2] >= z)[0]
        if len(at_or_above) == 0:
            continue
        j = int(at_or_above[0])
        if j == 0 or p[j, 2] == z:
            out.append(p[j, :2])
            continue
        a, b = p[j - 1], p[j]
        t = (z - a[2]) / (b[2] - a[2])
        out.append(a[:2] + t * (b[:2] - a[:2]))
    return np.asarray(out, dtype=float).reshape(-1, 2)


class Density2D(NamedTuple):
    """A 2D histogram of (x, y) points: counts[i, j] for x in x_edges[i:i+2], y in y_edges[j:j+2]."""

    points: np.ndarray
    counts: np.ndarray
    x_edges: np.ndarray
    y_edges: np.ndarray

    @property
    def fraction(self) -> np.ndarray:
        """Share of all points in each bin (zeros when there are no points)."""
        total = self.counts.sum()
        return self.counts / total if total else self.counts.astype(float)

    def as_dict(self) -> dict[str, Any]:
        return {
            "points": json_floats(self.points),
            "counts": self.counts.astype(int).tolist(),
            "x_edges_angstrom": json_floats(self.x_edges),
            "y_edges_angstrom": json_floats(self.y_edges),
        }


def lattice_edges(low: float, high: float, bin_width: float = CROSSING_BIN_ANGSTROM) -> np.ndarray:
    """Bin edges at odd multiples of bin_width / 2 covering [low, high]: multiples of bin_width are bin centres."""
    first = math.floor(low / bin_width + 0.5)
    last = math.floor(high / bin_width + 0.5)
    return (np.arange(first, max(last, first) + 2) - 0.5) * bin_width


def density_2d(points: np.ndarray, extent: tuple[float, float, float, float] | None = None,
               bin_width: float = CROSSING_BIN_ANGSTROM) -> Density2D:
    """Histogram of (x, y) points on lattice-centred bins; `extent` (x0, x1, y0, y1) fixes the range."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if extent is None:
        if len(points):
            extent = (points[:, 0].min(), points[:, 0].max(), points[:, 1].min(), points[:, 1].max())
        else:
            extent = (0.0, 0.0, 0.0, 0.0)
    x_edges = lattice_edges(extent[0], extent[1], bin_width)
    y_edges = lattice_edges(extent[2], extent[3], bin_width)
    counts, _, _ = np.histogram2d(points[:, 0], points[:, 1], bins=[x_edges, y_edges])
    return Density2D(points, counts.astype(int), x_edges, y_edges)


def early_ruptures(
    ruptures: Iterable[Sequence[float]], episodes: Iterable[int], first: int = EARLY_EPISODES
) -> np.ndarray:
    """(N, 3) rupture positions of one experiment whose episode number (1-based) is at most `first`."""
    r = np.asarray(list(ruptures), dtype=float).reshape(-1, 3)
    e = np.asarray(list(episodes), dtype=int)
    if len(e) != len(r):
        raise ValueError(f"{len(r)} rupture positions but {len(e)} rupture episodes")
    return r[e <= first]


def _negative_share(c: np.ndarray, tolerance: float) -> np.ndarray:
    """Weight of each coordinate on the negative side: 1, 0, or 1/2 on the axis."""
    return np.where(np.abs(c) <= tolerance, 0.5, (c < 0).astype(float))


def quadrant_percentages(xy: np.ndarray, tolerance: float = AXIS_TOLERANCE_ANGSTROM) -> dict[str, float | None]:
    """Percentage of (x, y) points in each quadrant (keys `QUADRANTS`); None for every quadrant without points.

    A point on one axis lies on the border of two quadrants and counts half to each; a point at the
    origin counts a quarter to each. The percentages therefore always add up to 100 and are
    unchanged by mirroring the points at either axis. On the lattice many ruptures lie on an axis
    (the tip moved only along y, say), so dropping them would distort the shares.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) == 0:
        return {q: None for q in QUADRANTS}
    x_neg, y_neg = _negative_share(xy[:, 0], tolerance), _negative_share(xy[:, 1], tolerance)
    x_pos, y_pos = 1.0 - x_neg, 1.0 - y_neg
    weights = {
        "x<0,y<0": x_neg * y_neg,
        "x>0,y<0": x_pos * y_neg,
        "x<0,y>0": x_neg * y_pos,
        "x>0,y>0": x_pos * y_pos,
    }
    return {q: float(100.0 * weights[q].sum() / len(xy)) for q in QUADRANTS}


def json_floats(a: np.ndarray) -> list:
    """A float array as nested lists, NaN as None (JSON has no NaN)."""
    a = np.asarray(a, dtype=float)
    return np.where(np.isnan(a), None, np.round(a, 6)).tolist()
