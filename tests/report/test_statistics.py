"""The report's statistics on hand-made data, where the right answer can be counted by hand."""

import math

import numpy as np
import pytest

from nanofab_cli.report import statistics as st
from nanofab_cli.report.groups import Episode, Experiment, Group, ReportError, group_statistics, report_statistics


# -- n per group -------------------------------------------------------------------------------------


def test_n_statistics_counts_failures_and_uses_only_successes_for_quartiles():
    s = st.n_statistics([4, None, 2, 10, None, 6])
    assert (s["experiments"], s["successes"], s["agent_failures"]) == (6, 4, 2)
    assert s["agent_failure_probability"] == pytest.approx(2 / 6)
    # successes 2, 4, 6, 10: median 5, linear-interpolated quartiles 3.5 and 7
    assert (s["median"], s["q1"], s["q3"]) == (5.0, 3.5, 7.0)
    assert "runs" not in s


def test_n_statistics_of_only_failures_has_no_median():
    s = st.n_statistics([None, None])
    assert s["agent_failure_probability"] == 1.0
    assert s["median"] is None and s["q1"] is None


# -- rupture probability per 0.5 Å interval ----------------------------------------------------------


def test_rupture_probability_divides_by_episodes_that_reached_each_interval():
    # Four episodes: ruptures at 0.3 and 2.2 Å, one success at 3.0 Å, one rupture at 2.4 Å.
    max_z = [0.3, 2.2, 3.0, 2.4]
    rp = st.rupture_probability(max_z, [0.3, 2.2, 2.4])
    assert rp.lower_angstrom.tolist() == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    assert rp.ruptures.tolist() == [1, 0, 0, 0, 2, 0, 0]
    assert rp.reached.tolist() == [4, 3, 3, 3, 3, 1, 1]
    assert rp.probability[0] == pytest.approx(0.25)
    assert rp.probability[4] == pytest.approx(2 / 3)
    assert rp.probability[5] == 0.0


def test_a_height_on_an_interval_edge_belongs_to_the_interval_above_despite_float_steps():
    # A height computed in float32 or summed step by step can land a rounding error below the edge.
    below = float(np.nextafter(2.5, 0.0))
    rp = st.rupture_probability([2.5, below], [2.5, below])
    assert rp.ruptures.tolist() == [0, 0, 0, 0, 0, 2]
    assert rp.reached[-1] == 2


def test_rupture_probability_has_no_value_where_no_episode_got():
    rp = st.rupture_probability([0.2], [])
    assert rp.reached.tolist() == [1] and rp.probability.tolist() == [0.0]
    empty = st.rupture_probability([], [])
    assert len(empty.probability) == 0


def test_a_rupture_above_every_episode_is_refused():
    with pytest.raises(ValueError):
        st.rupture_probability([1.0], [3.0])


def test_rupture_probability_as_json_has_none_for_unreached_intervals():
    rp = st.RuptureProbability(np.array([0.0, 0.5]), 0.5, np.array([1, 0]), np.array([2, 0]), np.array([0.5, np.nan]))
    assert rp.as_dict()["probability"] == [0.5, None]


# -- crossings at z = 2 Å ----------------------------------------------------------------------------


def test_crossing_interpolates_between_the_points_bracketing_the_height():
    trajectory = [[0, 0, 0], [0, 0, 1.5], [-1.0, 0.4, 2.5], [-3, 3, 5]]
    # z = 2 is halfway from 1.5 to 2.5
    np.testing.assert_allclose(st.crossing_points([trajectory]), [[-0.5, 0.2]])


def test_crossing_uses_a_point_exactly_at_the_height_and_skips_short_trajectories():
    on = [[0, 0, 0], [0.3, -0.6, 2.0], [0.9, 0.9, 2.1]]
    short = [[0, 0, 0], [0, 0, 1.9]]
    np.testing.assert_allclose(st.crossing_points([on, short]), [[0.3, -0.6]])


def test_crossing_takes_the_first_upward_passage():
    wobbly = [[0, 0, 0], [1, 0, 2.0], [2, 0, 1.8], [3, 0, 2.2]]
    assert st.crossing_points([wobbly])[:, 0].tolist() == [1.0]


def test_density_bins_are_centred_on_lattice_positions():
    points = np.array([[0.0, 0.0], [0.3, 0.0], [0.3, 0.0], [-0.6, 0.3]])
    d = st.density_2d(points)
    assert d.x_edges.tolist() == pytest.approx([-0.75, -0.45, -0.15, 0.15, 0.45])
    assert d.y_edges.tolist() == pytest.approx([-0.15, 0.15, 0.45])
    x_centres = (d.x_edges[:-1] + d.x_edges[1:]) / 2
    i = int(np.argmin(abs(x_centres - 0.3)))
    assert d.counts[i, 0] == 2
    assert d.counts.sum() == 4
    assert d.fraction.sum() == pytest.approx(1.0)


