"""Groups of experiments (a simulated variant, a real tip) and the statistics the report draws from them.

An adapter turns its source into `Group`s (and, where weights were saved, a `ShowcaseSnapshots`); everything
after that is shared: `report_statistics` gives the numbers for the tables, the JSON and the figures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from nanofab_cli.agent import kinds
from nanofab_cli.report import statistics as st

OUTCOMES = ("rupture", "success", "limit")


class ReportError(ValueError):
    """Input the report cannot use; the message names the source and the problem."""


@dataclass(frozen=True)
class Episode:
    """One episode of one experiment; positions in Å relative to the start of the lift."""

    number: int
    """1-based within its experiment."""
    outcome: str
    """"rupture", "success" or "limit" (stopped at the step limit with the bond intact)."""
    max_z_angstrom: float
    """Highest z the tip reached in this episode."""
    final_position: tuple[float, float, float] | None = None
    """Where the episode ended: for a rupture, the rupture position."""
    trajectory: np.ndarray | None = None
    """(steps + 1, 3) tip positions, where they were kept."""

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            raise ReportError(f"episode {self.number}: unknown outcome {self.outcome!r}")


@dataclass(frozen=True)
class Experiment:
    """One learning run until success or the episode limit: n is the episode of first success, or None."""

    name: str
    n: int | None
    episodes: tuple[Episode, ...]

    @property
    def episodes_performed(self) -> int:
        return len(self.episodes)


@dataclass(frozen=True)
class Group:
    """Experiments that belong together in the figures: one agent variant, or one tip."""

    name: str
    experiments: tuple[Experiment, ...]
    episode_limit: int | None = None
    """Episodes after which an unsuccessful experiment counts as an agent failure, if fixed."""


@dataclass(frozen=True)
class ValueSnapshot:
    """The agent after one episode, that episode's trajectory and its rupture (None if it succeeded)."""

    episode: int
    params: tuple[float, ...]
    """The agent's snapshot (LiftingAgent.snapshot), which its kind's figure reads: the Q-agent's network."""
    trajectory: np.ndarray | None
    rupture: tuple[float, float, float] | None


BUILTIN_DIRECTION_XY = (-2**-0.5, -2**-0.5)
"""The lateral direction the built-in trajectory heads in (its vertical plane is x = y)."""
PLANE_MIN_LATERAL_ANGSTROM = 0.3
"""A trajectory that never got this far (one lateral lattice step) from the z axis names no plane."""


def trajectories_plane(trajectories: Sequence[Any]) -> tuple[float, float]:
    """The lateral unit vector of the vertical plane through the z axis that the trajectories ((N, 3) Å each, as
    arrays or lists of positions; None or empty: not kept) lie nearest to, for the figures drawn on it: the principal direction of all their points' lateral
    positions (least squares through the axis), pointing the way most of them went. A turned or mirrored tip's paths
    do not lie in the built-in one's plane. The built-in direction where no point got PLANE_MIN_LATERAL_ANGSTROM from
    the z axis."""
    kept = [np.asarray(t, dtype=float).reshape(-1, 3)[:, :2] for t in trajectories if t is not None and len(t)]
    lateral = np.concatenate(kept) if kept else np.zeros((0, 2))
    lateral = lateral[np.hypot(lateral[:, 0], lateral[:, 1]) >= PLANE_MIN_LATERAL_ANGSTROM]
    if not len(lateral):
        return BUILTIN_DIRECTION_XY
    _, vectors = np.linalg.eigh(lateral.T @ lateral)
    u = vectors[:, -1]
    if (lateral @ u).sum() < 0:
        u = -u
    return float(u[0]), float(u[1])


@dataclass(frozen=True)
class ShowcaseSnapshots:
    """Snapshots of the agent of one experiment (for the Q-agent, its value function), and the vertical
    plane its trajectories lie in."""

    group: str
    experiment: str
    snapshots: tuple[ValueSnapshot, ...]
    direction_xy: tuple[float, float] = BUILTIN_DIRECTION_XY
    """Unit vector of the plane's lateral coordinate D: `trajectories_plane` of the experiment's trajectories
    (the built-in trajectory heads along (-1, -1)/sqrt 2)."""
    kind: str = kinds.DEFAULT_KIND
    """The agent's kind (agent/kinds.py), whose figure draws the snapshots (report/build.py)."""
    settings: tuple[tuple[str, Any], ...] = ()
    """The agent's settings the run was made with, as far as the source records them (a results file's agent
    options, a tip's saved settings), by name; its kind's figure takes those it depends on."""


