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


def with_predictive(drawn, corridors):
    """A snapshot of the drawn corridor followed by predictive corridors (count, layers, 3) as the planner lays them
    out (layer by layer, corridor by corridor)."""
    corridors = np.asarray(corridors, dtype=float)
    count, layers = corridors.shape[:2]
    return np.concatenate([drawn, [count, layers], corridors.transpose(1, 0, 2).ravel()])


def test_below_the_predictive_corridors_top_the_chance_is_their_mean_and_above_it_the_drawn_corridors():
    drawn = corridor(lambda k: (0.0, 0.0))  # radius 1 on the z axis
    layers = 51
    side = [[[x, 0.0, 0.5]] * layers for x in (1.0, -1.0)]  # two narrow corridors beside the axis, to 5 Å
    snapshot = with_predictive(drawn, side)
    trust = PlannerConfig().model_trust
    low = hold_probabilities([snapshot], np.array([[0.0, 0.0, 3.0], [1.0, 0.0, 3.0]]))[0]
    assert low[0] < 0.02  # 1 Å from both of them (0.5 Å outside), though on the drawn corridor's axis
    assert low[1] == pytest.approx(trust / 2, abs=1e-2)  # inside one of the two, outside the other
    high = hold_probabilities([snapshot], np.array([[0.0, 0.0, 8.0], [1.0, 0.0, 8.0]]))[0]
    assert high[0] == pytest.approx(trust, abs=1e-3) and high[1] == pytest.approx(trust / 2, abs=1e-2)
    # A snapshot of the drawn corridor alone (before snapshots kept the predictive ones) is drawn by it everywhere.
    alone = hold_probabilities([drawn], np.array([[0.0, 0.0, 3.0]]))[0]
    assert alone[0] == pytest.approx(trust, abs=1e-3)


def test_snapshots_of_either_layout_are_drawn_together_and_a_damaged_layout_is_refused():
    drawn = corridor(lambda k: (0.0, 0.0))
    snapshot = with_predictive(drawn, [[[0.0, 0.0, 1.0]] * 10])
    assert hold_probabilities([list(drawn), list(snapshot)], np.zeros((2, 3))).shape == (2, 2)
    for damaged, words in ((snapshot[:-1], "expected"), (np.concatenate([drawn, [2.5, 10.0], snapshot[425:]]), "whole"),
                           (np.concatenate([drawn, [1.0]]), "expected 423")):
        with pytest.raises(ReportError, match=words):
            hold_probabilities([damaged], np.zeros((1, 3)))


def test_the_figure_draws_the_plans_own_belief_below_radial_from():
    """The report's chance is the planner's: below radial_from the mean of its predictive corridors, as it plans, and
    within the bonding region the mean of their planes'."""
    import torch

    from nanofab_cli.agent.corridor_planner import CorridorPlanner, _predictive_hold

    agent = CorridorPlanner.create("plan", 1, seed=3, options={"particles": 64, "predictive_corridors": 16})
    lower = agent.predictive.shape[1]
    span = torch.arange(-12, 13)
    layer = torch.arange(lower)
    cells = torch.stack(torch.meshgrid(span, span, indexing="ij"), dim=-1).view(1, 1, 25, 25, 2).expand(1, lower, 25, 25, 2)
    index = torch.cat([cells, layer.view(1, -1, 1, 1, 1).expand(1, lower, 25, 25, 1)], dim=-1).reshape(1, -1, 3)
    plan = agent.hold_chance(index)[0]  # the plan's belief before the evidence's overrides
    positions = index[0].float() * torch.tensor([0.3, 0.3, 0.1])
    drawn = hold_probabilities([agent.snapshot(0)], positions.numpy())[0]
    assert np.allclose(drawn, plan.numpy(), atol=2e-3)
    assert drawn.max() > 0.5 and drawn.min() < 0.5  # the window holds both sides of the belief's edge
    # Within the bonding region that is the planes', not the corridors': the two differ there, and agree beyond.
    corridors = PlannerConfig().model_trust * _predictive_hold(cells, agent.predictive, PlannerConfig().edge).reshape(-1)
    bonding = positions.pow(2).sum(dim=1) <= PlannerConfig().bonding_radius ** 2 + 1e-4
    assert float((corridors - plan)[bonding].abs().max()) > 0.3
    assert np.allclose(drawn[~bonding.numpy()], corridors[~bonding].numpy(), atol=2e-3)


def test_the_chance_is_drawn_with_the_settings_the_run_was_made_with():
    """A run made with another soft edge or trust believed other chances: the figure takes the run's, not the
    defaults; the planner's other settings (and another kind's) change nothing here."""
    from nanofab_cli.report.belief import belief_settings

    straight = corridor(lambda k: (0.0, 0.0))
    positions = np.array([[0.0, 0.0, 5.0], [0.9, 0.0, 5.0], [1.2, 0.0, 5.0]])
    default = hold_probabilities(straight[None], positions)[0]
    assert belief_settings({"particles": 64, "T_act": 0.004}) == PlannerConfig()
    soft = hold_probabilities(straight[None], positions, belief_settings({"edge": 0.4, "model_trust": 0.9}))[0]
    assert soft[0] == pytest.approx(0.9 / (1 + np.exp(-1.0 / 0.4)), abs=1e-6)  # the centre, 1 Å inside
    assert soft[2] > default[2] + 0.1  # outside the corridor a softer edge believes the bond more likely to hold
    assert soft[2] == pytest.approx(0.9 / (1 + np.exp(0.2 / 0.4)), abs=1e-6)


@pytest.mark.parametrize("settings, words", [({"edge": -1.0}, "edge must be a positive number"),
                                             ({"model_trust": "high"}, "model_trust must lie in")])
def test_a_setting_the_planner_refuses_is_a_report_error(settings, words):
    from nanofab_cli.report.belief import belief_settings

    with pytest.raises(ReportError, match=words):
        belief_settings(settings)


def test_a_results_files_agent_options_reach_the_planners_figure():
    from nanofab_cli.report.belief import hold_plane
    from nanofab_cli.report.sources import simulate_groups

    straight = corridor(lambda k: (-0.05 * k / 2**0.5, -0.05 * k / 2**0.5), radius=1.5)
    path = [[-0.035 * k, -0.035 * k, 0.1 * k] for k in range(141)]
    run = {"run": 0, "n": 1, "episode_lengths": [140], "ruptures": [], "rupture_episodes": [], "success_trajectory": path}
    planes = []
    for options in (None, {"model_trust": 0.8}):
        document = {"settings": {"max_episodes": 3, "agent_options": options},
                    "variants": [{"variant": "plan", "agent_kind": "corridor-planner", "runs": [run],
                                  "showcase": {"run": 0, "trajectories": [path],
                                               "snapshots": [{"episode": 1, "params": list(straight)}]}}]}
        _, showcase = simulate_groups(document)
        planes.append(hold_plane(showcase).values)
    assert planes[0].max() == pytest.approx(PlannerConfig().model_trust, abs=1e-3)
    assert planes[1].max() == pytest.approx(0.8, abs=1e-3)
    document["settings"]["agent_options"] = {"edge": -3}
    with pytest.raises(ReportError, match="settings.agent_options: the corridor planner's settings: edge must be"):
        simulate_groups(document)  # where the file is read, before any figure
