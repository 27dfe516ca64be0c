"""Each figure shows the computed series, and is written as a PNG of the documented size."""

import math

import numpy as np
import pytest
from matplotlib.collections import PathCollection, QuadMesh
from matplotlib.image import AxesImage, imread

from nanofab_cli.report import figures, maps
from nanofab_cli.report.groups import (Episode, Experiment, Group, ReportError, ShowcaseSnapshots, ValueSnapshot,
                                      report_statistics)
from nanofab_cli.report.swarm import swarm_offsets


def _trajectory(direction, steps=25):
    """A lattice path that rises 0.1 Å per step and moves 0.3 Å laterally every third step."""
    p = [(0.0, 0.0, 0.0)]
    for k in range(1, steps + 1):
        x, y, z = p[-1]
        if k % 3 == 0:
            x, y = x + 0.3 * direction[0], y + 0.3 * direction[1]
        p.append((round(x, 4), round(y, 4), round(0.1 * k, 4)))
    return np.array(p)


def _experiment(name, n, rupture_positions, success_direction=(-1, -1)):
    episodes = [Episode(k, "rupture", p[2], tuple(p)) for k, p in enumerate(rupture_positions, start=1)]
    if n is not None:
        t = _trajectory(success_direction, 140)
        episodes.append(Episode(n, "success", float(t[-1, 2]), tuple(t[-1]), t))
    return Experiment(name, n, tuple(episodes))


@pytest.fixture(scope="module")
def stats():
    rng = np.random.default_rng(7)

    def ruptures(count):
        xy = np.round(rng.normal(size=(count, 2)) * 1.5 / 0.3) * 0.3
        z = np.round(rng.uniform(0.3, 10, size=count), 1)
        return np.column_stack([xy, z])

    both = [_experiment(f"run {i}", len(r) + 1, r) for i, r in enumerate([ruptures(3), ruptures(3), ruptures(5), ruptures(1)])]
    baseline = [_experiment("run 0", None, ruptures(12)), _experiment("run 1", 13, ruptures(12), (1, -1))]
    groups = [Group("both", tuple(both), episode_limit=12), Group("baseline", tuple(baseline), episode_limit=12)]
    return report_statistics(groups, source="hand-made")


def _png_size(path):
    image = imread(path)
    return image.shape[1], image.shape[0]


def _by_gid(figure, kind, gid):
    found = [a for ax in figure.axes for a in ax.get_children() if isinstance(a, kind) and a.get_gid() == gid]
    assert len(found) == 1, f"expected one {kind.__name__} {gid!r}, found {len(found)}"
    return found[0]


def test_swarm_offsets_keep_markers_apart_and_centred():
    values = np.array([10.0, 10.0, 10.0, 11.0, 40.0])
    offsets = swarm_offsets(values, diameter_px=4.0)
    assert offsets[4] == 0.0  # alone at its height: on the centre line
    for i in range(len(values)):
        for j in range(i):
            assert math.hypot(values[i] - values[j], offsets[i] - offsets[j]) >= 4.0 - 1e-9
    assert sorted(np.abs(offsets[:3])) == pytest.approx([0.0, 4.0, 4.0])


def test_episodes_figure_shows_every_n_at_its_group_and_failures_at_the_limit(stats, tmp_path):
    fig = figures.episodes_figure(stats.groups)
    for i, g in enumerate(stats.groups):
        solved = _by_gid(fig, PathCollection, f"solved:{g.name}").get_offsets()
        failed = _by_gid(fig, PathCollection, f"failed:{g.name}").get_offsets()
        assert sorted(solved[:, 1]) == sorted(n for n in g.n if n is not None)
        assert failed[:, 1].tolist() == [p for n, p in zip(g.n, g.episodes_performed) if n is None]
        assert np.all(np.abs(np.concatenate([solved[:, 0], failed[:, 0]]) - i) <= 0.45)
        probability = g.summary["agent_failure_probability"]
        text = next(t for t in fig.axes[0].texts if t.get_gid() == f"failure:{g.name}").get_text()
        assert f"{100 * probability:.0f} %" in text and f"{g.summary['agent_failures']} of {len(g.n)}" in text
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["both", "baseline"]
    assert ax.get_ylabel() and ax.get_xlabel() and fig.get_suptitle()
    path = figures.save(fig, tmp_path / "episodes.png")
    assert _png_size(path) == (1125, 720)


