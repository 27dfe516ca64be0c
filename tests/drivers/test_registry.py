import subprocess
import sys
import time

import pytest

from drivers import registry
from drivers.keysight_b2900 import B2900Source
from drivers.keysight_dmm import KeysightDmm
from drivers.registry import Role
from drivers.scpi_generic import GenericDmm, GenericSource, SourceCommands
from drivers.station import InstrumentConfig
from drivers.transport import ScriptedTransport
from drivers.units import VOLTS


def test_the_shipped_drivers_are_registered_by_their_modules_sources_first():
    assert registry.names() == ["keysight_b2900", "generic_scpi_source", "keysight_dmm", "generic_scpi_dmm"]
    assert [d.name for d in registry.drivers(Role.SOURCE)] == ["keysight_b2900", "generic_scpi_source"]
    assert all(d.unit is VOLTS for d in registry.drivers(Role.SOURCE))
    assert registry.source_units() == [VOLTS]
    assert registry.source("keysight_dmm") is None and registry.dmm("keysight_dmm").name == "keysight_dmm"
    assert registry.find("fluke_8846") is None and registry.find(["not", "a", "name"]) is None


def test_a_driver_name_is_registered_once():
    with pytest.raises(ValueError, match="'keysight_b2900' is already registered"):
        registry.register(registry.source("keysight_b2900"))


