import copy
import os
import re

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from labtools import EXAMPLE_STATION, VIRTUAL_LAB_STATION
from drivers.sr570 import SR570Config
from drivers.station import FixedGain, StationError, load_station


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
    assert station.axes["z"].limits.maximum == 4.0
    assert station.axes["z"].angstrom_per_unit == 5.0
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


# --- values beyond what a station may hold


def edited(edit, base=None):
    data = copy.deepcopy(base if base is not None else example_data())
    edit(data)
    return data


def test_a_number_in_any_notation_a_person_writes_is_a_number(tmp_path):
    text = EXAMPLE_STATION.read_text().replace("    driver: sr570\n", "    gain_volts_per_amp: 1.0e9\n    #driver: sr570\n")
    text = text.replace("    port: /dev/ttyUSB0", "    #port").replace("    sensitivity: 1 nA/V", "    #sensitivity")
    text = text.replace("    invert: false", "    #invert").replace("settle_s: 0.002", "settle_s: 2E-3")
    station = load_station(write(tmp_path, text))
    assert station.readout.amplifier == FixedGain(1e9)
    assert station.axes["x"].limits.settle_s == 0.002


@pytest.mark.parametrize("field, value, reason", [
    ("axes.x.settle_s", "1e9", "must be between 0 and 10 s, found 1e+09"),
    ("axes.y.settle_s", "1000000000", "must be between 0 and 10 s, found 1e+09"),
    ("axes.z.max_slew_volts_per_s", "0.01", "too slow: a move across the whole range (4.5 V) would take 450 s at "
                                           "0.01 V/s, more than the 120 s allowed"),
    ("axes.x.max_step_volts", "1e-6", "too small: a move across the whole range (4 V) would take 4e+06 writes, "
                                      "more than the 50000 allowed"),
    ("instruments.dmm.timeout_ms", "1e7", "must be a whole number of ms between 1 and 60000, found 1e+07"),
    ("instruments.piezo_z.timeout_ms", "2.5", "must be a whole number of ms between 1 and 60000, found 2.5"),
])
def test_a_value_that_would_make_a_move_or_a_reply_take_unbounded_time_is_refused(tmp_path, field, value, reason):
    data = example_data()
    *parents, key = field.split(".")
    target = data
    for name in parents:
        target = target[name]
    target[key] = "PLACEHOLDER"
    text = yaml.safe_dump(data, sort_keys=False).replace("PLACEHOLDER", value)
    (problem,) = problems(tmp_path, text)
    assert problem.startswith(f"{field}: {reason}"), problem


def generic_dmm(data):
    data = generic(data)
    data["instruments"]["dmm"] = {
        "driver": "generic_scpi_dmm", "address": "TCPIP::192.168.10.32::5025::SOCKET", "expected_idn": "DV-1",
        "commands": {"setup": ["CONF:VOLT:DC {range}", "NPLC {nplc}"], "read_volts": "READ?"},
    }
    return data


def test_a_generic_dmm_integrating_longer_than_100_cycles_is_refused(tmp_path):
    data = generic_dmm(example_data())
    data["current_readout"]["nplc"] = 1e6
    assert problems(tmp_path, data) == [
        "current_readout.nplc: must be positive and at most 100 power-line cycles, found 1e+06"]


def _set(data, path, value):
    for name in path[:-1]:
        data = data[name]
    data[path[-1]] = value


NUMERIC_FIELDS = [(f"axes.{axis}.{key}", None) for axis in "xyz" for key in
                  ("angstrom_per_volt", "min_volts", "max_volts", "max_step_volts", "max_slew_volts_per_s", "settle_s")]
NUMERIC_FIELDS += [("instruments.piezo_xy.timeout_ms", None), ("current_readout.nplc", None),
                   ("current_readout.range_volts", None), ("axes.x.channel", None),
                   ("current_readout.amplifier.gain_volts_per_amp", "fixed gain"), ("axes.z.channel", "generic"),
                   ("current_readout.nplc", "generic")]


