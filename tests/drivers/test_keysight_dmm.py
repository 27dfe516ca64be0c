import pytest

from drivers.audit import AuditLog
from drivers.errors import InstrumentError
from drivers.keysight_dmm import KeysightDmm, is_overload
from drivers.transport import ScriptedTransport, VisaTransport, check_identity, resource_manager
from labtools import SIM

IDN_34465A = "Keysight Technologies,34465A,MY1,A.02.14"
IDN_34461A = "Keysight Technologies,34461A,MY1,A.02.16"


def test_configure_sets_dc_volts_range_and_nplc_then_checks_the_error_queue():
    transport = ScriptedTransport([
        ("*CLS", None), ("CONF:VOLT:DC 10", None), ("VOLT:DC:NPLC 1", None), (":SYST:ERR?", '+0,"No error"'),
    ])
    KeysightDmm(transport, nplc=1.0, range_volts=10.0, identity=IDN_34465A).configure()
    transport.assert_done()


def test_auto_range_is_configured_as_auto():
    transport = ScriptedTransport([
        ("*CLS", None), ("CONF:VOLT:DC AUTO", None), ("VOLT:DC:NPLC 0.2", None), (":SYST:ERR?", '+0,"No error"'),
    ])
    KeysightDmm(transport, nplc=0.2, range_volts=None, identity=IDN_34465A).configure()
    transport.assert_done()


def test_nplc_the_model_does_not_offer_is_refused_before_anything_is_sent():
    transport = ScriptedTransport([], name="dmm")
    with pytest.raises(InstrumentError, match=r"dmm: NPLC 0.06 is not offered by the 34461A"):
        KeysightDmm(transport, nplc=0.06, range_volts=10.0, identity=IDN_34461A)
    assert transport.sent == []


def test_read_volts_returns_one_triggered_reading():
    transport = ScriptedTransport([("READ?", "+1.23456789E-01")])
    assert KeysightDmm(transport, 1.0, 10.0, IDN_34465A).read_volts() == pytest.approx(0.123456789)


@pytest.mark.parametrize("reply", ["+9.90000000E+37", "-9.90000000E+37"])
def test_overload_reading_is_an_amplifier_overload_error(reply):
    transport = ScriptedTransport([("READ?", reply)], name="dmm")
    with pytest.raises(InstrumentError, match=r"dmm: amplifier overload \(READ\? returned"):
        KeysightDmm(transport, 1.0, 10.0, IDN_34465A).read_volts()


def test_overload_detection_spares_ordinary_readings():
    assert is_overload(9.9e37) and is_overload(-9.9e37) and is_overload(float("nan"))
    assert not is_overload(11.9) and not is_overload(-1e-9)


def test_garbled_reading_names_the_dmm_and_the_command():
    transport = ScriptedTransport([("READ?", "+1.2E-0#")], name="dmm")
    with pytest.raises(InstrumentError, match=r"dmm: garbled reply '\+1\.2E-0#' to 'READ\?'"):
        KeysightDmm(transport, 1.0, 10.0, IDN_34465A).read_volts()


def sim_dmm(address):
    manager = resource_manager(f"{SIM / 'keysight_dmm.yaml'}@sim")
    transport = VisaTransport(manager, "dmm", address, AuditLog(None), 300)
    return transport, check_identity(transport, "34465A")


def test_preset_exchange_against_the_pyvisa_sim_definition():
    transport, identity = sim_dmm("TCPIP::192.168.10.23::5025::SOCKET")
    dmm = KeysightDmm(transport, 1.0, 10.0, identity)
    dmm.configure()
    assert transport.query("VOLT:DC:NPLC?") == "1"
    assert dmm.read_volts() == pytest.approx(1.234)
    dmm.close()


def test_overloaded_input_through_the_pyvisa_sim_definition():
    transport, identity = sim_dmm("TCPIP::192.168.10.24::5025::SOCKET")
    dmm = KeysightDmm(transport, 1.0, 10.0, identity)
    dmm.configure()
    with pytest.raises(InstrumentError, match="amplifier overload"):
        dmm.read_volts()
    dmm.close()
