"""A population of tips: each run's tip of its own stream, within the ranges, and unsolvable tips drawn again."""

import numpy as np
import pytest

from drivers.simulated import population
from drivers.simulated.population import (DrawnTip, TipRanges, TipRangesError, UnsolvableRangesError, draw_tip,
                                          load_ranges, run_stream)
from drivers.simulated.solvability import is_solvable
from drivers.simulated.tip import SimulatedTip


def test_a_runs_tip_is_of_the_seed_and_its_number_only():
    ranges = TipRanges()
    first = draw_tip(ranges, 7, 3)
    assert draw_tip(ranges, 7, 3) == first  # drawn again, alone, after other runs or not: the same tip
    assert draw_tip(ranges, 7, 4).tip != first.tip and draw_tip(ranges, 8, 3).tip != first.tip


def test_drawn_tips_lie_within_the_default_ranges_and_are_solvable():
    drawn = [draw_tip(TipRanges(), 0, run) for run in range(12)]
    for d in drawn:
        t = d.tip
        assert 0 <= t.turn_degrees <= 360 and -120 <= t.bend_degrees <= 120
        assert 0.7 <= t.steepness <= 1.3 and 0.8 <= t.strength <= 1.2 and t.builtin
        assert is_solvable(t.bond_holds)
    assert len({d.tip.mirror for d in drawn}) == 2  # both mirrored and not among 12


def test_a_range_of_one_value_gives_that_value():
    ranges = TipRanges(turn_degrees=(30.0, 30.0), mirror_probability=1.0, bend_degrees=(0.0, 0.0),
                       steepness=(1.1, 1.1), strength=(1.0, 1.0))
    assert draw_tip(ranges, 0, 0) == DrawnTip(SimulatedTip(strength=1.0, turn_degrees=30.0, mirror=True,
                                                           steepness=1.1), 0)


def test_an_unsolvable_tip_is_drawn_again_from_the_same_stream_and_counted():
    # Below a strength of about 0.3 no lattice path gets through the corridor's narrow lower band.
    ranges = TipRanges(strength=(0.1, 0.4))
    drawn = [draw_tip(ranges, 1, run) for run in range(8)]
    assert any(d.redraws > 0 for d in drawn)
    for run, d in enumerate(drawn):
        rng = run_stream(1, run)
        values = [rng.random(5) for _ in range(d.redraws + 1)]
        refused = [SimulatedTip(strength=0.1 + (0.4 - 0.1) * v[4], turn_degrees=360 * v[0], mirror=bool(v[1] < 0.5),
                                bend_degrees=-120 + 240 * v[2], steepness=0.7 + (1.3 - 0.7) * v[3]) for v in values]
        assert refused[-1] == d.tip and is_solvable(d.tip.bond_holds)
        assert not any(is_solvable(tip.bond_holds) for tip in refused[:-1])


def test_ranges_with_no_solvable_tip_are_refused_after_the_last_draw(monkeypatch):
    monkeypatch.setattr(population, "MAX_DRAWS", 5)
    with pytest.raises(UnsolvableRangesError, match="run 2: no tip .* in 5 draws"):
        draw_tip(TipRanges(strength=(0.01, 0.05)), 0, 2)


def test_a_ranges_file_sets_the_fields_it_names_and_keeps_the_others(tmp_path):
    path = tmp_path / "ranges.yaml"
    path.write_text("bend_degrees: [80, 100]\nmirror_probability: 0\nstrength: [1e0, 1.5]\n")
    ranges = load_ranges(path)
    assert ranges == TipRanges(bend_degrees=(80.0, 100.0), mirror_probability=0.0, strength=(1.0, 1.5))
    assert ranges.as_dict()["steepness"] == [0.7, 1.3]
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert load_ranges(empty) == TipRanges()


@pytest.mark.parametrize("text, fragment", [
    ("turn: [0, 90]\n", "turn: unknown field"),
    ("bend_degrees: 90\n", "bend_degrees: must be a pair"),
    ("bend_degrees: [90, 10]\n", "bend_degrees: low 90 is above high 10"),
    ("steepness: [0, 2]\n", "steepness: must lie above 0"),
    ("strength: [1, .nan]\n", "strength: must be a pair [low, high] of finite numbers"),
    ("turn_degrees: [0, 10000]\n", "turn_degrees: must lie within ±720"),
    ("mirror_probability: 1.5\n", "mirror_probability: must be a number from 0 to 1"),
    ("mirror_probability: yes\n", "mirror_probability: must be a number"),
    ("- 1\n- 2\n", "must be a mapping"),
    ("a: [\n", "not YAML"),
    ("x: !!python/object:os.system {}\n", "not YAML"),
])
def test_a_bad_ranges_file_is_one_message_naming_the_file_and_field(tmp_path, text, fragment):
    path = tmp_path / "ranges.yaml"
    path.write_text(text)
    with pytest.raises(TipRangesError) as error:
        load_ranges(path)
    message = str(error.value)
    assert message.startswith(f"{path}: ") and fragment in message and "\n" not in message


def test_a_missing_or_special_ranges_file_is_refused(tmp_path):
    with pytest.raises(TipRangesError, match="no such tip ranges file"):
        load_ranges(tmp_path / "none.yaml")
    with pytest.raises(TipRangesError, match="not a regular file"):
        load_ranges(tmp_path)
    (tmp_path / "binary.yaml").write_bytes(b"\xff\xfe")
    with pytest.raises(TipRangesError, match="not UTF-8"):
        load_ranges(tmp_path / "binary.yaml")


def test_a_population_may_transform_a_recorded_trajectory():
    trajectory = np.array([[0.0, 0.0, 0.0], [-1.0, -1.0, 2.0], [-4.0, -4.0, 8.0], [-8.0, -8.0, 16.0]])
    drawn = draw_tip(TipRanges(bend_degrees=(0.0, 0.0)), 0, 0, trajectory)
    assert not drawn.tip.builtin and np.array_equal(drawn.tip.trajectory, trajectory)