@pytest.mark.parametrize("text", [".nan", ".inf", "-.inf", "1e400", "1" + "0" * 400])
@pytest.mark.parametrize("field, variant", NUMERIC_FIELDS, ids=[f"{f}-{v or 'example'}" for f, v in NUMERIC_FIELDS])
def test_a_non_finite_or_unrepresentable_number_in_any_numeric_field_is_refused_naming_it(tmp_path, field, variant, text):
    data = example_data()
    if variant == "fixed gain":
        data["current_readout"]["amplifier"] = {"gain_volts_per_amp": 1e9}
    elif variant == "generic":
        data = generic_dmm(data)
    _set(data, field.split("."), "PLACEHOLDER")
    found = problems(tmp_path, yaml.safe_dump(data, sort_keys=False).replace("PLACEHOLDER", text))
    assert len(found) == 1 and found[0].startswith(f"{field}: "), found


def test_a_python_tag_is_refused_as_yaml_in_one_line_and_never_run(tmp_path):
    marker = tmp_path / "ran"
    text = EXAMPLE_STATION.read_text().replace(
        "settle_s: 0.002", f"settle_s: !!python/object/apply:os.system ['touch {marker}']", 1)
    (problem,) = problems(tmp_path, text)
    assert re.fullmatch(r"line \d+: not valid YAML \(could not determine a constructor for the tag "
                        r"'tag:yaml\.org,2002:python/object/apply:os\.system'\)", problem), problem
    assert not marker.exists()


def test_a_station_path_that_is_no_regular_file_is_refused_without_reading_it(tmp_path):
    fifo = tmp_path / "station.fifo"
    os.mkfifo(fifo)  # reading it would wait for a writer for ever
    with pytest.raises(StationError, match=r"station\.fifo: not a regular file"):
        load_station(fifo)
    with pytest.raises(StationError, match=r"null: not a regular file"):
        load_station("/dev/null")


def test_a_station_file_too_large_to_be_one_is_refused(tmp_path):
    path = tmp_path / "huge.yaml"
    path.write_text("# " + "x" * (2 << 20) + "\n")
    with pytest.raises(StationError, match=r"huge\.yaml: \d+ bytes, too large for a station file"):
        load_station(path)


# --- generic templates that would defeat the envelope


@pytest.mark.parametrize("template, sent", [
    (":SOUR{channel}:VOLT {volts:.1f}", "':SOUR1:VOLT 0.0' for +0.01 V on channel 1, which reads as +0 V"),
    (":SOUR{channel}:VOLT {volts:.6f}E3", "':SOUR1:VOLT -0.500000E3' for -0.5 V on channel 1, which reads as -500 V"),
    ("VOLT{channel} {volts:.3f}", "'VOLT1 0.003' for +0.00333333333 V on channel 1, which reads as +0.003 V"),
    ("VOLT {channel}", "has no {volts} field"),
    ("VOLT{channel}{volts:f}", "'VOLT10.000000' for +0 V on channel 1, which reads as +10 V"),
])
def test_a_set_volts_template_whose_text_is_not_the_level_checked_is_refused_naming_the_field(tmp_path, template, sent):
    data = generic(example_data())
    data["instruments"]["aux"]["commands"]["set_volts"] = template
    (problem,) = problems(tmp_path, data)
    assert problem.startswith("instruments.aux.commands.set_volts: "), problem
    assert sent in problem and problem.endswith("(axis z)"), problem


@pytest.mark.parametrize("template", ["VSET{channel} {volts:.5f}", "VSET{channel} {volts!r}", ":SOUR{channel}:VOLT {volts:+.6E}",
                                      "V{channel}={volts:g};OUTP ON", "APPL CH{channel},{volts:.9f} V"])
def test_a_set_volts_template_that_says_every_level_closely_enough_is_accepted(tmp_path, template):
    data = generic(example_data())
    data["instruments"]["aux"]["commands"]["set_volts"] = template
    assert load_station(write(tmp_path, data)).instruments["aux"].commands.set_volts == template


@pytest.mark.parametrize("template, reason", [
    ("VSET{channel}\nOUTP OFF {volts:f}", "holds a control character"),
    ("VSET{channel} {volts:>1000000000}", "the format of {volts} has a width or precision above 100"),
    ("VSET{channel} {volts:{channel}}", "a field inside the format of {volts}"),
])
def test_a_template_that_would_send_other_commands_or_fill_memory_is_refused(tmp_path, template, reason):
    data = generic(example_data())
    data["instruments"]["aux"]["commands"]["set_volts"] = template
    (problem,) = problems(tmp_path, data)
    assert problem.startswith(f"instruments.aux.commands.set_volts: {reason}"), problem


