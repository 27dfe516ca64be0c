import pytest

from drivers.audit import AuditLog
from drivers.errors import InstrumentError, LimitError
from drivers.keysight_b2900 import B2900Source, channels_of_model, range_for
from drivers.transport import ScriptedTransport, VisaTransport, resource_manager
from labtools import SIM

NO_ERROR = '+0,"No error"'
IDN = "Keysight Technologies,B2962A,MY00000001,3.4.2011.5100"


def configure_exchange(n, range_volts="2"):
    return [
        (f":OUTP{n}?", "0"),
        (f":SOUR{n}:FUNC:MODE?", "VOLT"),
        (f":SOUR{n}:FUNC:MODE VOLT", None),
        (f":SOUR{n}:VOLT:RANG:AUTO OFF", None),
        (f":SOUR{n}:VOLT:RANG {range_volts}", None),
        (f":SOUR{n}:VOLT 0.000000E+00", None),
        (f":OUTP{n} ON", None),
        (":SYST:ERR?", NO_ERROR),
    ]


def test_channel_count_is_read_from_the_model():
    assert channels_of_model(IDN) == 2
    assert channels_of_model("Keysight Technologies,B2961A,MY1,1.0") == 1
    assert channels_of_model("Keysight Technologies,B2902B,MY1,1.0") == 2
    assert channels_of_model("Keithley 2400") is None


def test_range_is_the_smallest_covering_the_limits():
    assert range_for(0.15) == 0.2
    assert range_for(2.0) == 2.0
    assert range_for(4.0) == 20.0
    with pytest.raises(ValueError):
        range_for(250.0)


def test_configure_puts_an_off_channel_in_voltage_mode_on_a_fixed_range_at_zero_then_on():
    transport = ScriptedTransport(
        [("*CLS", None)] + configure_exchange(1) + configure_exchange(2, "20"), name="piezo_xy"
    )
    source = B2900Source(transport, {"1": 2.0, "2": 4.0}, IDN)
    source.configure()
    transport.assert_done()
    assert source.channels == ("1", "2")


def test_configure_leaves_a_channel_that_is_already_on_in_voltage_mode_untouched():
    transport = ScriptedTransport([
        ("*CLS", None), (":OUTP1?", "1"), (":SOUR1:FUNC:MODE?", "VOLT"), (":SYST:ERR?", NO_ERROR),
    ])
    B2900Source(transport, {"1": 2.0}, IDN).configure()
    transport.assert_done()


def test_configure_refuses_a_channel_on_in_current_mode():
    transport = ScriptedTransport([("*CLS", None), (":OUTP1?", "1"), (":SOUR1:FUNC:MODE?", "CURR")], name="piezo_z")
    with pytest.raises(InstrumentError, match="piezo_z: channel 1 is on in CURR mode; switch it off by hand"):
        B2900Source(transport, {"1": 2.0}, IDN).configure()


def test_configure_reports_an_error_queue_entry_naming_the_channel():
    exchange = [("*CLS", None)] + configure_exchange(1)[:-1] + [
        (":SYST:ERR?", '-222,"Data out of range"'), (":SYST:ERR?", NO_ERROR),
    ]
    transport = ScriptedTransport(exchange, name="piezo_xy")
    with pytest.raises(InstrumentError, match=r'piezo_xy reported -222,"Data out of range" after .the configuration of channel 1'):
        B2900Source(transport, {"1": 2.0}, IDN).configure()


def test_channel_beyond_the_models_count_is_refused():
    with pytest.raises(InstrumentError, match="has no channel 2 .it has 1."):
        B2900Source(ScriptedTransport([]), {"2": 1.0}, "Keysight Technologies,B2961A,MY1,1.0")


def test_write_setpoint_sets_the_level_and_confirms_it_through_the_error_queue():
    transport = ScriptedTransport([(":SOUR2:VOLT -1.250000E-02", None), (":SYST:ERR?", NO_ERROR)])
    B2900Source(transport, {"2": 2.0}, IDN).write_setpoint("2", -0.0125)
    transport.assert_done()


def test_a_write_unconfirmed_is_the_write_alone_with_no_error_query():
    transport = ScriptedTransport([(":SOUR2:VOLT -1.250000E-02", None)])
    B2900Source(transport, {"2": 2.0}, IDN).write_setpoint("2", -0.0125, confirm=False)
    transport.assert_done()


def test_write_setpoint_refused_by_the_instrument_names_the_command():
    transport = ScriptedTransport([
        (":SOUR1:VOLT 1.000000E-02", None), (":SYST:ERR?", '-222,"Data out of range"'), (":SYST:ERR?", NO_ERROR),
    ], name="piezo_z")
    with pytest.raises(InstrumentError, match=r"piezo_z reported .* after ':SOUR1:VOLT 1.000000E-02'"):
        B2900Source(transport, {"1": 2.0}, IDN).write_setpoint("1", 0.01)


@pytest.mark.parametrize("volts", [2.5, float("nan"), float("inf")])
def test_write_setpoint_outside_the_range_is_refused_before_sending(volts):
    transport = ScriptedTransport([])
    with pytest.raises(LimitError, match="refused"):
        B2900Source(transport, {"1": 2.0}, IDN).write_setpoint("1", volts)
    assert transport.sent == []


def test_read_setpoint_parses_the_setpoint():
    transport = ScriptedTransport([(":SOUR1:VOLT?", "+1.500000E-01")])
    assert B2900Source(transport, {"1": 2.0}, IDN).read_setpoint("1") == 0.15


def test_close_releases_the_transport_and_writes_nothing():
    transport = ScriptedTransport([])
    B2900Source(transport, {"1": 2.0}, IDN).close()
    assert transport.closed and transport.sent == []


def test_preset_exchange_against_the_pyvisa_sim_definition(tmp_path):
    manager = resource_manager(f"{SIM / 'b2900.yaml'}@sim")
    transport = VisaTransport(manager, "piezo_xy", "TCPIP::192.168.10.21::5025::SOCKET", AuditLog(None), 300)
    source = B2900Source(transport, {"1": 2.0, "2": 2.0}, transport.query("*IDN?"))
    source.configure()
    source.write_setpoint("1", 0.01)
    source.write_setpoint("2", -1.5)
    assert source.read_setpoint("1") == pytest.approx(0.01)
    assert source.read_setpoint("2") == pytest.approx(-1.5)
    assert transport.query(":OUTP1?") == "ON"
    source.close()
