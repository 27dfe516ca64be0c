import math

import pytest
import yaml

from drivers import yamlfile


@pytest.mark.parametrize("written, value", [
    ("1e9", 1e9), ("1.0e9", 1e9), ("1E-3", 1e-3), ("2.5", 2.5), ("-.5", -0.5), ("1.0e+9", 1e9),
    ("+3.", 3.0), ("-2E+2", -200.0), ("1_000.5", 1000.5),
])
def test_every_number_a_person_writes_is_a_number(written, value):
    assert yamlfile.load(f"a: {written}")["a"] == value


def test_plain_yaml_still_reads_as_safe_load_reads_it():
    text = "a: 3\nb: abc\nc: '1e9'\nd: [1, 2.5]\ne: true\nf: ~\ng: .inf\n"
    assert yamlfile.load(text) == yaml.safe_load(text)
    assert yamlfile.load(text)["c"] == "1e9"  # quoted: a string, as written
    assert math.isnan(yamlfile.load("a: .nan")["a"])


@pytest.mark.parametrize("text", ["a: 1e", "a: e9", "a: 1.2.3", "a: 1e9x"])
def test_what_is_not_a_number_stays_text(text):
    assert isinstance(yamlfile.load(text)["a"], str)


def test_no_tag_builds_a_python_object():
    with pytest.raises(yaml.YAMLError):
        yamlfile.load("a: !!python/object/apply:os.system ['true']")
