import subprocess
import sys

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