def test_density_with_a_fixed_extent_covers_it():
    d = st.density_2d(np.zeros((0, 2)), extent=(-1.0, 1.0, -0.3, 0.3))
    assert d.x_edges[0] <= -1.0 and d.x_edges[-1] >= 1.0
    assert d.counts.sum() == 0 and d.fraction.sum() == 0


# -- early ruptures and quadrants --------------------------------------------------------------------


def test_early_ruptures_keep_only_the_first_ten_episodes():
    positions = [[1, 1, 1], [2, 2, 2], [3, 3, 3]]
    kept = st.early_ruptures(positions, [1, 10, 11])
    assert kept[:, 0].tolist() == [1.0, 2.0]


def test_quadrant_percentages_of_points_off_the_axes():
    xy = np.array([[-1, -1], [-2, -0.5], [1, -1], [-1, 1]])
    q = st.quadrant_percentages(xy)
    assert q == {"x<0,y<0": 50.0, "x>0,y<0": 25.0, "x<0,y>0": 25.0, "x>0,y>0": 0.0}


def test_a_point_on_an_axis_counts_half_to_each_neighbouring_quadrant():
    q = st.quadrant_percentages(np.array([[0.0, -1.0], [-1.0, -1.0]]))
    assert q["x<0,y<0"] == 75.0 and q["x>0,y<0"] == 25.0
    origin = st.quadrant_percentages(np.array([[0.0, 0.0]]))
    assert set(origin.values()) == {25.0}


def test_quadrant_percentages_always_add_up_and_are_mirror_symmetric():
    rng = np.random.default_rng(3)
    xy = np.round(rng.normal(size=(50, 2)) * 2 / 0.3) * 0.3  # on the lattice: many points on an axis
    q = st.quadrant_percentages(xy)
    assert sum(q.values()) == pytest.approx(100.0)
    mirrored = st.quadrant_percentages(xy * [-1, 1])
    assert mirrored["x>0,y<0"] == pytest.approx(q["x<0,y<0"])
    assert mirrored["x<0,y>0"] == pytest.approx(q["x>0,y>0"])


def test_quadrant_percentages_without_points_are_undefined():
    assert set(st.quadrant_percentages(np.zeros((0, 2))).values()) == {None}


# -- one group, all together -------------------------------------------------------------------------


def _experiment(name, n, episodes):
    return Experiment(name, n, tuple(episodes))


def _rupture(number, position):
    return Episode(number, "rupture", position[2], tuple(position))


def _success(number, trajectory):
    t = np.asarray(trajectory, dtype=float)
    return Episode(number, "success", t[:, 2].max(), tuple(t[-1]), t)


def test_group_statistics_combine_every_experiment():
    path = [[0, 0, 0], [0, 0, 1.0], [-0.6, -0.6, 3.0]]
    first = _experiment("a", 2, [_rupture(1, [0.3, 0.0, 2.2]), _success(2, path)])
    ruptures_only = [_rupture(k, [-0.3 * k, -0.3, 0.1 * k]) for k in range(1, 13)]
    second = _experiment("b", None, ruptures_only)
    g = group_statistics(Group("tip D", (first, second), episode_limit=12))
    assert (g.summary["experiments"], g.summary["successes"], g.summary["agent_failures"]) == (2, 1, 1)
    assert g.n == [2, None] and g.episodes_performed == [2, 12]
    # 13 ruptures in all; 11 of them in episodes 1..10 (the first one of "a" and ten of "b")
    assert g.rupture_probability.ruptures.sum() == 13
    assert len(g.early_ruptures) == 11
    assert g.early_quadrants["x<0,y<0"] == pytest.approx(100 * 10 / 11)
    np.testing.assert_allclose(g.crossings.points, [[-0.3, -0.3]])
    # every episode starts in the first interval
    assert g.rupture_probability.reached[0] == 14


def test_report_puts_every_group_on_common_crossing_bins():
    near = _experiment("a", 1, [_success(1, [[0, 0, 0], [0, 0, 3]])])
    far = _experiment("b", 1, [_success(1, [[0, 0, 0], [-3, -3, 3]])])
    stats = report_statistics([Group("near", (near,)), Group("far", (far,))], source="hand-made")
    assert stats.groups[0].crossings.x_edges.tolist() == stats.groups[1].crossings.x_edges.tolist()
    assert stats.groups[0].crossings.x_edges[0] <= -2.0


def test_unknown_outcome_and_empty_report_are_refused():
    with pytest.raises(ReportError):
        Episode(1, "exploded", 1.0)
    with pytest.raises(ReportError):
        report_statistics([], source="nothing")


def test_as_dict_is_plain_json():
    import json

    g = group_statistics(Group("g", (_experiment("a", None, [_rupture(1, [0, 0, 0.5])]),)))
    document = json.loads(json.dumps(g.as_dict(), allow_nan=False))
    assert document["early_ruptures"]["quadrant_percent"]["x<0,y<0"] == 25.0
    assert math.isclose(document["rupture_probability"]["probability"][1], 1.0)
