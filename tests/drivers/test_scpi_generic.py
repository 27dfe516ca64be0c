import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.audit import AuditLog
from drivers.errors import InstrumentError, LimitError
from drivers.safety import ChannelLimits
from drivers.scpi_generic import (
    DmmCommands,
    GenericDmm,
    GenericSource,
    SourceCommands,
    render_set_volts,
    set_volts_problem,
)
from drivers.transport import ScriptedTransport, VisaTransport, check_identity, resource_manager
from labtools import SIM

SOURCE = SourceCommands(
    set_volts="VSET{channel} {volts:f}", get_volts="VSET{channel}?", setup=("REMOTE",),
    output_on="OUT{channel} 1", error_query="ERR?",
)
DMM = DmmCommands(read_volts="MEAS:VOLT?", setup=("FUNC DCV", "RANGE {range}", "NPLC {nplc}"))
RESOLUTION = 1e-5  # ChannelLimits.resolution of a 0.01 V max step


def source(transport, commands=SOURCE, limits=None):
    limits = limits or {"1": 5.0, "2": 5.0}
    return GenericSource(transport, commands, limits, {channel: RESOLUTION for channel in limits})


def test_source_setup_then_each_output_on_each_checked():
    transport = ScriptedTransport([
        ("REMOTE", None), ("ERR?", "0,No error"),
        ("OUT1 1", None), ("ERR?", "0,No error"),
        ("OUT2 1", None), ("ERR?", "0,No error"),
    ])
    source(transport).configure()
    transport.assert_done()


def test_source_write_fills_the_template_and_reads_the_error_queue():
    transport = ScriptedTransport([("VSET2 -0.250000", None), ("ERR?", "-100,Command error"), ("ERR?", "0,No error")],
                                  name="aux")
    with pytest.raises(InstrumentError, match="aux reported -100,Command error after 'VSET2 -0.250000'"):
        source(transport, limits={"2": 5.0}).write_setpoint("2", -0.25)


def test_source_without_error_query_sends_only_the_write():
    commands = SourceCommands(set_volts="V{channel}={volts:.3f}", get_volts="V{channel}?")
    transport = ScriptedTransport([("Va=1.500", None)])
    source(transport, commands, {"a": 2.0}).write_setpoint("a", 1.5)
    transport.assert_done()


def test_source_refuses_a_value_beyond_its_limits_before_sending():
    transport = ScriptedTransport([])
    with pytest.raises(LimitError):
        source(transport, limits={"1": 1.0}).write_setpoint("1", 1.5)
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
    generic = source(source_link, commands)
    generic.configure()
    generic.write_setpoint("2", 0.75)
    assert generic.read_setpoint("2") == pytest.approx(0.75)
    assert generic.read_setpoint("1") == 0.0
    dmm = GenericDmm(dmm_link, DMM, nplc=1.0, range_volts=10.0)
    dmm.configure()
    assert dmm.read_volts() == 0.5
    generic.close()
    dmm.close()


# --- the text sent must say the level checked


def test_a_write_unconfirmed_sends_the_write_alone():
    transport = ScriptedTransport([("VSET2 -0.250000", None)])
    source(transport, limits={"2": 5.0}).write_setpoint("2", -0.25, confirm=False)
    transport.assert_done()


@pytest.mark.parametrize("template, volts, sent, level", [
    ("VSET{channel} {volts:f}", 0.0125, "VSET1 0.012500", 0.0125),
    (":SOUR{channel}:VOLT {volts:.1f}", 0.0125, ":SOUR1:VOLT 0.0", 0.0),
    (":SOUR{channel}:VOLT {volts:.6f}E3", 0.015, ":SOUR1:VOLT 0.015000E3", 15.0),  # the exponent is read with it
    ("V{volts:.3e}", -0.5, "V-5.000e-01", -0.5),
    ("CH{channel}{volts:f}", 0.5, "CH10.500000", 10.5),  # the channel's digit runs into the number
    ("V {volts:f} mV", 2.0, "V 2.000000 mV", 2e-3),  # a SCPI suffix multiplier
    ("V {volts:f}UV", 2.0, "V 2.000000UV", 2e-6),
    ("V {volts:>12.4f};OUTP ON", 1.5, "V       1.5000;OUTP ON", 1.5),  # padding, then another command
    ("V{volts!r}X", 1e-07, "V1e-07X", 1e-07),  # repr, and a terminating letter that is not a unit
    ("VOLTE{volts}", 0.25, "VOLTE0.25", 0.25),  # a header ending in E is no exponent
])
def test_the_level_is_read_back_from_the_text_as_an_instrument_reads_it(template, volts, sent, level):
    assert render_set_volts(template, "1", volts) == (sent, pytest.approx(level))


