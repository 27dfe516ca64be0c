"""The checks of one field: each names the field and says what it must be and what was found."""

import math

import pytest

from nanofab_cli.field_checks import SchemaError, choice, found, integer, is_int, mapping, number, sequence, text


def test_a_bool_is_not_a_count_and_not_a_number():
    assert is_int(3) and not is_int(True) and not is_int(3.0)
    with pytest.raises(SchemaError, match="n: must be a whole number, found True"):
        integer("n", True)
    with pytest.raises(SchemaError, match="x: must be a finite number, found False"):
        number("x", False)


def test_integers_are_checked_against_their_bounds():
    assert integer("n", 3, low=0, high=3) == 3
    with pytest.raises(SchemaError, match=r"n: must lie in \[0, \.\.\.\], found -1"):
        integer("n", -1, low=0)


def test_numbers_must_be_finite():
    assert number("x", 2) == 2.0
    for value in (math.nan, math.inf, "1.0"):
        with pytest.raises(SchemaError, match="x: must be a finite number"):
            number("x", value)


def test_text_choice_mapping_and_sequence_say_what_they_found():
    assert text("t", None) is None
    with pytest.raises(SchemaError, match="t: must be text, found None"):
        text("t", None, optional=False)
    with pytest.raises(SchemaError, match="c: must be one of a, b, found 'z'"):
        choice("c", "z", ("a", "b"))
    with pytest.raises(SchemaError, match=r"m: must be a mapping \(name: value\), found \{1: 2\}"):
        mapping("m", {1: 2})
    with pytest.raises(SchemaError, match="s: must be a list, found 'abc'"):
        sequence("s", "abc")


def test_a_long_found_value_is_cut_to_forty_characters():
    assert len(found("x" * 100)) == 40 and found("x" * 100).endswith("...")


def test_the_error_keeps_field_and_problem_apart():
    error = SchemaError("a.b", "wrong")
    assert (error.field, error.problem, str(error)) == ("a.b", "wrong", "a.b: wrong")
