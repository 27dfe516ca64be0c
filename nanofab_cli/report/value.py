"""The Q-agent's figure (kind q-network): the state value V on the vertical plane of a trajectory,
from its snapshots, the saved network weights (paper Fig. 2C).

report/build.py draws it for a showcase whose agent's kind names it (kinds.AgentKind.figure). The only
part of the report that needs torch; it is imported when V is evaluated, so that tables and JSON do
not load it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from nanofab_cli.report.groups import ReportError, ShowcaseSnapshots

GRID_STEP_ANGSTROM = 0.1

MAX_GRID_POINTS = 200_000
"""V is evaluated for every snapshot at once; trajectories far out widen the plane, and then the grid is coarser."""


class ValuePlane(NamedTuple):
    """V after each snapshot episode on a (z, D) grid, and each episode's trajectory projected on the plane."""

    group: str
    experiment: str
    direction_xy: tuple[float, float]
    d_angstrom: np.ndarray  # (nd,) lateral coordinate along direction_xy
    z_angstrom: np.ndarray  # (nz,)
    episodes: list[int]
    values: np.ndarray  # (snapshots, nz, nd)
    trajectories: list[np.ndarray | None]  # (points, 2): D, z
    ruptures: list[tuple[float, float] | None]  # D, z
    quantity: str = "state value V"
    """What `values` are, for the colour bar; the figure's title names it too."""
    title: str = "Value function V"
    reference: str = "Fig. 2C"


def project(points: np.ndarray, direction_xy: tuple[float, float]) -> np.ndarray:
    """(N, 2) of D = (x, y)·direction and z for (N, 3) positions: the projection onto the vertical plane."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return np.stack([p[:, :2] @ np.asarray(direction_xy, dtype=float), p[:, 2]], axis=1)


def _extent(projected: list[np.ndarray]) -> tuple[tuple[float, float], tuple[float, float]]:
    # At least the built-in task's region (the tip starts at D = 0 and succeeds at z = 14 Å), widened to every trajectory.
    d_low, d_high, z_high = -4.0, 16.0, 15.0
    for p in projected:
        if len(p):
            d_low, d_high = min(d_low, p[:, 0].min() - 1.0), max(d_high, p[:, 0].max() + 1.0)
            z_high = max(z_high, p[:, 1].max() + 1.0)
    return (d_low, d_high), (0.0, z_high)


def state_values(snapshots, positions_angstrom: np.ndarray) -> np.ndarray:
    """V(s) = sum_a softmax(Q / T_act) Q at (N, 3) positions for (snapshots, values) Q-agent snapshots (each its
    network's weights and input scale, `learner.snapshot_network`): (snapshots, N)."""
    import torch

    from nanofab_cli.agent import AgentConfig, network
    from nanofab_cli.agent.learner import snapshot_network
    from nanofab_cli.agent.targets import boltzmann

    rows = [np.asarray(row, dtype=np.float32) for row in snapshots]
    if not rows or any(row.ndim != 1 for row in rows):
        raise ReportError("snapshots expected as one row of network weights each")
    try:
        parts = [snapshot_network(row) for row in rows]
    except ValueError as exc:
        raise ReportError(str(exc)) from None
    flat = torch.stack([params for params, _ in parts])
    scale = torch.tensor([s for _, s in parts], dtype=torch.float32).view(-1, 1, 1)
    x = torch.from_numpy(np.asarray(positions_angstrom, dtype=np.float32)).unsqueeze(0) * scale
    with torch.no_grad():  # every variant acts with the same temperature, T_act
        q, _ = network.forward(network.layers(flat), x.contiguous())
        v = (boltzmann(q, AgentConfig().T_act) * q).sum(dim=-1)
    return v.numpy().astype(float)


def value_plane(showcase: ShowcaseSnapshots, step: float = GRID_STEP_ANGSTROM) -> ValuePlane:
    """V of every snapshot of the showcase on the vertical plane along its direction."""
    return snapshot_plane(showcase, state_values, step)


def snapshot_plane(showcase: ShowcaseSnapshots, evaluate, step: float = GRID_STEP_ANGSTROM, **words: str) -> ValuePlane:
    """`evaluate(snapshots' params (a list, one sequence of numbers each), (N, 3) positions) -> (snapshots, N)` on the
    showcase's vertical plane; `words` name the quantity (ValuePlane's quantity, title, reference)."""
    if not showcase.snapshots:
        raise ReportError(f"{showcase.group}: no snapshots of its agent to draw")
    u = showcase.direction_xy
    projected = [None if s.trajectory is None else project(s.trajectory, u) for s in showcase.snapshots]
    (d0, d1), (z0, z1) = _extent([p for p in projected if p is not None])
    step = max(step, ((d1 - d0) * (z1 - z0) / MAX_GRID_POINTS) ** 0.5)
    d = np.arange(round(d0 / step), round(d1 / step) + 1) * step
    z = np.arange(round(z0 / step), round(z1 / step) + 1) * step
    dd, zz = np.meshgrid(d, z)
    positions = np.stack([dd.ravel() * u[0], dd.ravel() * u[1], zz.ravel()], axis=1)
    values = evaluate([s.params for s in showcase.snapshots], positions).reshape(-1, len(z), len(d))
    ruptures = [None if s.rupture is None else tuple(project(np.array(s.rupture), u)[0]) for s in showcase.snapshots]
    return ValuePlane(showcase.group, showcase.experiment, u, d, z, [s.episode for s in showcase.snapshots],
                      values, projected, ruptures, **words)