@dataclass
class GroupStatistics:
    """Everything the report shows about one group."""

    name: str
    summary: dict[str, Any]
    n: list[int | None]
    episodes_performed: list[int]
    episode_limit: int | None
    rupture_probability: st.RuptureProbability
    crossings: st.Density2D
    early_ruptures: np.ndarray
    early_quadrants: dict[str, float | None]

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON data (NaN as None)."""
        return {
            "name": self.name,
            **self.summary,
            "n": self.n,
            "episodes_performed": self.episodes_performed,
            "episode_limit": self.episode_limit,
            "rupture_probability": self.rupture_probability.as_dict(),
            "crossings_z2": self.crossings.as_dict(),
            "early_ruptures": {
                "first_episodes": st.EARLY_EPISODES,
                "positions_angstrom": st.json_floats(self.early_ruptures),
                "quadrant_percent": self.early_quadrants,
            },
        }


@dataclass
class ReportStatistics:
    """The statistics of every group of one source, and the showcase for the value figure."""

    source: str
    groups: list[GroupStatistics]
    showcase: ShowcaseSnapshots | None = None
    settings: dict[str, Any] = field(default_factory=dict)
    group_label: str = "agent variant"
    """What a group is, for axis labels and table headers ("agent variant", "tip")."""
    notes: list[str] = field(default_factory=list)
    """What the reader should know about what was not drawn (a kind of agent without a figure)."""
    population: dict[str, Any] | None = None
    """A simulate file's population (each run's own tip), for the corridor figure; None for a single tip."""
    tip_classes: dict[str, Any] | None = None
    """A simulate file's results by tip class (`classes.tip_class_table`); None for real tips."""

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON data; the showcase only by name and episodes (its weights stay in the source)."""
        showcase = None
        if self.showcase is not None:
            showcase = {
                "group": self.showcase.group,
                "experiment": self.showcase.experiment,
                "snapshot_episodes": [s.episode for s in self.showcase.snapshots],
            }
        return {
            "source": self.source,
            "group_label": self.group_label,
            "settings": self.settings,
            "crossing_height_angstrom": st.CROSSING_HEIGHT_ANGSTROM,
            "groups": [g.as_dict() for g in self.groups],
            "value_function_showcase": showcase,
            **({"tip_classes": self.tip_classes} if self.tip_classes is not None else {}),
            **({"notes": list(self.notes)} if self.notes else {}),
        }


def _success_trajectories(group: Group) -> list[np.ndarray]:
    return [e.trajectory for x in group.experiments for e in x.episodes if e.outcome == "success" and e.trajectory is not None]


def _ruptures(experiment: Experiment) -> list[Episode]:
    return [e for e in experiment.episodes if e.outcome == "rupture" and e.final_position is not None]


def group_statistics(group: Group, crossing_extent: tuple[float, float, float, float] | None = None) -> GroupStatistics:
    """The statistics of one group; `crossing_extent` puts every group's crossing density on the same bins."""
    ruptured = [_ruptures(x) for x in group.experiments]
    early = [st.early_ruptures([e.final_position for e in r], [e.number for e in r]) for r in ruptured]
    early_positions = np.concatenate(early) if early else np.zeros((0, 3))
    try:
        probability = st.rupture_probability(
            [e.max_z_angstrom for x in group.experiments for e in x.episodes],
            [e.final_position[2] for r in ruptured for e in r],
        )
    except ValueError as exc:
        raise ReportError(f"{group.name}: {exc}") from None
    return GroupStatistics(
        name=group.name,
        summary=st.n_statistics([x.n for x in group.experiments]),
        n=[x.n for x in group.experiments],
        episodes_performed=[x.episodes_performed for x in group.experiments],
        episode_limit=group.episode_limit,
        rupture_probability=probability,
        crossings=st.density_2d(st.crossing_points(_success_trajectories(group)), crossing_extent),
        early_ruptures=early_positions,
        early_quadrants=st.quadrant_percentages(early_positions[:, :2]),
    )


def report_statistics(
    groups: list[Group],
    source: str,
    showcase: ShowcaseSnapshots | None = None,
    settings: dict[str, Any] | None = None,
    group_label: str = "agent variant",
) -> ReportStatistics:
    """The statistics of every group, in the given order, with crossing densities on common bins.

    This is where every adapter ends: the simulate file's now, the tips' later (with group_label="tip").
    """
    if not groups:
        raise ReportError(f"{source}: no groups of experiments to report")
    pooled = np.concatenate([st.crossing_points(_success_trajectories(g)) for g in groups])
    extent = None
    if len(pooled):
        extent = (pooled[:, 0].min(), pooled[:, 0].max(), pooled[:, 1].min(), pooled[:, 1].max())
    return ReportStatistics(source, [group_statistics(g, extent) for g in groups], showcase, settings or {}, group_label)
