"""Tip classes: membership by the thresholds, families that depart in their class's factor alone, seeded draws."""

import pytest

from drivers.simulated import tip_classes
from drivers.simulated.population import DrawnTip, TipRanges
from drivers.simulated.tip import SimulatedTip
from drivers.simulated.tip_classes import CLASS_NAMES, PLAIN, classes_of, draw_family, factors_of, family


@pytest.mark.parametrize("tip, expected", [
    (SimulatedTip(), (PLAIN,)),
    (SimulatedTip(turn_degrees=14.9, bend_degrees=-29.9, steepness=1.149, strength=0.901), (PLAIN,)),
    (SimulatedTip(turn_degrees=15.0), ("turned",)),
    (SimulatedTip(turn_degrees=-15.0), ("turned",)),
    (SimulatedTip(turn_degrees=350.0), (PLAIN,)),  # 10° from 0 the other way round
    (SimulatedTip(turn_degrees=370.0), (PLAIN,)),
    (SimulatedTip(turn_degrees=180.0), ("turned",)),
    (SimulatedTip(mirror=True), ("mirrored",)),
    (SimulatedTip(bend_degrees=30.0), ("bent",)),
    (SimulatedTip(bend_degrees=-90.0), ("bent",)),
    (SimulatedTip(steepness=1.15), ("steep",)),
    (SimulatedTip(steepness=0.85), ("shallow",)),
    (SimulatedTip(strength=0.9), ("weak",)),
    (SimulatedTip(strength=1.1), ("strong",)),
    (SimulatedTip(strength=0.85, turn_degrees=200.0, mirror=True, bend_degrees=-40.0, steepness=1.2),
     ("turned", "mirrored", "bent", "steep", "weak")),
])
def test_a_tip_belongs_to_every_class_whose_factor_departs_by_the_threshold(tip, expected):
    assert classes_of(tip) == expected


def test_a_record_is_classed_as_the_tip_it_records():
    record = {"run": 4, "turn_degrees": 90.0, "mirror": False, "bend_degrees": 0.0, "steepness": 1.0,
              "strength": 1.15, "redraws": 2}
    assert classes_of(record) == classes_of(SimulatedTip(strength=1.15, turn_degrees=90.0)) == ("turned", "strong")
    # A results file's settings name the single tip's strength tip_strength; missing factors are the built-in's.
    assert classes_of({"tip_strength": 0.8, "mirror": True}) == ("mirrored", "weak")
    assert factors_of({}) == tip_classes.IDENTITY


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_a_familys_draws_are_in_its_class_and_no_other(name):
    ranges = family(name)
    bends = []
    for run in range(len(ranges)):  # bent: run 0 bends anticlockwise, run 1 clockwise
        drawn = draw_family(name, 2027, run)
        bends.append(drawn.tip.bend_degrees)
        assert classes_of(drawn.tip) == (name,)
        band = ranges[run % len(ranges)]
        t = drawn.tip
        # Every factor within the sub-range the run draws from (the others at the built-in tip's).
        assert band.turn_degrees[0] <= t.turn_degrees <= band.turn_degrees[1]
        assert band.bend_degrees[0] <= t.bend_degrees <= band.bend_degrees[1]
        assert band.steepness[0] <= t.steepness <= band.steepness[1]
        assert band.strength[0] <= t.strength <= band.strength[1]
        assert t.mirror == (band.mirror_probability == 1.0) and t.builtin
    if name == "bent":
        assert bends[0] > 0 > bends[1]


def test_the_families_reach_from_the_threshold_to_the_populations_edge():
    assert family("turned") == (TipRanges((15.0, 345.0), 0.0, (0.0, 0.0), (1.0, 1.0), (1.0, 1.0)),)
    assert [r.bend_degrees for r in family("bent")] == [(30.0, 120.0), (-120.0, -30.0)]
    assert family("steep")[0].steepness == (1.15, 1.3) and family("shallow")[0].steepness == (0.7, 0.85)
    assert family("weak")[0].strength == (0.8, 0.9) and family("strong")[0].strength == (1.1, 1.2)
    assert family("mirrored")[0].mirror_probability == 1.0
    assert family(PLAIN) == (TipRanges((0.0, 0.0), 0.0, (0.0, 0.0), (1.0, 1.0), (1.0, 1.0)),)
    # Narrower population ranges narrow the families with them.
    assert family("strong", TipRanges(strength=(0.9, 1.15)))[0].strength == (1.1, 1.15)


def test_a_familys_draw_is_of_the_seed_and_the_run_only():
    first = draw_family("turned", 2027, 3)
    assert isinstance(first, DrawnTip) and draw_family("turned", 2027, 3) == first
    assert draw_family("turned", 2027, 4).tip != first.tip
    assert draw_family("turned", 2028, 3).tip != first.tip


def test_an_unknown_class_is_refused_with_the_classes_named():
    with pytest.raises(ValueError, match="no tip class 'twisted'.*turned, mirrored"):
        family("twisted")


def test_every_class_has_a_rule_in_words():
    words = tip_classes.describe_thresholds()
    assert list(words) == list(CLASS_NAMES)
    assert words["steep"] == "steepness >= 1.15" and words["weak"] == "strength <= 0.9"
