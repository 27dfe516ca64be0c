"""bench/lift_pretrained_vs_fresh.py: its tip ranges and its figures (the experiments themselves are the bench's)."""

import argparse
import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "bench" / "lift_pretrained_vs_fresh.py"
_SPEC = importlib.util.spec_from_file_location("lift_pretrained_vs_fresh", _PATH)
bench = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bench)


def test_a_tip_range_includes_both_ends():
    assert list(bench._tip_range("11-19")) == list(range(11, 20))
    assert list(bench._tip_range("4-4")) == [4]


@pytest.mark.parametrize("text", ["19-11", "11", "-3", "a-b", "3-", "1-2-3"])
def test_a_tip_range_that_is_not_from_to_is_refused_with_the_form_it_takes(text):
    with pytest.raises(argparse.ArgumentTypeError, match="FROM-TO"):
        bench._tip_range(text)


def test_the_tips_run_are_per_class_from_zero_or_the_range_given():
    assert bench.tip_numbers_of(None, None) == range(bench.DEFAULT_PER_CLASS)
    assert bench.tip_numbers_of(3, None) == range(3)
    assert bench.tip_numbers_of(None, range(11, 20)) == range(11, 20)


def test_per_class_and_a_range_of_tips_together_are_refused_rather_than_one_silently_winning():
    with pytest.raises(ValueError, match="not both"):
        bench.tip_numbers_of(20, range(11, 20))
    with pytest.raises(ValueError, match="at least 1"):
        bench.tip_numbers_of(0, None)


def test_tip_i_of_a_class_is_the_same_tip_in_whichever_part_it_is_drawn():
    # the parts of a class run in different processes: a tip depends on its class and number only
    first = bench.draw(("bent", 12))
    again = bench.draw(("bent", 12))
    other = bench.draw(("bent", 13))
    assert first[3] == again[3]
    assert first[3] != other[3]


def test_a_failure_counts_as_the_episode_limit_in_the_mean_and_not_in_the_median():
    figures = bench.group_figures([10, None, 20])
    assert figures["successes"] == 2
    assert figures["mean_n"] == pytest.approx((10 + bench.FAILURE_N + 20) / 3)
    assert figures["median_n"] == 15
