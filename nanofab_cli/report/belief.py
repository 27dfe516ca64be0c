"""The corridor planner's figure (kind corridor-planner): the chance that the bond holds on the vertical plane
of a trajectory, as the planner believed it before the next episode (its snapshots), beside the Q-agent's Fig. 2C.

A snapshot is the planner's belief as its plan weighs it (agent/corridor_planner.py, `snapshot`; the layout is
planner_config.SNAPSHOT_CORRIDOR): the drawn corridor, centre x, y and radius (Å) at each lattice layer, and
the predictive corridors of the layers below radial_from, whose mean the plan takes there. Here the chance is
the planner's own, with the settings the run was made with (`belief_settings` of the showcase's; defaults for
those not given): model_trust times a
logistic of how far inside a corridor a position lies, in units of the soft edge, the distance measured across
the corridor's tilted axis as the planner measures it; in the predictive corridors' layers the mean of that
over them, above them the drawn corridor's; within bonding_radius of the bonding point, where the snapshot holds the
predictive corridors' planes of the bonding region, the mean over those planes of a logistic of how far below the
plane a position lies (the planner's `_plane_margin`). A snapshot taken before snapshots kept the predictive corridors
(or of a plan without them) is drawn by its drawn corridor alone. The evidence's overrides of the plan (a
recent rupture avoided, a recent held position trusted) are not drawn: this is the belief. numpy only.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from drivers.task import Z_STEP_ANGSTROM
from nanofab_cli.agent.planner_config import (BONDING_TOLERANCE, LAYERS, SNAPSHOT_CORRIDOR, PlannerConfig, config_with,
                                              predictive_shape, snapshot_planes)
from nanofab_cli.report.groups import ReportError, ShowcaseSnapshots
from nanofab_cli.report.value import ValuePlane, snapshot_plane

FIGURE_SETTINGS = ("edge", "model_trust", "bonding_radius")
"""The planner's settings that the chance drawn here depends on (the snapshot holds the corridors themselves)."""


def belief_settings(settings: Mapping[str, Any] | None) -> PlannerConfig:
    """The planner's settings for the figure: those of FIGURE_SETTINGS that `settings` (a run's agent options, or a
    tip's saved settings) gives, the defaults for the others; a ReportError names a value the planner refuses."""
    chosen = {name: value for name, value in dict(settings or {}).items() if name in FIGURE_SETTINGS}
    try:
        return config_with(chosen)
    except (TypeError, ValueError) as exc:
        raise ReportError(f"the corridor planner's settings: {exc}") from None


def hold_probabilities(snapshots: Sequence[Sequence[float]], positions: np.ndarray,
                       config: PlannerConfig | None = None) -> np.ndarray:
    """(snapshots, N): the chance the bond holds at (N, 3) positions (Å) in the belief of each snapshot, with the
    planner's settings `config` (None: its defaults)."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    config = PlannerConfig() if config is None else config
    return np.stack([_hold_probability(np.asarray(values, dtype=float), positions, config) for values in snapshots])


def _hold_probability(values: np.ndarray, positions: np.ndarray, config: PlannerConfig) -> np.ndarray:
    if values.ndim != 1:
        raise ReportError(f"a corridor snapshot of shape {values.shape}, expected one row of numbers")
    try:
        count, lower = predictive_shape(values)
    except ValueError as exc:
        raise ReportError(f"corridor snapshot: {exc}") from None
    layer = np.clip(np.rint(positions[:, 2] / Z_STEP_ANGSTROM).astype(int), 0, LAYERS)  # above: the top layer's
    below = layer < lower  # the predictive corridors' layers (none without them)
    hold = np.empty(len(positions))
    drawn = values[:SNAPSHOT_CORRIDOR].reshape(LAYERS + 1, 1, 3)
    hold[~below] = _corridors_hold(drawn, layer[~below], positions[~below], config.edge)[:, 0]
    if count:
        predictive = values[SNAPSHOT_CORRIDOR + 2:SNAPSHOT_CORRIDOR + 2 + 3 * count * lower].reshape(lower, count, 3)
        hold[below] = _corridors_hold(predictive, layer[below], positions[below], config.edge).mean(axis=1)
        planes = snapshot_planes(values)
        if planes is not None:
            height = layer * Z_STEP_ANGSTROM
            distance2 = (positions[:, :2] ** 2).sum(axis=1) + height ** 2
            bonding = below & (distance2 <= config.bonding_radius ** 2 + BONDING_TOLERANCE)
            hold[bonding] = _planes_hold(np.reshape(planes, (count, 3)), positions[bonding, :2],
                                         height[bonding], config.edge).mean(axis=1)
    return config.model_trust * hold


def _planes_hold(planes: np.ndarray, lateral: np.ndarray, height: np.ndarray, edge: float) -> np.ndarray:
    """(N, count): the chance the bond holds at lateral positions (N, 2) at heights (N,) below each of the planes
    (count, 3: direction, tilt, offset): a logistic of how far below the plane n . p = offset a position lies, with
    n = (-sin tilt cos direction, -sin tilt sin direction, cos tilt)."""
    direction, tilt, offset = planes[:, 0], planes[:, 1], planes[:, 2]
    along = lateral[:, :1] * np.cos(direction) + lateral[:, 1:2] * np.sin(direction)
    above = -np.sin(tilt) * along + np.cos(tilt) * height[:, None]
    return 1.0 / (1.0 + np.exp(-(offset - above) / edge))


def _corridors_hold(corridors: np.ndarray, layer: np.ndarray, positions: np.ndarray, edge: float) -> np.ndarray:
    """(N, count): the chance the bond holds at each position in each of `corridors` (layers, count, 3), the
    position's layer `layer` (N,): a logistic of how far inside the corridor's tilted axis it lies."""
    centre, radius = corridors[..., :2], corridors[..., 2]
    if len(centre) > 1:
        velocity = np.concatenate([centre[1:2] - centre[:1], np.diff(centre, axis=0)], axis=0)
    else:
        velocity = np.zeros_like(centre)
    offset = positions[:, None, :2] - centre[layer]  # (N, count, 2)
    v = velocity[layer]
    speed = np.maximum(np.linalg.norm(v, axis=-1), 1e-9)
    along = (offset * v).sum(-1) / speed
    across2 = np.maximum((offset * offset).sum(-1) - along ** 2, 0.0)
    tilt2 = 1.0 / (1.0 + (speed / Z_STEP_ANGSTROM) ** 2)
    d = np.sqrt(across2 + along ** 2 * tilt2)
    return 1.0 / (1.0 + np.exp(-(radius[layer] - d) / edge))


def hold_plane(showcase: ShowcaseSnapshots) -> ValuePlane:
    config = belief_settings(dict(showcase.settings))

    def evaluate(snapshots: Sequence[Sequence[float]], positions: np.ndarray) -> np.ndarray:
        return hold_probabilities(snapshots, positions, config)

    return snapshot_plane(showcase, evaluate, quantity="chance the bond holds",
                          title="What the corridor planner believes", reference="cf. the Q-agent's V, Fig. 2C")
