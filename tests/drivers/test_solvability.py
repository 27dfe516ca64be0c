"""The breadth-first search over the action lattice: which tips can be lifted at all."""

import numpy as np

from drivers.simulated.solvability import is_solvable, reachable_layers
from drivers.simulated.tip import SimulatedTip
from drivers.task import SUCCESS_Z_INDEX, to_angstrom


def test_the_built_in_corridor_is_solvable_and_its_top_layer_is_inside_it():
    tip = SimulatedTip()
    layers = reachable_layers(tip.bond_holds)
    assert is_solvable(tip.bond_holds) and len(layers) == SUCCESS_Z_INDEX + 1
    top = layers[-1]
    assert len(top) and (top[:, 2] == SUCCESS_Z_INDEX).all()
    assert tip.bond_holds(to_angstrom(top).astype(float)).all()


def test_every_reached_position_comes_from_one_reached_below_by_an_action():
    layers = reachable_layers(SimulatedTip(bend_degrees=60.0).bond_holds)
    for below, above in zip(layers[:-1], layers[1:]):
        below_set = {tuple(p[:2]) for p in below}
        for i, j, _ in above:
            assert any((i - dx, j - dy) in below_set for dx, dy in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)))


def test_a_tip_too_weak_for_any_lattice_path_is_unsolvable():
    tip = SimulatedTip(strength=0.05)
    layers = reachable_layers(tip.bond_holds)
    assert not is_solvable(tip.bond_holds)
    assert len(layers[-1]) == 0 and len(layers) < SUCCESS_Z_INDEX + 1  # the search stops at the first empty layer


def test_a_corridor_that_leaves_the_lattice_reach_is_unsolvable():
    # Steepness 5: the path leans 5 * 3.3 Å sideways by z = 3 Å, while 30 climbs of 0.1 Å reach 9 Å at most.
    assert not is_solvable(SimulatedTip(steepness=5.0).bond_holds)


def test_the_search_agrees_with_a_walk_along_a_found_path():
    # Walk down from a reached top position through reached layers: every step is an action, every position holds.
    tip = SimulatedTip(turn_degrees=30.0, mirror=True)
    layers = reachable_layers(tip.bond_holds)
    path = [layers[-1][0]]
    for below in reversed(layers[:-1]):
        step = path[-1] - below
        ok = below[(step[:, 2] == 1) & (np.abs(step[:, 0]) + np.abs(step[:, 1]) <= 1)]
        path.append(ok[0])
    assert (path[-1] == 0).all()
    assert tip.bond_holds(to_angstrom(np.array(path[:-1])).astype(float)).all()
