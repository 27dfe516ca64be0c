"""bench/rupture_bands.py: where a run's ruptures lie, and when it got past the lower band."""

import importlib.util
import json
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "bench" / "rupture_bands.py"
_SPEC = importlib.util.spec_from_file_location("rupture_bands", _PATH)
bands = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bands)


@pytest.mark.parametrize("r, name", [(2.9, "plane"), (3.1, "lower band"), (5.1, "lower band"), (9.0, "middle"),
                                     (13.6, "upper band"), (15.6, "upper band"), (16.0, "above")])
def test_a_distance_from_the_bonding_point_falls_in_its_region(r, name):
    assert bands.region(r) == name


def test_a_run_is_past_the_lower_band_at_its_first_rupture_beyond_it_and_counts_its_returns():
    run = {"n": 6, "ruptures": [[0, 0, 2.0], [0, 3.0, 2.0], [0, 9.0, 9.0], [0, 3.0, 2.5], [0, 13.6, 1.0]]}
    got = bands.run_bands(run)
    assert got["past_lower_band"] == 3  # the third episode ruptured in the middle
    assert got["after_lower_band"] == 3
    assert got["lower_band_again"] == 1
    assert got["ruptures"] == {"plane": 1, "lower band": 2, "middle": 1, "upper band": 1, "above": 0}


def test_a_run_that_never_ruptured_beyond_the_lower_band_got_past_it_with_its_success():
    got = bands.run_bands({"n": 3, "ruptures": [[0, 0, 2.0], [0, 3.5, 1.0]]})
    assert (got["past_lower_band"], got["after_lower_band"]) == (3, 0)
    failed = bands.run_bands({"n": None, "ruptures": [[0, 0, 2.0]] * 4})
    assert failed["after_lower_band"] is None and failed["past_lower_band"] == 5


def test_the_script_prints_each_variant_of_a_results_file(tmp_path, capsys):
    runs = [{"n": 4, "ruptures": [[0, 0, 2.0], [0, 9.0, 9.0], [0, 13.6, 1.0]]}, {"n": None, "ruptures": [[0, 3.2, 1.0]]}]
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"variants": [{"variant": "plan", "runs": runs}]}))
    assert bands.main([str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("plan: 1/2, median n 4;")
    assert "upper band 0.5" in out and "lower band 0.5" in out