def test_a_generic_channel_name_that_would_break_a_command_is_refused(tmp_path):
    data = generic(example_data())
    data["axes"]["z"]["channel"] = "1 ; OUTP OFF"
    (problem,) = problems(tmp_path, data)
    assert problem.startswith("axes.z.channel: must be a channel number or name (up to 32 printable"), problem


# --- damaged station files: refused by the same code, whatever the damage


def _all_paths(data, prefix=()):
    yield prefix
    if isinstance(data, dict):
        for key, value in data.items():
            yield from _all_paths(value, prefix + (key,))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield from _all_paths(value, prefix + (i,))


RAW = "RAWYAMLPLACEHOLDER"
_BASES = [example_data(), generic_dmm(example_data()), yaml.safe_load(VIRTUAL_LAB_STATION.read_text()),
          edited(lambda d: d["current_readout"].update(amplifier={"gain_volts_per_amp": 1e9}))]
_NUMBER_DAMAGE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e308, -1e308, 5e-324, 1e9, 0.0, -0.0, 10**400]),
    st.integers(min_value=-10**400, max_value=10**400), st.integers(-3, 3),
)
_JUNK = st.one_of(
    _NUMBER_DAMAGE, _NUMBER_DAMAGE, st.none(), st.booleans(), st.text(max_size=12), st.just(RAW),
    st.sampled_from(["{volts:.1f}", "{volts:.6f}E3", "{", "}", "{volts}", "V {volts:f}\nOUTP OFF", "1e9", "AUTO",
                     "TCPIP::1.2.3.4::5025::SOCKET", "keysight_b2900", "generic_scpi_source", "generic_scpi_dmm",
                     "keysight_dmm", "sr570", "1 nA/V", "piezo_xy", "piezo_z", "dmm", "x"]),
    st.lists(st.integers(0, 3), max_size=3), st.dictionaries(st.sampled_from(["a", "driver", "x"]), st.integers(), max_size=2),
)
_RAW_YAML = st.sampled_from([
    "!!python/object/apply:os.system ['true']", "!!binary aGVsbG8=", "!!set {a, b}", "&loop [*loop]",
    "0x" + "f" * 2000, "1" * 5000, ".nan", "-.inf", "1.0e9", "!!float 1e99999", "!!timestamp 2001-12-14",
])
_MUTATION = st.tuples(st.sampled_from(["replace", "replace", "delete", "add"]), st.integers(0, 10**6), _JUNK,
                      st.sampled_from(["settle_s", "extra", "commands", "x", "driver", "nplc"]))


def _value_at(data, path):
    for name in path:
        data = data[name]
    return data


def _mutate(data, mutation):
    """Replace a value (a leaf: most fields are), delete a key or item, or add one."""
    kind, pick, junk, key = mutation
    paths = [p for p in _all_paths(data) if p or kind == "add"]
    if kind == "replace":
        paths = [p for p in paths if not isinstance(_value_at(data, p), (dict, list))] or paths
    path = paths[pick % len(paths)]
    parent = data
    for name in path[:-1]:
        parent = parent[name]
    if kind == "add":
        target = data
        for name in path:
            target = target[name]
        if isinstance(target, dict):
            target[key] = junk
        elif isinstance(target, list):
            target.append(junk)
    elif kind == "delete":
        del parent[path[-1]]
    else:
        parent[path[-1]] = junk


@settings(max_examples=120, deadline=None, database=None)
@given(base=st.sampled_from(range(len(_BASES))), mutations=st.lists(_MUTATION, min_size=1, max_size=4),
       raw=_RAW_YAML)
def test_a_damaged_station_file_is_a_station_error_naming_the_file_never_anything_else(tmp_path_factory, base,
                                                                                      mutations, raw):
    data = copy.deepcopy(_BASES[base])
    for mutation in mutations:
        _mutate(data, mutation)
    path = tmp_path_factory.mktemp("damaged") / "station.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False).replace(RAW, raw).replace(f"'{RAW}'", raw))
    try:
        load_station(path)
    except StationError as exc:
        assert exc.problems and all(p.startswith(f"{path}: ") and "\n" not in p for p in exc.problems), exc.problems


def test_lift_on_a_damaged_station_file_is_one_line_naming_file_and_field_exit_2(tmp_path):
    from tests.cli.helpers import nanofab, one_error_line

    station = write(tmp_path, EXAMPLE_STATION.read_text().replace("settle_s: 0.002", "settle_s: 1e9", 1))
    result = nanofab("lift", "--station", str(station), "--tip", "D", "--profiles", str(tmp_path / "profiles"), timeout=60)
    one_error_line(result, f"{station}: axes.x.settle_s: must be between 0 and 10 s, found 1e+09")
    assert not (tmp_path / "profiles" / "tips").exists()