@pytest.mark.parametrize("template, volts, reason", [
    ("V -{volts:f}", -0.5, "'--0.500000', which is not a number"),
    ("V {volts:%}", 0.5, "'50.000000%', which is not a number"),
    ("V 1E{volts}", 0.5, "'1E0.5', which is not a number"),
    ("V {volts:f}-1", 0.5, "'0.500000-1', which is not a number"),
    ("V {volts:f} M", 0.5, "'M' after the number reads as a unit or multiplier"),
    ("V {channel}", 0.5, "has no {volts} field"),
    ("V {volts:f};V {volts:f}", 0.5, "{volts} appears more than once"),
])
def test_text_that_holds_no_readable_level_is_refused_with_the_reason(template, volts, reason):
    with pytest.raises(ValueError) as info:
        render_set_volts(template, "1", volts)
    assert reason in str(info.value)


@pytest.mark.parametrize("template", [":SOUR{channel}:VOLT {volts:.1f}", ":SOUR{channel}:VOLT {volts:.6f}E3",
                                      "V {volts:.3f}", "V {volts:f} mV"])
def test_a_write_whose_text_would_say_another_level_is_refused_and_nothing_is_sent(template):
    transport = ScriptedTransport([])
    commands = SourceCommands(set_volts=template, get_volts="V?", error_query="ERR?")
    with pytest.raises(LimitError, match=r"refused to send .* for \+0\.0155 V on channel 1: it reads as .*nothing was sent"):
        source(transport, commands, {"1": 2.0}).write_setpoint("1", 0.0155)
    assert transport.sent == []


def test_a_write_whose_text_holds_no_number_is_refused_and_nothing_is_sent():
    transport = ScriptedTransport([])
    commands = SourceCommands(set_volts="V -{volts:f}", get_volts="V?")
    with pytest.raises(LimitError, match="not a number; nothing was sent"):
        source(transport, commands, {"1": 2.0}).write_setpoint("1", -0.5)
    assert transport.sent == []


LIMITS = ChannelLimits(-0.5, 4.0, max_step=0.01, max_slew_per_s=1.0)
_spec = st.tuples(
    st.sampled_from(["", "+", " "]), st.sampled_from(["", "8", ">12", "010"]),
    st.sampled_from(["", ".0", ".1", ".2", ".3", ".4", ".5", ".6", ".9"]), st.sampled_from(["", "f", "e", "g", "E"]),
).map(lambda parts: ":" + "".join(parts) if any(parts) else "")
_template = st.tuples(
    st.sampled_from(["VOLT ", ":SOUR{channel}:VOLT ", "V", "CH{channel}", "APPL {channel},"]),
    _spec, st.sampled_from(["", "E3", "e-3", " V", "mV", " MV", ";OUTP ON", ",(@{channel})", "0", "X"]),
).map(lambda parts: parts[0] + "{volts" + parts[1] + "}" + parts[2])


@settings(max_examples=150, deadline=None, database=None)
@given(template=_template, levels=st.lists(st.floats(LIMITS.minimum, LIMITS.maximum), min_size=1, max_size=20))
def test_a_template_accepted_over_the_range_sends_every_level_of_the_range_within_the_resolution(template, levels):
    if set_volts_problem(template, "1", LIMITS) is not None:
        return
    for volts in levels:
        _, sent = render_set_volts(template, "1", volts)
        assert abs(sent - volts) <= LIMITS.resolution, (template, volts, sent)
