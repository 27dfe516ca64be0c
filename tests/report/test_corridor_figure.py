"""report/corridor.py: the views of a simulated tip's corridor show where its bond holds."""

import numpy as np

from drivers.simulated.corridor import builtin_trajectory, rotate_about_z
from drivers.simulated.tip import SimulatedTip
from nanofab_cli.report import corridor


def test_the_cut_follows_the_built_in_path_and_shows_the_corridor_around_it():
    sections = corridor.corridor_sections(SimulatedTip())
    s = 2**-0.5
    above = sections.z_angstrom > 2.0
    assert np.allclose(sections.heading_xy[above], [-s, -s], atol=1e-9)  # the built-in path lies in x = y, x < 0
    for z_level in (4.0, 8.0, 12.0):
        k = int(round(z_level / corridor.CUT_STEP_ANGSTROM))
        on_path = np.interp(z_level, sections.path[:, 2], sections.path_d_angstrom)
        j = int(np.argmin(np.abs(sections.d_angstrom - on_path)))
        assert sections.along_path[k, j]  # on the reference path the bond holds
        assert not sections.along_path[k, 0]  # 4 Å on the other side of the axis it does not
    assert sections.along_path[0, np.argmin(np.abs(sections.d_angstrom))]  # at the origin it holds


def test_a_turned_tip_has_the_same_cut_along_its_path_and_a_turned_footprint():
    plain = corridor.corridor_sections(SimulatedTip())
    turned = corridor.corridor_sections(SimulatedTip(trajectory=rotate_about_z(builtin_trajectory(), 90.0)))
    assert plain.along_path.shape == turned.along_path.shape
    assert np.mean(plain.along_path == turned.along_path) > 0.995  # the cut unrolls the turn
    s = 2**-0.5
    assert np.allclose(turned.heading_xy[turned.z_angstrom > 2.0], [s, -s], atol=1e-9)  # (-1, -1) turned by 90°


def test_the_slices_hold_on_the_path_and_not_across_the_axis_from_it():
    sections = corridor.corridor_sections(SimulatedTip())
    x, y = sections.x_angstrom, sections.y_angstrom

    def holds_at(height, px, py):
        k = corridor.SLICE_HEIGHTS_ANGSTROM.index(height)
        return bool(sections.slices[k, np.argmin(np.abs(y - py)), np.argmin(np.abs(x - px))])

    for height in (5.0, 8.0, 11.0):
        d = np.interp(height, sections.path[:, 2], sections.path_d_angstrom) * 2**-0.5
        assert holds_at(height, -d, -d)  # the path's own point at that height
        assert not holds_at(height, 3.0, 3.0)  # across the axis from the path
    assert holds_at(1.0, 0.0, 0.0)


def test_the_tip_of_a_results_file(tmp_path):
    tip, what, note = corridor.tip_of_results({"trajectory": None, "tip_strength": 1.5, "turn_degrees": 30.0,
                                               "mirror": True})
    assert note is None and tip == SimulatedTip(strength=1.5, turn_degrees=30.0, mirror=True)
    population = {"tips": [{"run": 1, "strength": 0.9, "turn_degrees": 10.0, "mirror": False, "bend_degrees": 0.0,
                            "steepness": 1.0, "redraws": 0},
                           {"run": 0, "strength": 1.1, "turn_degrees": 200.0, "mirror": True, "bend_degrees": 45.0,
                            "steepness": 1.2, "redraws": 1}]}
    tip, what, note = corridor.tip_of_results({"trajectory": None, "tips": "population"}, population)
    assert tip == SimulatedTip(strength=1.1, turn_degrees=200.0, mirror=True, bend_degrees=45.0, steepness=1.2)
    assert "run 0" in what
    tip, what, note = corridor.tip_of_results({"trajectory": str(tmp_path / "gone.txt"), "tip_strength": 1.0})
    assert tip is None and "could not be made again" in note and "gone.txt" in note


def test_the_cut_of_a_bent_tip_turns_with_its_heading_and_keeps_the_path_inside():
    sections = corridor.corridor_sections(SimulatedTip(bend_degrees=90.0))
    z, u = sections.z_angstrom, sections.heading_xy
    low, high = np.argmin(np.abs(z - 4.0)), np.argmin(np.abs(z - 13.0))
    turned = np.degrees(np.arccos(np.clip(u[low] @ u[high], -1.0, 1.0)))
    assert 55.0 < turned < 90.0  # about 90° * 9/11 between the two heights
    for z_level in (6.0, 10.0, 13.0):
        k = int(np.argmin(np.abs(z - z_level)))
        on_path = np.interp(z_level, sections.path[:, 2], sections.path_d_angstrom)
        assert sections.along_path[k, np.argmin(np.abs(sections.d_angstrom - on_path))]
