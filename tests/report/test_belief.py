"""The corridor planner's figure: the chance the bond holds in the corridor it drew, on a trajectory's plane."""

import numpy as np
import pytest

from nanofab_cli.agent.planner_config import LAYERS, PlannerConfig
from nanofab_cli.report.belief import hold_probabilities
from nanofab_cli.report.groups import ReportError


def corridor(centre_of_layer, radius=1.0):
    layers = np.arange(LAYERS + 1)
    centre = np.array([centre_of_layer(k) for k in layers], dtype=float)
    return np.column_stack([centre, np.full(LAYERS + 1, radius)]).ravel()


def test_inside_the_drawn_corridor_the_bond_holds_and_outside_it_breaks():
    straight = corridor(lambda k: (0.0, 0.0))
    p = hold_probabilities(straight[None], np.array([[0.0, 0.0, 5.0], [0.6, 0.0, 5.0], [2.0, 0.0, 5.0]]))[0]
    assert p[0] == pytest.approx(PlannerConfig().model_trust, abs=1e-3)
    assert p[0] > p[1] > 0.5 > p[2] and p[2] < 1e-3


def test_across_a_leaning_corridor_the_distance_counts_in_full_and_along_it_foreshortened():
    # The centre moves 0.1 Å in x per 0.1 Å layer: the axis leans at 45 degrees.
    leaning = corridor(lambda k: (0.1 * k, 0.0))
    z = 5.0
    along = hold_probabilities(leaning[None], np.array([[0.1 * 50 + 1.2, 0.0, z]]))[0, 0]
    across = hold_probabilities(leaning[None], np.array([[0.1 * 50, 1.2, z]]))[0, 0]
    assert along > 0.5 > across  # 1.2 Å along the lean is 0.85 Å from the axis; across it, 1.2 Å


def test_a_snapshot_of_another_length_is_refused():
    with pytest.raises(ReportError, match="expected 423"):
        hold_probabilities(np.zeros((1, 10)), np.zeros((1, 3)))


def test_the_report_of_a_planners_simulation_draws_its_corridors_with_their_chance(tmp_path):
    from matplotlib.image import AxesImage

    from nanofab_cli.report import maps
    from nanofab_cli.report.belief import hold_plane
    from nanofab_cli.report.groups import ShowcaseSnapshots, ValueSnapshot

    straight = corridor(lambda k: (-0.05 * k / 2**0.5, -0.05 * k / 2**0.5), radius=1.5)
    snapshots = (ValueSnapshot(1, list(straight), None, None), ValueSnapshot(5, list(straight), None, None))
    showcase = ShowcaseSnapshots("plan", "run 0", snapshots, kind="corridor-planner")
    plane = hold_plane(showcase)
    # On the plane x = y the drawn centre lies at D = 0.05 k: the chance is highest there, layer by layer.
    row = int(np.argmin(np.abs(plane.z_angstrom - 10.0)))
    assert plane.d_angstrom[int(np.argmax(plane.values[0, row]))] == pytest.approx(5.0, abs=0.15)
    fig = maps.value_figure(plane)
    image = next(a for ax in fig.axes for a in ax.get_images() if a.get_gid() == "value:5")
    assert isinstance(image, AxesImage)
    assert "corridor planner" in fig.get_suptitle()
    assert any(ax.get_ylabel() == "chance the bond holds" for ax in fig.axes)
