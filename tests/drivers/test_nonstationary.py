"""Tips that change between episodes and drift during them: the model, run by run, behind TipBatch."""

import math

import numpy as np
import pytest

from drivers.simulated.junction import SimulatedJunction
from drivers.simulated.nonstationary import Drift, Nonstationarity, RunHistory, TipChanges
from drivers.simulated.solvability import is_solvable
from drivers.simulated.tip import SimulatedTip, TipBatch

TIP = SimulatedTip(mirror=True, bend_degrees=40.0, steepness=1.1, strength=1.05, turn_degrees=10.0)


def episodes(history: RunHistory, count: int) -> list[tuple[SimulatedTip, float]]:
    seen = []
    for _ in range(count):
        history.start_episode()
        seen.append((history.tip, history.heading))
    return seen


def test_a_neighbour_is_the_same_tip_turned_by_at_most_30_degrees_and_scaled_in_strength_and_liftable():
    rng = np.random.default_rng(3)
    for _ in range(20):
        neighbour, refused = TipChanges(1.0).neighbour(TIP, rng)
        assert refused == 0 or refused < 200
        assert abs(neighbour.turn_degrees - TIP.turn_degrees) <= 30.0
        assert 0.85 <= neighbour.strength / TIP.strength <= 1.15
        assert (neighbour.mirror, neighbour.bend_degrees, neighbour.steepness) == (True, 40.0, 1.1)
        assert is_solvable(neighbour.bond_holds)


def test_the_apex_never_changes_before_the_first_episode_and_at_probability_1_before_every_other():
    history = RunHistory(TIP, Nonstationarity(TipChanges(1.0), seed=2), run=0)
    seen = episodes(history, 4)
    assert seen[0][0] is TIP
    assert [change["episode"] for change in history.changes] == [2, 3, 4]
    assert len({id(tip) for tip, _ in seen}) == 4
    assert history.changes[-1]["turn_degrees"] == round(seen[-1][0].turn_degrees, 6)


def test_a_change_happens_about_as_often_as_its_probability_says():
    changes = 0
    for run in range(40):
        history = RunHistory(SimulatedTip(), Nonstationarity(TipChanges(0.1), seed=5), run)
        episodes(history, 26)  # 25 chances each
        changes += len(history.changes)
    assert 60 <= changes <= 140  # 100 expected of 1000 chances (binomial: 3 sigma is about 28)


def test_a_neighbour_that_cannot_be_lifted_is_drawn_again_and_without_one_the_apex_keeps_its_shape():
    weak = SimulatedTip(strength=0.05)
    assert not is_solvable(weak.bond_holds)
    neighbour, refused = TipChanges(1.0, strength_factor=(1.0, 1.0)).neighbour(weak, np.random.default_rng(0))
    assert neighbour is weak and refused == 200


def test_a_runs_history_is_of_the_seed_and_its_number_only():
    model = Nonstationarity(TipChanges(0.5), Drift(0.01), seed=11)
    alone = TipBatch.changing([TIP], [3], model)
    among = TipBatch.changing([SimulatedTip(), TIP, SimulatedTip()], [1, 3, 5], model)
    for _ in range(8):
        alone.start_episode()
        among.start_episode()
        assert alone.tips[0] == among.tips[1]
        assert alone.histories[0].heading == among.histories[1].heading
    other_seed = RunHistory(TIP, Nonstationarity(TipChanges(0.5), Drift(0.01), seed=12), 3)
    episodes(other_seed, 8)
    assert other_seed.changes != alone.histories[0].changes or other_seed.heading != alone.histories[0].heading


def test_drift_moves_the_true_tip_along_the_episodes_heading_by_v_per_step():
    drift = Drift(0.01)
    commanded = np.array([[0.3, -0.6, 1.4], [0.0, 0.0, 0.0]])
    offset = drift.offset(commanded, np.array([math.pi / 2, 1.0]))
    np.testing.assert_allclose(offset[0], [0.0, 0.14, 0.0], atol=1e-12)  # 14 steps up: 0.14 Å along +y
    np.testing.assert_allclose(offset[1], 0.0)  # at the bonding point the tip is where it was sent


def test_a_drifting_batch_asks_the_tip_at_the_true_position_and_a_still_one_at_the_commanded():
    model = Nonstationarity(drift=Drift(0.02), seed=1)
    batch = TipBatch.changing([SimulatedTip()], [0], model)
    batch.start_episode()
    heading = batch.histories[0].heading
    # Points across the corridor's edge at z = 8 Å: drift of 80 * 0.02 = 1.6 Å changes some answers.
    xs = np.linspace(-10, 2, 121)
    commanded = np.stack([xs, xs, np.full_like(xs, 8.0)], axis=1)
    truly = commanded + 1.6 * np.array([math.cos(heading), math.sin(heading), 0.0])
    tip = SimulatedTip()
    expected = tip.bond_holds(truly)
    assert (expected != tip.bond_holds(commanded)).any()
    np.testing.assert_array_equal(batch.bond_holds(commanded, [0] * len(xs)), expected)
    np.testing.assert_array_equal(TipBatch.of(tip, 1).bond_holds(commanded[:1]), tip.bond_holds(commanded[:1]))


def test_the_drifts_heading_wanders_between_episodes():
    history = RunHistory(SimulatedTip(), Nonstationarity(drift=Drift(0.01, wander_degrees=30.0), seed=4), 0)
    headings = [heading for _, heading in episodes(history, 200)]
    turns = np.angle(np.exp(1j * np.diff(headings)))
    assert 20 < math.degrees(np.std(turns)) < 40
    assert (np.abs(turns) > 0).all()


def test_a_model_that_changes_nothing_gives_the_stationary_batch():
    for model in (Nonstationarity(), Nonstationarity(TipChanges(0.0), Drift(0.0), seed=3)):
        batch = TipBatch.changing([TIP, TIP], [0, 1], model)
        assert batch.histories is None
        batch.start_episode()
        assert batch.tips == (TIP, TIP)


def test_a_selected_batch_keeps_each_runs_history():
    batch = TipBatch.changing([SimulatedTip()] * 3, [0, 1, 2], Nonstationarity(TipChanges(1.0), seed=9))
    batch.start_episode()
    batch.start_episode()
    kept = batch.select([2, 0])
    assert kept.histories == [batch.histories[2], batch.histories[0]]
    assert kept.tips == (batch.tips[2], batch.tips[0])
    kept.start_episode([1])
    assert [len(h.changes) for h in batch.histories] == [2, 1, 1]


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_a_probability_of_change_outside_0_to_1_is_refused(bad):
    with pytest.raises(ValueError, match="probability"):
        TipChanges(bad)


@pytest.mark.parametrize("bad", [-0.01, 0.2, float("inf")])
def test_a_drift_out_of_its_bounds_is_refused(bad):
    with pytest.raises(ValueError, match="drift"):
        Drift(bad)


def test_the_simulated_junction_changes_its_tip_as_the_tip_leaves_the_origin_and_says_so_once():
    junction = SimulatedJunction(SimulatedTip(), nonstationarity=Nonstationarity(TipChanges(1.0), seed=0))
    for _ in range(3):  # three episodes: out along the corridor's start, back to the bonding point
        junction.tip_moved((0.0, 0.0, 0.1))
        junction.tip_moved((0.0, 0.0, 0.2))
        junction.tip_moved((0.0, 0.0, 0.0))
    changes = junction.tip_changes()
    assert [change["episode"] for change in changes] == [2, 3]
    assert junction.tip_changes() == []
    assert junction.tips.tips[0] != SimulatedTip()
