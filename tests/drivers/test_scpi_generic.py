import pytest

from drivers.audit import AuditLog
from drivers.errors import InstrumentError, LimitError
from drivers.scpi_generic import DmmCommands, GenericDmm, GenericSource, SourceCommands
from drivers.transport import ScriptedTransport, VisaTransport, check_identity, resource_manager
from labtools import SIM

SOURCE = SourceCommands(
    set_volts="VSET{channel} {volts:f}", get_volts="VSET{channel}?", setup=("REMOTE",),
    output_on="OUT{channel} 1", error_query="ERR?",
)
DMM = DmmCommands(read_volts="MEAS:VOLT?", setup=("FUNC DCV", "RANGE {range}", "NPLC {nplc}"))


def test_source_setup_then_each_output_on_each_checked():
    transport = ScriptedTransport([
        ("REMOTE", None), ("ERR?", "0,No error"),
        ("OUT1 1", None), ("ERR?", "0,No error"),
        ("OUT2 1", None), ("ERR?", "0,No error"),
    ])
    GenericSource(transport, SOURCE, {"1": 5.0, "2": 5.0}).configure()
    transport.assert_done()


def test_source_write_fills_the_template_and_reads_the_error_queue():
    transport = ScriptedTransport([("VSET2 -0.250000", None), ("ERR?", "-100,Command error"), ("ERR?", "0,No error")],
                                  name="aux")
    with pytest.raises(InstrumentError, match="aux reported -100,Command error after 'VSET2 -0.250000'"):
        GenericSource(transport, SOURCE, {"2": 5.0}).write_voltage("2", -0.25)


def test_source_without_error_query_sends_only_the_write():
    commands = SourceCommands(set_volts="V{channel}={volts:.3f}", get_volts="V{channel}?")
    transport = ScriptedTransport([("Va=1.500", None)])
    GenericSource(transport, commands, {"a": 2.0}).write_voltage("a", 1.5)
    transport.assert_done()


def test_source_refuses_a_value_beyond_its_limits_before_sending():
    transport = ScriptedTransport([])
    with pytest.raises(LimitError):
        GenericSource(transport, SOURCE, {"1": 1.0}).write_voltage("1", 1.5)
    assert transport.sent == []


def test_dmm_setup_fills_range_and_nplc():
    transport = ScriptedTransport([("FUNC DCV", None), ("RANGE AUTO", None), ("NPLC 10", None), ("MEAS:VOLT?", "0.25")])
    dmm = GenericDmm(transport, DMM, nplc=10.0, range_volts=None)
    dmm.configure()
    assert dmm.read_volts() == 0.25


def test_dmm_overload_reading_is_an_amplifier_overload_error():
    transport = ScriptedTransport([("MEAS:VOLT?", "9.9E37")], name="aux_dmm")
    with pytest.raises(InstrumentError, match="aux_dmm: amplifier overload"):
        GenericDmm(transport, DMM, 1.0, 10.0).read_volts()


def test_templates_against_the_pyvisa_sim_definitions():
    manager = resource_manager(f"{SIM / 'generic_scpi.yaml'}@sim")
    source_link = VisaTransport(manager, "aux", "TCPIP::192.168.10.31::5025::SOCKET", AuditLog(None), 300)
    dmm_link = VisaTransport(manager, "aux_dmm", "TCPIP::192.168.10.32::5025::SOCKET", AuditLog(None), 300)
    check_identity(source_link, "VS-2")
    check_identity(dmm_link, "DV-1")
    commands = SourceCommands(set_volts="VSET{channel} {volts:f}", get_volts="VSET{channel}?", setup=("REMOTE",),
                              output_on="OUT{channel} 1", error_query="ERR?")
    source = GenericSource(source_link, commands, {"1": 5.0, "2": 5.0})
    source.configure()
    source.write_voltage("2", 0.75)
    assert source.read_voltage("2") == pytest.approx(0.75)
    assert source.read_voltage("1") == 0.0
    dmm = GenericDmm(dmm_link, DMM, nplc=1.0, range_volts=10.0)
    dmm.configure()
    assert dmm.read_volts() == 0.5
    source.close()
    dmm.close()