def test_the_registry_and_the_station_reader_import_neither_pyvisa_nor_pyserial():
    code = ("import sys, drivers.factory, drivers.station, drivers.registry; drivers.registry.names(); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('pyvisa', 'pyvisa_py', 'serial')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _config(driver, commands=None):
    return InstrumentConfig("inst", driver, "TCPIP::127.0.0.1::1::SOCKET", "X", commands=commands)


def test_each_shipped_entry_opens_its_driver_on_a_transport_configured():
    from drivers.station import AxisConfig, ReadoutConfig, FixedGain
    from drivers.safety import ChannelLimits

    axis = AxisConfig("z", "inst", "1", 5.0, ChannelLimits(-0.5, 4.0, max_step=0.01, max_slew_per_s=1.0))
    b2900 = ScriptedTransport([("*CLS", None), (":OUTP1?", "1"), (":SOUR1:FUNC:MODE?", "VOLT"),
                               (":SYST:ERR?", '+0,"No error"')])
    assert isinstance(registry.source("keysight_b2900").open(b2900, _config("keysight_b2900"), [axis], "B2961A"),
                      B2900Source)
    b2900.assert_done()
    generic = ScriptedTransport([("OUTP1 ON", None)])
    commands = SourceCommands(set_volts="V{channel} {volts:.6f}", get_volts="V{channel}?", output_on="OUTP{channel} ON")
    opened = registry.source("generic_scpi_source").open(generic, _config("generic_scpi_source", commands), [axis], "")
    assert isinstance(opened, GenericSource) and opened.channels == ("1",)
    readout = ReadoutConfig("inst", 1.0, 10.0, FixedGain(1e9))
    dmm = ScriptedTransport([("*CLS", None), ("CONF:VOLT:DC 10", None), ("VOLT:DC:NPLC 1", None),
                             (":SYST:ERR?", '+0,"No error"')])
    assert isinstance(registry.dmm("keysight_dmm").open(dmm, _config("keysight_dmm"), readout, "34465A"), KeysightDmm)
    assert registry.dmm("keysight_dmm").read_query(_config("keysight_dmm")) == "READ?"
    generic_dmm = registry.dmm("generic_scpi_dmm")
    dmm_commands = generic_dmm.templates.build(read_volts="MEAS?")
    assert isinstance(generic_dmm.open(ScriptedTransport([]), _config("generic_scpi_dmm", dmm_commands), readout, ""),
                      GenericDmm)
    assert generic_dmm.read_query(_config("generic_scpi_dmm", dmm_commands)) == "MEAS?"


def test_a_driver_registered_from_outside_is_found_and_then_removed(metre_stage):
    assert registry.source("metre_stage") is metre_stage.DRIVER
    assert registry.names()[:3] == ["keysight_b2900", "generic_scpi_source", "metre_stage"]
    assert registry.source_units()[1].plural == "metres"
    registry.unregister("metre_stage")
    assert registry.find("metre_stage") is None
    registry.register(metre_stage.DRIVER)  # for the fixture to remove


# --- the amplifier: a driver named under current_readout.amplifier, not an instrument


def test_the_sr570_is_the_shipped_amplifier_driver_and_no_instrument():
    from drivers.sr570 import SERIAL_SETTINGS, SR570Config
    from drivers.station import FixedGain

    sr570 = registry.amplifier("sr570")
    assert [d.name for d in registry.drivers(Role.AMPLIFIER)] == ["sr570"] and sr570.role is Role.AMPLIFIER
    assert list(sr570.fields) == ["port", "sensitivity", "invert"] and sr570.required() == ["port", "sensitivity"]
    assert sr570.fields["invert"].kind is bool and sr570.fields["invert"].default is False
    assert sr570.link == SERIAL_SETTINGS
    assert "sr570" not in registry.names()  # an instrument's driver: may not name it
    assert registry.instrument("sr570") is None and registry.source("sr570") is None and registry.dmm("sr570") is None
    assert registry.instrument("keysight_dmm").name == "keysight_dmm" and registry.amplifier("keysight_dmm") is None
    assert registry.amplifier_of(SR570Config("/dev/ttyUSB0", "1 nA/V")) is sr570
    assert registry.amplifier_of(FixedGain(1e9)) is None
    assert sr570.fields["sensitivity"].normalise("200pA/V") == "200 pA/V"
    with pytest.raises(ValueError, match="'3 nA/V' is not an SR570 sensitivity"):
        sr570.fields["sensitivity"].normalise("3 nA/V")


def test_the_sr570_entry_sets_it_on_a_link_and_says_what_the_run_records():
    from drivers.sr570 import SR570Config

    sr570 = registry.amplifier("sr570")
    link = ScriptedTransport([("SENS 13", None), ("INVT 1", None)], name="amplifier")
    pauses = []
    setting = sr570.open(link, SR570Config("loop://", "20 nA/V", invert=True), pauses.append)
    link.assert_done()
    assert pauses == [0.1]
    assert setting.gain_volts_per_amp == pytest.approx(5e7)
    assert setting.describe() == "SR570 at 20 nA/V (5e+07 V/A, inverted)"
    assert sr570.record(setting) == {"sensitivity": "20 nA/V", "invert": True, "commands": ["SENS 13", "INVT 1"]}


def _station_with_amplifier(tmp_path, amplifier):
    import yaml

    from labtools import EXAMPLE_STATION

    data = yaml.safe_load(EXAMPLE_STATION.read_text())
    if amplifier is None:
        del data["current_readout"]["amplifier"]
    else:
        data["current_readout"]["amplifier"] = amplifier
    path = tmp_path / "station.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _amplifier_problems(tmp_path, amplifier):
    from drivers.station import StationError, load_station

    path = _station_with_amplifier(tmp_path, amplifier)
    with pytest.raises(StationError) as info:
        load_station(path)
    return [p[len(f"{path}: "):] for p in info.value.problems]


def test_an_amplifier_driver_registered_from_outside_is_read_from_a_station_file(tmp_path, decade_amplifier):
    from drivers.station import load_station

    station = load_station(_station_with_amplifier(tmp_path, decade_amplifier.AMPLIFIER))
    assert station.readout.amplifier == decade_amplifier.DecadeConfig("/dev/ttyUSB1", 8, low_noise=False)
    assert registry.amplifier_of(station.readout.amplifier) is decade_amplifier.DRIVER
    assert station.with_addresses({}, amplifier_port="loop://").readout.amplifier.port == "loop://"
    defaulted = {k: v for k, v in decade_amplifier.AMPLIFIER.items() if k != "low_noise"}
    assert load_station(_station_with_amplifier(tmp_path, defaulted)).readout.amplifier.low_noise is True


def test_an_amplifier_driver_registered_from_outside_is_refused_in_the_station_readers_words(tmp_path, decade_amplifier):
    field = "current_readout.amplifier"
    base = decade_amplifier.AMPLIFIER
    assert _amplifier_problems(tmp_path, {**base, "decade": 7.5, "low_noise": "yes", "gain_volts_per_amp": 1e8}) == [
        f"{field}.gain_volts_per_amp: a decade amplifier's gain is its decade; remove the fixed gain",
        f"{field}.decade: 7.5 is not a decade of gain the amplifier has (3 to 11)",
        f"{field}.low_noise: must be true or false, found 'yes'",
    ]
    assert _amplifier_problems(tmp_path, {"driver": "decade_amplifier", "decade": "8", "sensitivity": "1 nA/V"}) == [
        f"{field}.sensitivity: unknown field (expected one of gain_volts_per_amp, driver, port, decade, low_noise)",
        f"{field}.port: missing",
        f"{field}.decade: must be a number, found '8'",
    ]
    assert _amplifier_problems(tmp_path, None) == [
        f"{field}: missing (gain_volts_per_amp, or driver: sr570 with port and sensitivity, "
        "or driver: decade_amplifier with port and decade)"]
    assert _amplifier_problems(tmp_path, {"driver": "femto"}) == [
        f"{field}.driver: unknown amplifier driver 'femto' (expected sr570 or decade_amplifier)"]
    assert _amplifier_problems(tmp_path, {"gain_volts_per_amp": 1e9, "decade": 9}) == [
        f"{field}.decade: only an amplifier with a driver takes it; add driver: decade_amplifier, or remove it"]
    assert _amplifier_problems(tmp_path, {"gain_volts_per_amp": 1e9, "port": "/dev/ttyUSB0"}) == [
        f"{field}.port: only an amplifier with a driver takes it; add driver: sr570 or decade_amplifier, or remove it"]


def test_a_dry_run_sets_an_amplifier_driver_registered_from_outside(tmp_path, monkeypatch, decade_amplifier):
    import drivers.factory as factory
    from drivers.station import load_station
    from labtools import read_audit

    def refuse(*args, **kwargs):
        raise AssertionError("a dry run opened a connection")

    monkeypatch.setattr(factory, "SerialTransport", refuse)
    station = load_station(_station_with_amplifier(tmp_path, decade_amplifier.AMPLIFIER))
    audit = tmp_path / "audit.log"
    pauses = []
    with factory.open_microscope(station, audit_path=audit, dry_run=True, sleep=pauses.append) as microscope:
        assert microscope.readout.read_current() == pytest.approx(1e-9)  # the DMM reads 1 nA x the gain set
        assert microscope.description.endswith("current via dmm and decade amplifier at 1e8 V/A (HS)")
        assert microscope.settings["amplifier"] == {"driver": "decade_amplifier", "decade": 8, "mode": "HS",
                                                    "commands": ["GAIN 8", "MODE HS"], "gain_volts_per_amp": 1e8}
    assert [c for _, i, c in read_audit(audit) if i == "amplifier (dry run)"] == ["GAIN 8", "MODE HS"]
    assert 0.05 in pauses  # the pause between its commands is the factory's


def test_a_connection_sets_an_amplifier_driver_on_its_port_with_its_link_settings(lab, tmp_path, monkeypatch,
                                                                                  decade_amplifier):
    import dataclasses

    import drivers.factory as factory

    links = []

    def serial_link(name, port, audit, **settings):
        links.append((name, port, settings))
        return serial_transport(name, port, audit, **settings)

    serial_transport = factory.SerialTransport
    monkeypatch.setattr(factory, "SerialTransport", serial_link)
    port = lab.addresses["amplifier"]  # the lab's serial port, whose listener records what arrives
    amplifier = decade_amplifier.DecadeConfig(port, 6)
    station = dataclasses.replace(lab.station, readout=dataclasses.replace(lab.station.readout, amplifier=amplifier))
    with factory.open_microscope(station, audit_path=tmp_path / "audit.log", sleep=lambda s: None) as microscope:
        assert microscope.settings["amplifier"]["gain_volts_per_amp"] == 1e6
    assert links == [("amplifier", port, decade_amplifier.LINK)]
    deadline = time.monotonic() + 2.0  # the lab's listener reads the link on a thread of its own
    while len(lab.amplifier.received) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert lab.amplifier.received == ["GAIN 6", "MODE LN"]