@pytest.mark.parametrize("damage", ["python-tag", "fifo"])
def test_lift_on_a_station_file_it_must_not_run_or_read_is_one_line_exit_2(tmp_path, damage):
    from tests.cli.helpers import nanofab, one_error_line

    station = tmp_path / "station.yaml"
    if damage == "fifo":
        os.mkfifo(station)
        expected = "not a regular file"
    else:
        station.write_text(EXAMPLE_STATION.read_text().replace(
            "settle_s: 0.002", f"settle_s: !!python/object/apply:os.system ['touch {tmp_path / 'ran'}']", 1))
        expected = "not valid YAML (could not determine a constructor for the tag"
    result = nanofab("lift", "--station", str(station), "--tip", "D", "--profiles", str(tmp_path / "profiles"), timeout=60)
    one_error_line(result, f"{station}: ", expected)
    assert not (tmp_path / "ran").exists()


# --- an axis's fields are named after its instrument's unit (a driver in metres, registered by the test)


def test_an_axis_on_a_driver_in_metres_takes_its_limits_in_metres_and_no_calibration(tmp_path, metre_stage):
    station = load_station(write(tmp_path, metre_stage.STATION))
    z = station.axes["z"]
    assert z.channel_id == "stage:z" and z.angstrom_per_unit == 1e10
    assert (z.limits.minimum, z.limits.maximum, z.limits.max_step, z.limits.unit) == (-2e-9, 2e-9, 1e-11, "m")


def test_an_axis_in_metres_refuses_volt_fields_and_names_its_own(tmp_path, metre_stage):
    data = copy.deepcopy(metre_stage.STATION)
    data["axes"]["x"]["angstrom_per_volt"] = 20.0
    data["axes"]["y"]["max_volts"] = data["axes"]["y"].pop("max_metres")
    assert problems(tmp_path, data) == [
        "axes.x.angstrom_per_volt: unknown field (expected one of instrument, channel, min_metres, max_metres, "
        "max_step_metres, max_slew_metres_per_s, settle_s)",
        "axes.y.max_volts: unknown field (expected one of instrument, channel, min_metres, max_metres, "
        "max_step_metres, max_slew_metres_per_s, settle_s)",
        "axes.y.max_metres: missing",
    ]


def test_the_checks_of_an_axis_in_metres_speak_metres(tmp_path, metre_stage):
    data = copy.deepcopy(metre_stage.STATION)
    data["axes"]["x"]["min_metres"] = 1e-10
    data["axes"]["y"]["max_metres"] = 6e-9
    data["axes"]["z"]["max_slew_metres_per_s"] = 1e-12
    assert problems(tmp_path, data) == [
        "axes.x.min_metres: must be <= 0 m: the limits must include 0 m, the origin (found 1e-10)",
        "axes.y.max_metres: beyond the stage's largest range, 5e-09 m",
        "axes.z.max_slew_metres_per_s: too slow: a move across the whole range (4e-09 m) would take 4e+03 s at "
        "1e-12 m/s, more than the 120 s allowed (which bounds every move and every return to zero); give at least "
        "3.33e-11 m/s, or narrow the limits",
    ]


def test_axes_on_instruments_of_different_units_are_refused(tmp_path, metre_stage):
    data = copy.deepcopy(metre_stage.STATION)
    data["instruments"]["piezo_xy"] = example_data()["instruments"]["piezo_xy"]
    data["axes"]["x"] = example_data()["axes"]["x"]
    assert problems(tmp_path, data) == [
        "axes.y.instrument: stage takes metres, but axis x's instrument takes volts: the three axes share one "
        "envelope, in one unit",
        "axes.z.instrument: stage takes metres, but axis x's instrument takes volts: the three axes share one "
        "envelope, in one unit",
    ]


def test_an_axis_whose_instrument_is_unknown_is_read_in_the_unit_its_fields_name(tmp_path, metre_stage):
    data = copy.deepcopy(metre_stage.STATION)
    data["axes"]["z"]["instrument"] = "stage_2"
    assert problems(tmp_path, data) == ["axes.z.instrument: no instrument 'stage_2' under instruments"]
