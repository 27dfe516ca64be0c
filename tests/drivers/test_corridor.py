import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.simulated.corridor import (
    Corridor,
    TrajectoryError,
    builtin_trajectory,
    load_trajectory,
    rotate_about_z,
    simplify_polyline,
)

DIAGONAL = np.array([-1.0, -1.0, 0.0]) / np.sqrt(2.0)


def on_builtin(z: float, lateral_offset: float = 0.0) -> np.ndarray:
    """A point at height z on the built-in trajectory, moved sideways (perpendicular to its plane)."""
    knots = builtin_trajectory()
    d = np.interp(z, knots[:, 2], -knots[:, 0] * np.sqrt(2.0))
    perpendicular = np.array([1.0, -1.0, 0.0]) / np.sqrt(2.0)
    return d * DIAGONAL + np.array([0, 0, z]) + lateral_offset * perpendicular


def test_straight_retraction_ruptures_near_2_1_angstrom():
    corridor = Corridor.builtin()
    z = np.round(np.arange(0.1, 4.0, 0.1), 1)
    holds = corridor.bond_holds(np.stack([0 * z, 0 * z, z], axis=1))
    first_rupture = z[~holds][0]
    assert first_rupture == pytest.approx(2.2)
    assert holds[z <= 2.1].all()


def test_lower_plane_passes_through_hand_computed_point():
    # In the (D, z) plane: A = (1.867, 3.474), B = (-3, 0); P, the foot of the origin on AB, is (-1.012, 1.419).
    corridor = Corridor.builtin()
    assert corridor.plane_offset == pytest.approx(1.743, abs=2e-3)
    assert corridor.plane_normal[2] == pytest.approx(1.419 / 1.743, abs=2e-3)


def test_bond_holds_on_the_trajectory_everywhere():
    corridor = Corridor.builtin()
    z = np.linspace(0.0, 16.0, 161)
    points = np.stack([on_builtin(v) for v in z])
    assert corridor.bond_holds(points).all()


def test_rupture_when_leaving_lower_hose():
    corridor = Corridor.builtin()
    # r between 3 and 5 Å: the hose radius is R_low = 0.75 Å.
    point_inside = on_builtin(3.0, 0.7)
    point_outside = on_builtin(3.0, 0.8)
    assert 3 < np.linalg.norm(point_inside) <= 5
    assert corridor.bond_holds(point_inside[None])[0]
    assert not corridor.bond_holds(point_outside[None])[0]


def test_hose_widens_between_the_bands_and_narrows_in_the_upper_band():
    corridor = Corridor.builtin()
    wide = on_builtin(7.0, 3.0)  # r ~ 11.5: radius 0.75 + 6.5
    assert 5 < np.linalg.norm(on_builtin(7.0)) <= 13.5
    assert corridor.bond_holds(wide[None])[0]
    upper = on_builtin(10.0)
    assert 13.5 < np.linalg.norm(upper) <= 15.5
    assert corridor.bond_holds(on_builtin(10.0, 1.7)[None])[0]
    assert not corridor.bond_holds(on_builtin(10.0, 1.8)[None])[0]


def test_tip_strength_scales_both_hose_radii():
    strong, weak = Corridor.builtin(1.2), Corridor.builtin(0.8)
    assert strong.bond_holds(on_builtin(10.0, 2.0)[None])[0]  # 2.0 < 1.75 * 1.2
    assert not Corridor.builtin().bond_holds(on_builtin(10.0, 2.0)[None])[0]
    assert not weak.bond_holds(on_builtin(3.0, 0.65)[None])[0]  # 0.65 > 0.75 * 0.8


def test_batch_shape_is_kept():
    corridor = Corridor.builtin()
    points = np.zeros((4, 5, 3))
    assert corridor.bond_holds(points).shape == (4, 5)


def test_dense_recorded_trajectory_gives_the_same_corridor(tmp_path):
    knots = builtin_trajectory()
    t = np.linspace(0, 1, 20001)
    segment = np.linspace(0, len(knots) - 1, len(t))
    dense = np.stack([np.interp(segment, np.arange(len(knots)), knots[:, k]) for k in range(3)], axis=1)
    shifted = dense + np.array([5.0, -2.0, 100.0])  # recorded in absolute coordinates
    path = tmp_path / "recorded.txt"
    np.savetxt(path, shifted)
    recorded = Corridor(load_trajectory(path))
    assert len(recorded.polyline) < 100  # simplified, not 20,001 segments
    rng = np.random.default_rng(0)
    points = rng.uniform([-12, -12, 0], [4, 4, 15], size=(20000, 3))
    agree = recorded.bond_holds(points) == Corridor.builtin().bond_holds(points)
    assert agree.mean() > 0.999


def test_simplify_keeps_corners():
    square = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [2, 2, 0]], dtype=float)
    assert simplify_polyline(square).tolist() == [[0, 0, 0], [2, 0, 0], [2, 2, 0]]


def test_rotation_turns_the_corridor():
    turned = Corridor(rotate_about_z(builtin_trajectory(), 90.0))
    point = on_builtin(8.0)
    rotated_point = rotate_about_z(point[None], 90.0)
    assert turned.bond_holds(rotated_point)[0]