def test_rupture_probability_figure_draws_the_computed_probability(stats, tmp_path):
    fig = figures.rupture_probability_figure(stats.groups)
    assert len(fig.axes) == len(stats.groups)
    for ax, g in zip(fig.axes, stats.groups):
        rp = g.rupture_probability
        bars = [p for p in ax.patches if p.get_gid() == f"rupture:{g.name}"]
        shown = rp.reached > 0
        assert [b.get_x() for b in bars] == pytest.approx(rp.lower_angstrom[shown].tolist())
        assert [b.get_height() for b in bars] == pytest.approx(rp.probability[shown].tolist())
        assert all(b.get_width() == pytest.approx(0.5) for b in bars)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[:2] == ["both", "baseline"]
    assert "Å" in fig.axes[-1].get_xlabel()
    path = figures.save(fig, tmp_path / "rupture.png")
    assert _png_size(path) == (1125, round((1.7 * 2 + 1.5) * 150))


def test_crossing_density_figure_shows_each_groups_histogram(stats, tmp_path):
    fig = maps.crossing_density_figure(stats.groups)
    for g in stats.groups:
        mesh = _by_gid(fig, QuadMesh, f"density:{g.name}")
        shown = np.ma.filled(mesh.get_array(), 0.0).reshape(len(g.crossings.y_edges) - 1, -1)
        np.testing.assert_allclose(shown, 100 * g.crossings.fraction.T)
    # "both" succeeded four times, all along (-1, -1): one bin holds all of them
    assert stats.groups[0].crossings.counts.max() == 4
    assert any("%" in ax.get_ylabel() for ax in fig.axes)  # the colorbar
    path = figures.save(fig, tmp_path / "density.png")
    assert _png_size(path) == (round((3.3 * 2 + 1.3) * 150), round((3.3 + 1.2) * 150))


def test_early_ruptures_figure_shows_positions_and_quadrant_shares(stats, tmp_path):
    fig = maps.early_ruptures_figure(stats.groups)
    for g in stats.groups:
        points = _by_gid(fig, PathCollection, f"early:{g.name}").get_offsets()
        np.testing.assert_allclose(points, g.early_ruptures[:, :2])
        for quadrant, share in g.early_quadrants.items():
            text = next(t for ax in fig.axes for t in ax.texts if t.get_gid() == f"quadrant:{g.name}:{quadrant}")
            assert text.get_text() == f"{share:.0f} %"
    # baseline: two experiments of 12 ruptures, of which the first ten each count
    assert len(stats.groups[1].early_ruptures) == 20
    path = figures.save(fig, tmp_path / "early.png")
    assert _png_size(path) == (round((3.3 * 2 + 0.4) * 150), round((3.3 + 1.2) * 150))


@pytest.fixture(scope="module")
def showcase():
    import torch

    from nanofab_cli.agent import network

    params = network.init_params(2, torch.Generator().manual_seed(1))
    t1 = _trajectory((-1, -1), 30)
    t2 = _trajectory((-1, -1), 60)
    return ShowcaseSnapshots("both", "run 0", (
        ValueSnapshot(1, tuple(params[0].tolist()), t1, tuple(t1[-1])),
        ValueSnapshot(5, tuple(params[1].tolist()), t2, None),
    ))


def test_value_plane_equals_the_agents_own_value_function(showcase):
    import torch

    from nanofab_cli.agent import Agent, AgentConfig
    from nanofab_cli.report.value import value_plane

    plane = value_plane(showcase)
    agent = Agent(AgentConfig(), runs=1)
    agent.params = torch.tensor([showcase.snapshots[1].params])
    i, j = 40, 25  # some z row and D column
    d, z = plane.d_angstrom[j], plane.z_angstrom[i]
    position = torch.tensor([[[-d / math.sqrt(2), -d / math.sqrt(2), z]]], dtype=torch.float32)
    assert plane.values[1, i, j] == pytest.approx(float(agent.value(position)[0, 0]), abs=1e-5)
    # The path along (-1, -1) is at D = |(x, y)| on the plane; 30 steps reach z = 3 Å.
    t = plane.trajectories[0]
    np.testing.assert_allclose(t[:, 0], np.hypot(showcase.snapshots[0].trajectory[:, 0], showcase.snapshots[0].trajectory[:, 1]), atol=1e-9)
    assert plane.ruptures[0] == pytest.approx((t[-1, 0], 3.0))
    assert plane.ruptures[1] is None


