"""bench/upper_band_bound.py: where a tip's upper-band opening lies, and the greedy order of probes for a population."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from drivers.simulated.tip import SimulatedTip
from nanofab_cli.agent.planner_config import PlannerConfig

_PATH = Path(__file__).resolve().parents[2] / "bench" / "upper_band_bound.py"
_SPEC = importlib.util.spec_from_file_location("upper_band_bound", _PATH)
bound = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bound)


def test_a_probe_ruptures_unless_the_opening_lies_within_its_radius():
    sequence = np.array([[5.0, 5.0], [0.5, 0.0], [0.0, 0.0]])
    assert bound.ruptures_before(sequence, (0.0, 0.0, 1.0)) == 1
    assert bound.ruptures_before(sequence, (0.0, 0.0, 0.4)) == 2
    assert bound.ruptures_before(sequence, (9.0, 9.0, 1.0)) is None


def test_openings_at_one_place_need_one_probe():
    openings = np.array([[1.0, -2.0, 1.5]] * 5)
    sequence = bound.greedy_sequence(openings)
    assert len(sequence) == 1
    assert all(bound.ruptures_before(sequence, o) == 0 for o in openings)


def test_the_greedy_order_lets_the_most_through_first_and_passes_every_opening():
    # Ten openings 1 Å apart on a line, five more at the fifth, each of radius 1.15 Å: a probe lets three
    # neighbours through at most, so 3 + 5 first, then 3, 3 and the last one.
    openings = np.array([[0.0, float(k), 1.15] for k in range(10)] + [[0.0, 4.0, 1.15]] * 5)
    sequence = bound.greedy_sequence(openings)
    assert len(sequence) == 4
    counts = [bound.ruptures_before(sequence, o) for o in openings]
    assert None not in counts
    through = [counts.count(i) for i in range(len(sequence))]
    assert through == sorted(through, reverse=True)
    assert through[0] == 3 + 5


def test_an_unbent_tip_opens_where_its_lower_paths_pointed_and_a_bent_one_to_the_side_it_turns():
    straight = bound.opening_offset(SimulatedTip().corridor)
    assert abs(straight[0]) < 1.0 and abs(straight[1]) < 1.0
    assert straight[2] == pytest.approx(1.75)
    turned = bound.opening_offset(SimulatedTip(turn_degrees=130.0).corridor)
    assert turned[:2] == pytest.approx(straight[:2], abs=1e-6)  # turning the whole tip moves nothing relative
    left = bound.opening_offset(SimulatedTip(bend_degrees=60.0).corridor)
    right = bound.opening_offset(SimulatedTip(bend_degrees=-60.0).corridor)
    assert left[1] > straight[1] + 3.0 and right[1] < straight[1] - 3.0
    weak = bound.opening_offset(SimulatedTip(strength=0.8).corridor)
    assert weak[2] == pytest.approx(1.4)


def test_a_held_paths_error_moves_the_offset_by_about_its_spread():
    corridor = SimulatedTip().corridor
    exact = np.array(bound.opening_offset(corridor))
    rng = np.random.default_rng(0)
    assert np.array(bound.opening_offset(corridor, 0.0, 0.0, rng)) == pytest.approx(exact)
    seen = np.array([bound.opening_offset(corridor, 5.0, 5.0, rng) for _ in range(400)])
    spread = (seen[:, :2] - exact[:2]).std(axis=0)
    # 5 degrees at 13.5 Å is 1.18 Å of polar angle, and of arc.
    assert spread == pytest.approx([1.18, 1.18], rel=0.2)


def test_the_script_counts_a_population_and_sets_a_results_file_beside_it(tmp_path, capsys):
    runs = [{"run": 0, "n": 3, "ruptures": [[0, 0, 2.0], [0, 13.6, 1.0]]},
            {"run": 1, "n": 2, "ruptures": [[0, 13.6, 1.0]]}]
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"variants": [{"variant": "plan", "runs": runs}]}))
    assert bound.main(["--tips", "2", "--train-tips", "3", "--train-seed", "5", "--seed", "6", str(path)]) == 0
    out = capsys.readouterr().out
    assert "made on 3 tips of seed 5" in out
    assert "seed 6, 2 tips, greedy: ruptures at the upper band" in out
    assert "seed 6, 2 tips, most probable first (the planner's rule): ruptures" in out
    assert "plan (" in out and "a run mean 1.00" in out
    # Each tip counted once, in the band of its opening's polar angle.
    per_band = [line for line in out.splitlines() if "openings at a polar angle" in line]
    assert per_band and sum(int(line.split(", ")[1].split()[0]) for line in per_band) == 2


def test_an_openings_polar_angle_is_the_corridors_where_it_enters_the_upper_band():
    straight = bound.opening_polar_degrees(SimulatedTip().corridor)
    assert 30.0 < straight < 60.0
    assert bound.opening_polar_degrees(SimulatedTip(turn_degrees=77.0).corridor) == pytest.approx(straight)
    # Steepness scales the path's lean, so its opening lies farther from the vertical as it grows.
    assert (bound.opening_polar_degrees(SimulatedTip(steepness=0.7).corridor) < straight
            < bound.opening_polar_degrees(SimulatedTip(steepness=1.3).corridor))


@pytest.mark.parametrize("argv", [["--seed", "3", "--train-seed", "3"], ["--tips", "0"], ["--train-tips", "-2"]])
def test_the_script_refuses_tips_it_cannot_count_on(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        bound.main(argv)
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_the_planners_rule_starts_at_the_prior_centre_and_steps_just_beyond_each_exclusion():
    sequence = bound.most_probable_sequence(1.0, 5.0, exclusion=1.8, edge=0.01, extent=(4.0, 10.0), limit=5)
    assert sequence[0] == pytest.approx([0.0, 0.0], abs=1e-9)
    # Along the wide arc first, one side and then the other, each probe just beyond the exclusions before it.
    assert np.abs(sequence[1:5, 0]).max() < 1e-9
    assert sorted(np.round(sequence[1:5, 1], 1)) == pytest.approx([-4.0, -2.0, 2.0, 4.0])
    assert np.diff(np.abs(sequence[1:5, 1])).min() >= 0


def test_on_a_line_of_openings_the_greedy_order_needs_fewer_probes_than_the_most_probable_first():
    rng = np.random.default_rng(3)
    openings = np.stack([np.zeros(400), rng.uniform(-8.0, 8.0, 400), np.full(400, 1.75)], axis=1)
    greedy = bound.greedy_sequence(openings[:200])
    planner_like = bound.most_probable_sequence(1.0, 5.0, exclusion=1.8, edge=0.12, extent=(4.0, 10.0), limit=40)
    mean = {name: np.mean([bound.ruptures_before(s, o) for o in openings[200:]])
            for name, s in (("greedy", greedy), ("planner", planner_like))}
    assert mean["greedy"] < mean["planner"] - 0.5


def test_the_planners_rule_under_its_flat_turn_rates_sweeps_the_arc_before_another_polar_angle():
    flat = bound.planner_rule(PlannerConfig())
    gaussian = bound.planner_rule(PlannerConfig(flat_turn_rate=0.0))
    # The flat prior's rule stays at the held paths' polar angle until the arc is swept out to about 8 Å either
    # way (the flat part's reach, flat_turn_rate over the layers to the band), one side and then the other ...
    first_off_polar = int(np.flatnonzero(np.abs(flat[:, 0]) > 0.5)[0])
    assert np.abs(flat[:first_off_polar, 1]).max() > 7.0
    assert flat[1, 1] * flat[2, 1] < 0 and abs(flat[1, 1]) == pytest.approx(abs(flat[2, 1]))
    # ... where the Gaussian's leaves it sooner, the arc's far side still untried.
    first_off_polar = int(np.flatnonzero(np.abs(gaussian[:, 0]) > 0.5)[0])
    assert np.abs(gaussian[:first_off_polar, 1]).max() < 6.0
