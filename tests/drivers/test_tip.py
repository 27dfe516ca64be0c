"""A simulated tip: a description that builds its corridor once, and the batched view over the runs' tips."""

import pickle

import numpy as np
import pytest

import drivers.simulated.tip as tip_module
from drivers.simulated.corridor import Corridor, builtin_trajectory, rotate_about_z
from drivers.simulated.tip import SimulatedTip, TipBatch


def lattice_positions(n, seed=0):
    """Positions a lift can reach, in Å: within 45 lateral steps and up to 16 Å."""
    rng = np.random.default_rng(seed)
    index = np.stack([rng.integers(-45, 46, n), rng.integers(-45, 46, n), rng.integers(0, 161, n)], axis=1)
    return (index * np.float32([0.3, 0.3, 0.1])).astype(float)


def test_a_tip_builds_its_corridor_once_however_it_is_used(monkeypatch):
    built = []

    def counting(*args, **kwargs):
        built.append(args)
        return Corridor(*args, **kwargs)

    monkeypatch.setattr(tip_module, "Corridor", counting)
    tip = SimulatedTip(strength=1.2)
    batch = TipBatch.of(tip, 40)
    for seed in range(3):
        batch.bond_holds(lattice_positions(40, seed))
    batch.select([3, 1]).bond_holds(lattice_positions(2))
    copy = pickle.loads(pickle.dumps(tip))  # as a shard task takes it to a worker process
    copy.bond_holds(lattice_positions(5))
    assert len(built) == 1
    assert copy.corridor.r_low == tip.corridor.r_low


def test_a_tip_is_the_corridor_of_its_trajectory_and_strength():
    positions = lattice_positions(3000)
    assert np.array_equal(SimulatedTip().bond_holds(positions), Corridor.builtin().bond_holds(positions))
    turned = rotate_about_z(builtin_trajectory(), 40.0)
    assert np.array_equal(SimulatedTip(turned, 0.8).bond_holds(positions), Corridor(turned, 0.8).bond_holds(positions))


def test_the_batched_view_agrees_with_each_runs_corridor_run_by_run():
    tips = [SimulatedTip(), SimulatedTip(strength=0.8), SimulatedTip(rotate_about_z(builtin_trajectory(), 90.0), 1.3)]
    rng = np.random.default_rng(1)
    chosen = [tips[i] for i in rng.integers(0, 3, 60)]
    batch = TipBatch(chosen)
    positions = lattice_positions(60, seed=2)
    holds = batch.bond_holds(positions)
    alone = [bool(tip.corridor.bond_holds(position[None])[0]) for tip, position in zip(chosen, positions)]
    assert holds.tolist() == alone
    assert 0 < holds.sum() < 60  # the positions test both answers


def test_asking_some_runs_or_selecting_them_gives_their_answers_unchanged():
    tips = [SimulatedTip(strength=s) for s in (0.7, 1.0, 1.4, 1.0, 2.0)]
    batch = TipBatch(tips)
    positions = lattice_positions(5, seed=3)
    every = batch.bond_holds(positions)
    rows = np.array([4, 0, 2])
    assert batch.bond_holds(positions[rows], rows).tolist() == every[rows].tolist()
    kept = batch.select(rows)
    assert len(kept) == 3 and kept.tips == (tips[4], tips[0], tips[2])
    assert kept.bond_holds(positions[rows]).tolist() == every[rows].tolist()


def test_a_runs_answer_does_not_depend_on_the_runs_asked_with_it():
    tip = SimulatedTip()
    positions = lattice_positions(500, seed=4)
    together = TipBatch.of(tip, 500).bond_holds(positions)
    rng = np.random.default_rng(5)
    for _ in range(50):
        rows = np.sort(rng.choice(500, size=int(rng.integers(1, 40)), replace=False))
        assert np.array_equal(TipBatch.of(tip, 500).bond_holds(positions[rows], rows), together[rows])


def test_positions_and_runs_must_match():
    with pytest.raises(ValueError, match="3 positions for 2 runs"):
        TipBatch.of(SimulatedTip(), 2).bond_holds(np.zeros((3, 3)))


def test_a_description_is_data_equal_by_trajectory_and_strength_and_cannot_change():
    turned = rotate_about_z(builtin_trajectory(), 20.0)
    assert SimulatedTip() == SimulatedTip() and hash(SimulatedTip()) == hash(SimulatedTip())
    assert SimulatedTip(turned, 1.1) == SimulatedTip(turned.copy(), 1.1)
    assert SimulatedTip(turned, 1.1) != SimulatedTip(turned, 1.2)
    assert SimulatedTip(turned) != SimulatedTip()
    tip = SimulatedTip(turned)
    turned[3] += 1.0  # the caller's array, changed afterwards, is not the tip's
    assert not np.array_equal(tip.trajectory, turned)
    for copy in (tip, pickle.loads(pickle.dumps(tip))):
        with pytest.raises(ValueError):
            copy.trajectory[0, 0] = 5.0
    assert pickle.loads(pickle.dumps(tip)) == tip


def test_a_tip_says_what_it_is():
    assert SimulatedTip().describe() == "built-in corridor, tip strength 1"
    assert SimulatedTip(builtin_trajectory(), 0.8).describe() == "corridor of the given trajectory, tip strength 0.8"


def test_a_tip_is_loaded_from_a_trajectory_file_or_is_the_builtin_one(tmp_path):
    assert SimulatedTip.load(None, 1.5) == SimulatedTip(strength=1.5)
    path = tmp_path / "t.txt"
    path.write_text("1 1 1\n-1 -1 3\n-6 -6 10\n-10 -10 16\n")
    loaded = SimulatedTip.load(path, 0.9)
    assert np.array_equal(loaded.trajectory[0], [0.0, 0.0, 0.0])  # shifted to start at the bonding origin
    assert loaded.strength == 0.9 and not loaded.builtin


def test_a_tip_of_no_strength_is_refused():
    with pytest.raises(ValueError, match="tip strength must be positive"):
        SimulatedTip(strength=0.0)