@pytest.mark.parametrize("variant", ["both", "model-based"])
def test_a_snapshot_is_drawn_in_its_own_agents_input_units(variant):
    """model-based sees positions in Å, both in units of 1/3 Å: each snapshot names its scale, and V is its agent's."""
    import torch

    from nanofab_cli.agent import Agent
    from nanofab_cli.report.value import state_values

    agent = Agent.create(variant, runs=1, seed=4)
    positions = np.array([[0.0, 0.0, 0.0], [-3.0, -2.0, 7.5], [-8.0, -7.0, 13.0]])
    drawn = state_values(np.array([agent.snapshot(0)]), positions)
    own = agent.value(torch.tensor(positions, dtype=torch.float32).unsqueeze(0))
    np.testing.assert_allclose(drawn[0], own[0].numpy(), atol=1e-5)
    other_scale = state_values(np.array([agent.snapshot(0)[:-1] + [7.0]]), positions)
    assert np.abs(other_scale - drawn).max() > 1e-3  # the scale is used, not assumed


def test_a_snapshot_of_neither_the_weights_nor_the_weights_and_a_scale_is_a_report_error():
    from nanofab_cli.agent import network
    from nanofab_cli.report.value import state_values

    for values in ([0.1] * (network.N_PARAMS + 2), [0.1] * network.N_PARAMS + [-1.0]):
        with pytest.raises(ReportError):
            state_values(np.array([values]), np.zeros((1, 3)))


def test_value_figure_shows_v_trajectory_and_rupture_per_snapshot(showcase, tmp_path):
    from nanofab_cli.report.value import value_plane

    plane = value_plane(showcase)
    fig = maps.value_figure(plane)
    for k, episode in enumerate(plane.episodes):
        image = _by_gid(fig, AxesImage, f"value:{episode}")
        np.testing.assert_allclose(image.get_array(), plane.values[k])
        line = next(l for ax in fig.axes for l in ax.lines if l.get_gid() == f"trajectory:{episode}")
        np.testing.assert_allclose(np.column_stack(line.get_data()), plane.trajectories[k])
    cross = next(l for ax in fig.axes for l in ax.lines if l.get_gid() == "rupture:1")
    assert (cross.get_xdata()[0], cross.get_ydata()[0]) == pytest.approx(plane.ruptures[0])
    assert not any(l.get_gid() == "rupture:5" for ax in fig.axes for l in ax.lines)
    assert "x = y" in fig.get_suptitle()
    path = figures.save(fig, tmp_path / "value.png")
    assert _png_size(path) == (round((3.6 * 2 + 1.0) * 150), round((3.0 + 0.8) * 150))


# -- the vertical plane of the agent's figures ----------------------------------------------------------------


def _heading(degrees):
    return np.cos(np.radians(degrees)), np.sin(np.radians(degrees))


@pytest.mark.parametrize("degrees", [-135.0, 0.0, 37.0, 120.0, 181.0])
def test_the_plane_is_the_one_the_paths_lie_in_and_points_the_way_they_went(degrees):
    from nanofab_cli.report.groups import trajectories_plane

    u = _heading(degrees)
    paths = [_trajectory(u, 140), _trajectory(u, 40)]
    assert trajectories_plane(paths) == pytest.approx(u, abs=1e-3)  # the path is rounded to 0.1 mÅ
    # A path that zigzags across its plane lies in it still (least squares through the z axis).
    zigzag = _trajectory(u, 140).copy()
    zigzag[1::2, :2] += 0.3 * np.array([-u[1], u[0]])
    assert np.dot(trajectories_plane([zigzag]), u) > 0.999


def test_a_short_early_path_astray_moves_the_plane_little_and_no_path_off_the_axis_names_the_builtin_plane():
    from nanofab_cli.report.groups import BUILTIN_DIRECTION_XY, trajectories_plane

    lifted, astray = _trajectory(_heading(30.0), 140), _trajectory(_heading(100.0), 25)
    assert np.degrees(np.arccos(np.dot(trajectories_plane([astray, lifted]), _heading(30.0)))) < 5
    up = np.column_stack([np.zeros(20), np.zeros(20), 0.1 * np.arange(20)])
    for paths in ([], [None], [up], [up[:1]]):
        assert trajectories_plane(paths) == BUILTIN_DIRECTION_XY