@pytest.mark.parametrize(
    "content, problem",
    [
        ("", "at least two points"),
        ("0 0 0\n", "at least two points"),
        ("0 0 0\n1 2\n", "line 2: expected 3 columns"),
        ("0 0 0\n1 x 2\n", "line 2: not a number"),
        ("0 0 0\n0 0 1\n", "never gets 3 Å away"),
    ],
)
def test_bad_trajectory_files_are_named(tmp_path, content, problem):
    path = tmp_path / "t.txt"
    path.write_text(content)
    with pytest.raises(TrajectoryError, match=problem):
        load_trajectory(path)


def test_missing_trajectory_file(tmp_path):
    with pytest.raises(TrajectoryError, match="no such trajectory file"):
        load_trajectory(tmp_path / "nope.txt")


@pytest.mark.parametrize(
    "content, problem",
    [
        ("0 0 0\n1e308 0 3\n", "line 2: a coordinate beyond"),
        ("0 0 0\n-1e308 -1e308 1e308\n", "line 2: a coordinate beyond"),
        ("0 0 0\nnan 0 3\n", "line 2: not a finite number"),
        ("0 0 0\n1 1 inf\n", "line 2: not a finite number"),
        ("0 0 0\n1 1 1e400\n", "line 2: not a finite number"),
        ("0 0 0\n-2 -2 2\n-300 -300 16\n", "point 3 is"),
        ("1e6 1e6 0\n999998 999998 5\n", None),  # absolute piezo coordinates are fine
    ],
)
def test_points_are_finite_and_within_a_lift(tmp_path, content, problem):
    path = tmp_path / "t.txt"
    path.write_text(content)
    if problem is None:
        assert load_trajectory(path).shape == (2, 3)
        return
    with pytest.raises(TrajectoryError, match=problem):
        load_trajectory(path)


def test_only_a_regular_text_file_of_bounded_size_is_read(tmp_path, monkeypatch):
    import os

    from drivers.simulated import corridor

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)  # opening it for reading would wait for a writer
    for path in (fifo, "/dev/zero", tmp_path):
        with pytest.raises(TrajectoryError, match="not a regular file"):
            load_trajectory(path)
    binary = tmp_path / "binary.txt"
    binary.write_bytes(b"0 0 0\n\xff\xfe 1 2\n")
    with pytest.raises(TrajectoryError, match="not UTF-8"):
        load_trajectory(binary)
    monkeypatch.setattr(corridor, "MAX_TRAJECTORY_BYTES", 10)
    large = tmp_path / "large.txt"
    large.write_text("0 0 0\n-3 -3 3\n")
    with pytest.raises(TrajectoryError, match="more than a trajectory file may be"):
        load_trajectory(large)


LINES = st.one_of(
    st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                       st.integers(-(10**400), 10**400), st.sampled_from(["x", "1e", "--1", "0x10", "1_0", ""])),
             min_size=0, max_size=4).map(lambda fields: " ".join(str(f) for f in fields)),
    st.sampled_from(["# comment", "", "   ", "\t", "0 0 0 # start", "\x00\x01", "é ü"]),
    st.tuples(*[st.floats(-20, 20)] * 3).map(lambda p: "%r %r %r" % p),
    st.tuples(*[st.floats(allow_nan=False, allow_infinity=False)] * 3).map(lambda p: "%r %r %r" % p),
)


@settings(max_examples=200, deadline=None, database=None)
@given(lines=st.lists(LINES, max_size=8), start=st.booleans())
def test_a_damaged_trajectory_file_is_a_trajectory_error_or_a_corridor(tmp_path_factory, lines, start):
    import warnings

    path = tmp_path_factory.mktemp("damaged") / "t.txt"
    path.write_text("\n".join((["0 0 0", "-2 -2 2.5", "-8 -8 10"] if start else []) + lines))
    with warnings.catch_warnings(), np.errstate(over="raise", invalid="raise", divide="raise"):
        warnings.simplefilter("error")  # numpy's overflow and invalid-value warnings count as failures
        try:
            corridor = Corridor(load_trajectory(path))
        except TrajectoryError as exc:
            assert str(path) in str(exc) or "trajectory" in str(exc)
            return
        corridor.bond_holds(np.array([[0.0, 0.0, 0.5], [-2.0, -2.0, 3.0], [5.0, 5.0, 20.0]]))


def test_a_positions_answer_does_not_depend_on_the_positions_asked_with_it():
    rng = np.random.default_rng(3)
    corridor = Corridor.builtin()
    positions = rng.normal(scale=2.0, size=(400, 3))  # most within 3 Å: the lower plane decides
    together = corridor.bond_holds(positions)
    alone = np.array([corridor.bond_holds(p[None])[0] for p in positions])
    assert np.array_equal(together, alone)
    near = np.linalg.norm(positions, axis=1) <= 3.0
    side = positions[near] @ corridor.plane_normal - corridor.plane_offset
    assert 0 < (side <= 0).sum() < near.sum()  # both sides of the plane are asked
