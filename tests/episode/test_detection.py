import pytest

from nanofab_cli.episode.detection import Calibration, StepOutcome, classify_step


def test_a_drop_by_more_than_the_factor_is_a_rupture():
    c = Calibration()
    assert classify_step(1e-9, 0.99e-10, 3.0, c) is StepOutcome.RUPTURE
    assert classify_step(1e-9, 1.01e-10, 3.0, c) is StepOutcome.CONTINUE


def test_the_rupture_factor_comes_from_the_calibration():
    c = Calibration(rupture_factor=30.0)
    assert classify_step(1e-9, 0.5e-10, 3.0, c) is StepOutcome.CONTINUE
    assert classify_step(1e-9, 0.3e-10, 3.0, c) is StepOutcome.RUPTURE


def test_success_at_the_success_height_with_the_bond_intact():
    c = Calibration()
    assert classify_step(1e-11, 0.9e-11, 14.0, c) is StepOutcome.SUCCESS
    assert classify_step(1e-11, 0.9e-11, 13.9, c) is StepOutcome.CONTINUE
    assert classify_step(1e-11, 0.9e-13, 14.0, c) is StepOutcome.RUPTURE
    assert classify_step(1e-11, 0.9e-11, 12.0, Calibration(success_height_angstrom=12.0)) is StepOutcome.SUCCESS


def test_bonded_at_origin_against_the_baseline_or_a_reference():
    c = Calibration(baseline_current_amps=1e-9)
    assert c.bonded_at_origin(0.8e-9)
    assert not c.bonded_at_origin(1e-11)
    assert Calibration().bonded_at_origin(0.9e-9, reference_amps=1e-9)
    assert not Calibration().bonded_at_origin(1e-11, reference_amps=1e-9)


def test_defaults_without_a_calibration():
    c = Calibration.from_dict({})
    assert c.rupture_factor == 10.0 and c.success_height_angstrom == 14.0


@pytest.mark.parametrize("field, value", [("rupture_factor", 1.0), ("success_height_angstrom", 0.0)])
def test_nonsense_calibration_is_refused(field, value):
    with pytest.raises(ValueError, match=field):
        Calibration(**{field: value})


@pytest.mark.parametrize(
    "data, message",
    [({"rupture_factor": "abc"}, "rupture_factor: must be a finite number"),
     ({"rupture_factor": True}, "rupture_factor: must be a finite number"),
     ({"rupture_factor": float("nan")}, "rupture_factor: must be a finite number"),
     ({"rupture_factor": float("inf")}, "rupture_factor: must be a finite number"),
     ({"rupture_factor": 0.5}, r"rupture_factor: must lie in \[2, 1000\]"),
     ({"rupture_factor": 1.5}, r"rupture_factor: must lie in \[2, 1000\]"),
     ({"rupture_factor": 5000}, r"rupture_factor: must lie in \[2, 1000\]"),
     ({"success_height_angstrom": "14"}, "success_height_angstrom: must be a finite number"),
     ({"success_height_angstrom": 1e308}, r"success_height_angstrom: must lie in \[1, 50\]"),
     ({"baseline_current_amps": 0.0}, r"baseline_current_amps: must lie in \(0, 1\]"),
     ({"baseline_current_amps": [1e-9]}, "baseline_current_amps: must be a finite number"),
     ({"noise_fraction": -0.1}, r"noise_fraction: must lie in \[0, 0.5\]"),
     ({"measured_at": 5}, "measured_at: must be a time"),
     ({"rupture_facto": 30.0}, "rupture_facto: not a field of a calibration"),
     ("oops", "must be a mapping"),
     (None, "must be a mapping")],
)
def test_a_calibration_file_holding_nonsense_is_refused_naming_the_field(data, message):
    with pytest.raises(ValueError, match=message):
        Calibration.from_dict(data)


@pytest.mark.parametrize("factor", [2, 10.0, 286.0, 1000])
def test_rupture_factors_within_the_range_are_kept(factor):
    from nanofab_cli.calibration import rupture_factor_for

    assert Calibration.from_dict({"rupture_factor": factor}).rupture_factor == factor
    assert 2 <= rupture_factor_for(0.5) <= 1000  # what calibrate gives at the noisiest junction it accepts
