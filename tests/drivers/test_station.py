import copy

import pytest
import yaml

from labtools import EXAMPLE_STATION, VIRTUAL_LAB_STATION
from drivers.station import FixedGain, SR570Config, StationError, load_station


def example_data():
    return yaml.safe_load(EXAMPLE_STATION.read_text())


def write(tmp_path, data, name="station.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False) if not isinstance(data, str) else data)
    return path


def problems(tmp_path, data):
    path = write(tmp_path, data)
    with pytest.raises(StationError) as info:
        load_station(path)
    assert str(info.value) == "\n".join(info.value.problems)
    assert all(p.startswith(f"{path}: ") for p in info.value.problems)
    return [p[len(f"{path}: "):] for p in info.value.problems]


def test_shipped_example_loads_with_every_axis_on_its_channel():
    station = load_station(EXAMPLE_STATION)
    assert station.visa_backend == "@py"
    assert [station.axes[a].channel_id for a in "xyz"] == ["piezo_xy:1", "piezo_xy:2", "piezo_z:1"]
    assert station.axes["z"].limits.max_volts == 4.0
    assert station.axes["z"].angstrom_per_volt == 5.0
    assert station.source_instruments() == ["piezo_xy", "piezo_z"]
    assert station.readout.amplifier == SR570Config("/dev/ttyUSB0", "1 nA/V", False)
    assert station.readout.amplifier.gain_volts_per_amp == pytest.approx(1e9)


def test_shipped_virtual_lab_station_loads_on_loopback():
    station = load_station(VIRTUAL_LAB_STATION)
    assert all("127.0.0.1" in inst.address for inst in station.instruments.values())
    assert station.readout.amplifier.port.startswith("socket://127.0.0.1:")


def test_missing_file_is_one_line_naming_it(tmp_path):
    with pytest.raises(StationError, match=r"no-such\.yaml: no such station file$"):
        load_station(tmp_path / "no-such.yaml")


def test_invalid_yaml_names_the_line(tmp_path):
    path = write(tmp_path, "instruments: {a: [1, 2\naxes: 3\n")
    with pytest.raises(StationError, match=r"station\.yaml: line \d+: not valid YAML"):
        load_station(path)


def test_a_station_that_is_not_a_mapping_is_refused(tmp_path):
    assert problems(tmp_path, "- 1\n- 2\n") == ["the station file must be a mapping, found a list"]


def test_every_problem_is_reported_at_once_by_field(tmp_path):
    data = example_data()
    del data["instruments"]["piezo_xy"]["address"]
    data["instruments"]["dmm"]["driver"] = "fluke_8846"
    data["axes"]["z"]["max_step_volts"] = -0.01
    data["current_readout"]["nplc"] = 3
    assert problems(tmp_path, data) == [
        "instruments.piezo_xy.address: missing",
        "instruments.dmm.driver: unknown driver 'fluke_8846' (expected one of keysight_b2900, "
        "generic_scpi_source, keysight_dmm, generic_scpi_dmm)",
        "axes.z.max_step_volts: must be positive, found -0.01",
        # the DMM is unusable, so its NPLC is only checked as a number
    ]


def test_unknown_field_is_reported_as_a_likely_typo(tmp_path):
    data = example_data()
    data["axes"]["x"]["max_slew_volts_per_second"] = data["axes"]["x"].pop("max_slew_volts_per_s")
    assert problems(tmp_path, data) == [
        "axes.x.max_slew_volts_per_second: unknown field (expected one of instrument, channel, angstrom_per_volt, "
        "min_volts, max_volts, max_step_volts, max_slew_volts_per_s, settle_s)",
        "axes.x.max_slew_volts_per_s: missing",
    ]


def test_missing_sections_are_each_reported(tmp_path):
    assert problems(tmp_path, {"visa_backend": "@py"}) == [
        "instruments: missing", "axes: missing", "current_readout: missing",
    ]


def test_missing_axis_is_reported(tmp_path):
    data = example_data()
    del data["axes"]["y"]
    assert problems(tmp_path, data) == ["axes.y: missing (every axis x, y, z needs a channel)"]


def test_limits_that_exclude_the_origin_are_refused(tmp_path):
    data = example_data()
    data["axes"]["z"]["min_volts"] = 0.5
    assert problems(tmp_path, data) == [
        "axes.z.min_volts: must be <= 0 V: the limits must include 0 V, the origin (found 0.5)"
    ]


def test_a_number_given_as_text_is_refused(tmp_path):
    data = example_data()
    data["axes"]["x"]["angstrom_per_volt"] = "20 A/V"
    data["axes"]["y"]["settle_s"] = True
    assert problems(tmp_path, data) == [
        "axes.x.angstrom_per_volt: must be a number, found '20 A/V'",
        "axes.y.settle_s: must be a number, found True",
    ]


def test_bad_visa_address_is_refused_before_anything_is_opened(tmp_path):
    data = example_data()
    data["instruments"]["dmm"]["address"] = "192.168.10.23:5025"
    (problem,) = problems(tmp_path, data)
    assert problem.startswith("instruments.dmm.address: not a VISA resource string")


def test_axis_on_an_unknown_instrument_or_on_a_dmm_is_refused(tmp_path):
    data = example_data()
    data["axes"]["x"]["instrument"] = "piezo_q"
    data["axes"]["y"]["instrument"] = "dmm"
    assert problems(tmp_path, data) == [
        "axes.x.instrument: no instrument 'piezo_q' under instruments",
        "axes.y.instrument: dmm is a keysight_dmm, not a voltage source",
    ]


def test_b2900_channel_must_be_1_or_2_and_not_shared(tmp_path):
    data = example_data()
    data["axes"]["x"]["channel"] = 3
    data["axes"]["y"]["channel"] = 1
    data["axes"]["y"]["instrument"] = "piezo_z"
    assert problems(tmp_path, data) == [
        "axes.x.channel: a B2900 channel is 1 or 2, found 3",
        "axes.z.channel: piezo_z channel 1 already carries axis y",
    ]


def test_b2900_limits_beyond_its_largest_range_are_refused(tmp_path):
    data = example_data()
    data["axes"]["z"]["max_volts"] = 250.0
    assert problems(tmp_path, data) == ["axes.z.max_volts: beyond the B2900's largest range, 200 V"]


def test_dmm_nplc_and_range_must_be_offered_by_the_preset(tmp_path):
    data = example_data()
    data["current_readout"]["nplc"] = 5
    data["current_readout"]["range_volts"] = 3
    assert problems(tmp_path, data) == [
        "current_readout.nplc: 5 is not offered (choose one of 0.02, 0.06, 0.2, 1, 10, 100)",
        "current_readout.range_volts: no 3 V range (choose one of 0.1, 1, 10, 100, 1000, or AUTO)",
    ]


def test_dmm_range_may_be_auto(tmp_path):
    data = example_data()
    data["current_readout"]["range_volts"] = "auto"
    assert load_station(write(tmp_path, data)).readout.range_volts is None


def test_readout_on_a_source_is_refused(tmp_path):
    data = example_data()
    data["current_readout"]["dmm"] = "piezo_z"
    assert problems(tmp_path, data) == ["current_readout.dmm: piezo_z is a keysight_b2900, not a DMM"]


def test_fixed_gain_amplifier(tmp_path):
    data = example_data()
    data["current_readout"]["amplifier"] = {"gain_volts_per_amp": 1.0e8}
    assert load_station(write(tmp_path, data)).readout.amplifier == FixedGain(1.0e8)


def test_zero_gain_and_sr570_fields_without_a_driver_are_refused(tmp_path):
    data = example_data()
    data["current_readout"]["amplifier"] = {"gain_volts_per_amp": 0, "sensitivity": "1 nA/V"}
    assert problems(tmp_path, data) == [
        "current_readout.amplifier.sensitivity: only an amplifier with a driver takes it; add driver: sr570, or remove it",
        "current_readout.amplifier.gain_volts_per_amp: must not be 0",
    ]


def test_sr570_sensitivity_must_be_in_the_manual_table(tmp_path):
    data = example_data()
    data["current_readout"]["amplifier"]["sensitivity"] = "3 nA/V"
    (problem,) = problems(tmp_path, data)
    assert problem.startswith("current_readout.amplifier.sensitivity: '3 nA/V' is not an SR570 sensitivity")


def test_sr570_sensitivity_is_normalised(tmp_path):
    data = example_data()
    data["current_readout"]["amplifier"]["sensitivity"] = "200pA/V"
    station = load_station(write(tmp_path, data))
    assert station.readout.amplifier.sensitivity == "200 pA/V"
    assert station.readout.amplifier.gain_volts_per_amp == pytest.approx(5e9)


def generic(data):
    data = copy.deepcopy(data)
    data["instruments"]["aux"] = {
        "driver": "generic_scpi_source",
        "address": "TCPIP::192.168.10.31::5025::SOCKET",
        "expected_idn": "VS-2",
        "commands": {"set_volts": "VSET{channel} {volts:f}", "get_volts": "VSET{channel}?", "error_query": "ERR?"},
    }
    data["axes"]["z"]["instrument"] = "aux"
    return data


def test_generic_source_templates_are_read(tmp_path):
    station = load_station(write(tmp_path, generic(example_data())))
    commands = station.instruments["aux"].commands
    assert commands.set_volts.format(channel="1", volts=0.5) == "VSET1 0.500000"
    assert commands.setup == () and commands.output_on is None


def test_generic_template_with_an_unknown_field_or_bad_format_is_refused(tmp_path):
    data = generic(example_data())
    data["instruments"]["aux"]["commands"]["get_volts"] = "VSET{chan}?"
    data["instruments"]["aux"]["commands"]["set_volts"] = "VSET{channel} {volts:q}"
    data["instruments"]["aux"]["commands"]["setup"] = "REMOTE"
    found = problems(tmp_path, data)
    assert found[0].startswith("instruments.aux.commands.set_volts: not a valid template")
    assert found[1:] == [
        "instruments.aux.commands.get_volts: unknown field {chan} (fields here: {channel})",
        "instruments.aux.commands.setup: must be a list of commands, found 'REMOTE'",
    ]


def test_generic_driver_without_templates_and_preset_with_templates_are_refused(tmp_path):
    data = generic(example_data())
    del data["instruments"]["aux"]["commands"]
    data["instruments"]["dmm"]["commands"] = {"read_volts": "READ?"}
    assert problems(tmp_path, data) == [
        "instruments.dmm.commands: only generic drivers take command templates; keysight_dmm has its own",
        "instruments.aux.commands: missing: a generic_scpi_source needs its command templates",
    ]


def test_with_addresses_moves_instruments_and_the_amplifier(tmp_path):
    station = load_station(EXAMPLE_STATION)
    moved = station.with_addresses({"dmm": "TCPIP::127.0.0.1::6000::SOCKET"}, amplifier_port="loop://")
    assert moved.instruments["dmm"].address == "TCPIP::127.0.0.1::6000::SOCKET"
    assert moved.instruments["piezo_z"].address == station.instruments["piezo_z"].address
    assert moved.readout.amplifier.port == "loop://"
    with pytest.raises(KeyError):
        station.with_addresses({"nothing": "TCPIP::127.0.0.1::1::SOCKET"})
