"""The corridor planner's figure (kind corridor-planner): the chance that the bond holds on the vertical plane
of a trajectory, in the corridor it drew before the next episode (its snapshots), beside the Q-agent's Fig. 2C.

A snapshot is the drawn corridor: its centre x, y and radius (Å) at each lattice layer
(agent/corridor_planner.py). Here the chance is the planner's own, with its default settings (the showcase
keeps no configuration): model_trust times a logistic of how far inside the corridor a position lies, in
units of the soft edge, the distance measured across the corridor's tilted axis as the planner measures
it. numpy only.
"""

from __future__ import annotations

import numpy as np

from nanofab_cli.agent.planner_config import LAYERS, PlannerConfig
from nanofab_cli.report.groups import ReportError, ShowcaseSnapshots
from nanofab_cli.report.value import ValuePlane, snapshot_plane

Z_STEP_ANGSTROM = 0.1


def hold_probabilities(snapshots: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(snapshots, N): the chance the bond holds at (N, 3) positions (Å) in each drawn corridor (snapshots, 3 (L+1))."""
    snapshots = np.asarray(snapshots, dtype=float)
    if snapshots.ndim != 2 or snapshots.shape[1] != 3 * (LAYERS + 1):
        raise ReportError(f"corridor snapshots of {snapshots.shape[-1]} values, expected {3 * (LAYERS + 1)}")
    config = PlannerConfig()
    corridor = snapshots.reshape(len(snapshots), LAYERS + 1, 3)
    centre, radius = corridor[..., :2], corridor[..., 2]
    velocity = np.concatenate([centre[:, 1:2] - centre[:, :1], np.diff(centre, axis=1)], axis=1)
    layer = np.clip(np.rint(positions[:, 2] / Z_STEP_ANGSTROM).astype(int), 0, LAYERS)  # above: the top layer's
    offset = positions[None, :, :2] - centre[:, layer]  # (snapshots, N, 2)
    v = velocity[:, layer]
    speed = np.maximum(np.linalg.norm(v, axis=-1), 1e-9)
    along = (offset * v).sum(-1) / speed
    across2 = np.maximum((offset * offset).sum(-1) - along ** 2, 0.0)
    tilt2 = 1.0 / (1.0 + (speed / Z_STEP_ANGSTROM) ** 2)
    d = np.sqrt(across2 + along ** 2 * tilt2)
    return config.model_trust / (1.0 + np.exp(-(radius[:, layer] - d) / config.edge))


def hold_plane(showcase: ShowcaseSnapshots) -> ValuePlane:
    return snapshot_plane(showcase, hold_probabilities, quantity="chance the bond holds",
                          title="Corridor drawn by the corridor planner", reference="cf. the Q-agent's V, Fig. 2C")
