"""Transforms of a reference trajectory on known points, and a tip's corridor built from its transformed trajectory."""

import numpy as np
import pytest

from drivers.simulated.corridor import Corridor, builtin_trajectory
from drivers.simulated.tip import SimulatedTip
from drivers.simulated.transforms import bend, bend_angle, mirror, scale_lateral, transform_trajectory, turn


def test_a_turn_of_90_degrees_maps_x_onto_y_and_keeps_z():
    points = np.array([[1.0, 0.0, 2.0], [0.0, 1.0, 5.0]])
    assert np.allclose(turn(points, 90.0), [[0.0, 1.0, 2.0], [-1.0, 0.0, 5.0]])
    assert np.allclose(turn(points, 360.0), points)


def test_mirror_reflects_x_only():
    points = np.array([[1.5, -2.0, 3.0], [-0.5, 4.0, 7.0]])
    assert np.array_equal(mirror(points), [[-1.5, -2.0, 3.0], [0.5, 4.0, 7.0]])
    assert np.array_equal(points, [[1.5, -2.0, 3.0], [-0.5, 4.0, 7.0]])  # pure: the input is unchanged


def test_steepness_scales_the_lateral_distance_only():
    points = np.array([[3.0, 4.0, 6.0], [-1.0, 0.0, 2.0]])
    scaled = scale_lateral(points, 1.3)
    assert np.allclose(np.linalg.norm(scaled[:, :2], axis=1), 1.3 * np.linalg.norm(points[:, :2], axis=1))
    assert np.array_equal(scaled[:, 2], points[:, 2])
    assert np.allclose(scaled[:, :2] / np.linalg.norm(scaled[:, :2], axis=1)[:, None],
                       points[:, :2] / np.linalg.norm(points[:, :2], axis=1)[:, None])  # the heading is kept


def test_bend_leaves_below_3_angstrom_alone_and_turns_from_14_angstrom_by_the_full_angle():
    assert bend_angle([0.0, 2.9, 3.0, 8.5, 14.0, 20.0], 120.0).tolist() == [0.0, 0.0, 0.0, 60.0, 120.0, 120.0]
    points = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 2.0], [1.0, 0.0, 8.5], [1.0, 0.0, 14.0], [1.0, 0.0, 16.0]])
    bent = bend(points, 90.0)
    assert np.array_equal(bent[bent[:, 2] <= 3.0][:, :2], np.tile([1.0, 0.0], (int((bent[:, 2] <= 3.0).sum()), 1)))
    for z, expected in ((8.5, [np.cos(np.pi / 4), np.sin(np.pi / 4)]), (14.0, [0.0, 1.0]), (16.0, [0.0, 1.0])):
        assert np.allclose(bent[bent[:, 2] == z][0, :2], expected)
    assert np.allclose(np.linalg.norm(bent[:, :2], axis=1), 1.0)  # a bend turns, it never leans
    bending = bent[(bent[:, 2] >= 3.0) & (bent[:, 2] <= 14.0), 2]
    assert bending[0] == 3.0 and bending[-1] == 14.0 and np.diff(bending).max() <= 0.1 + 1e-9  # divided where it bends


def test_the_bent_path_follows_the_bend_between_the_given_points():
    bent = bend(np.array([[2.0, 0.0, 0.0], [2.0, 0.0, 16.0]]), 120.0)
    inside = bent[(bent[:, 2] > 3.0) & (bent[:, 2] < 14.0)]
    assert len(inside) >= 100
    headings = np.degrees(np.arctan2(inside[:, 1], inside[:, 0]))
    assert np.allclose(headings, bend_angle(inside[:, 2], 120.0))


def test_the_order_is_steepness_bend_mirror_turn():
    points = builtin_trajectory()
    expected = turn(mirror(bend(scale_lateral(points, 1.2), 40.0)), 30.0)
    assert np.array_equal(transform_trajectory(points, 30.0, True, 40.0, 1.2), expected)


def test_the_identity_transforms_return_the_trajectory_itself():
    points = builtin_trajectory()
    assert transform_trajectory(points) is points


def test_a_default_tip_is_the_built_in_corridor_bit_for_bit():
    plain, built_in = SimulatedTip().corridor, Corridor.builtin()
    assert np.array_equal(plain.polyline, built_in.polyline)
    assert np.array_equal(plain.plane_normal, built_in.plane_normal) and plain.plane_offset == built_in.plane_offset


def test_a_bend_keeps_the_plane_rule_and_a_turn_and_mirror_move_it_rigidly():
    plain, bent = SimulatedTip().corridor, SimulatedTip(bend_degrees=100.0).corridor
    assert np.allclose(bent.plane_normal, plain.plane_normal) and np.isclose(bent.plane_offset, plain.plane_offset)
    turned = SimulatedTip(turn_degrees=90.0, mirror=True).corridor
    assert np.allclose(turned.plane_normal, turn(mirror(plain.plane_normal[None]), 90.0)[0])


def test_a_tip_records_its_transforms_and_they_make_it_a_different_tip():
    tip = SimulatedTip(strength=0.9, turn_degrees=45, mirror=True, bend_degrees=-30, steepness=1.1)
    assert tip.transforms == {"turn_degrees": 45.0, "mirror": True, "bend_degrees": -30.0, "steepness": 1.1}
    assert tip.transformed and not SimulatedTip().transformed
    assert tip != SimulatedTip(strength=0.9) and tip == SimulatedTip(None, 0.9, 45.0, True, -30.0, 1.1)
    assert "mirrored" in tip.describe() and "turned 45°" in tip.describe()
    assert SimulatedTip().describe() == "built-in corridor, tip strength 1"
    on_path = SimulatedTip(steepness=1.1, bend_degrees=-30).corridor.polyline[5:6]
    assert tip.bond_holds(turn(mirror(on_path), 45.0))[0]  # a point of the path, moved with it, is inside
    assert not SimulatedTip().bond_holds(turn(mirror(on_path), 45.0))[0]


@pytest.mark.parametrize("fields", [{"steepness": 0.0}, {"steepness": -1.0}, {"turn_degrees": float("nan")},
                                    {"bend_degrees": float("inf")}, {"strength": 0.0}])
def test_a_tip_refuses_transforms_that_are_no_transform(fields):
    with pytest.raises(ValueError):
        SimulatedTip(**fields)
