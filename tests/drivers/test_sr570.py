import pytest

from drivers.audit import AuditLog
from drivers.sr570 import SENSITIVITIES, SERIAL_SETTINGS, SR570, parse_sensitivity
from drivers.transport import ScriptedTransport, SerialTransport
from labtools import read_audit


def test_sensitivity_table_follows_the_manual_from_1_pA_to_1_mA_per_volt():
    assert len(SENSITIVITIES) == 28
    assert SENSITIVITIES[0] == ("1 pA/V", 1e-12)
    assert SENSITIVITIES[9] == ("1 nA/V", 1e-9)
    assert SENSITIVITIES[26][0] == "500 uA/V"
    assert SENSITIVITIES[27] == ("1 mA/V", 1e-3)


@pytest.mark.parametrize("text, index", [("1 nA/V", 9), ("200pA/V", 7), ("2 µA/V", 19), ("1 mA/V", 27), ("100 uA/V", 24)])
def test_sensitivity_text_is_parsed_to_its_sens_index(text, index):
    assert parse_sensitivity(text) == index


@pytest.mark.parametrize("text", ["3 nA/V", "1 nA", "2 mA/V", "fast"])
def test_sensitivity_not_in_the_table_is_refused(text):
    with pytest.raises(ValueError, match="not an SR570 sensitivity"):
        parse_sensitivity(text)


def test_configure_sends_sensitivity_and_sense_and_records_them():
    transport = ScriptedTransport([("SENS 9", None), ("INVT 0", None)], name="amplifier")
    pauses = []
    setting = SR570(transport, pause=pauses.append).configure("1 nA/V")
    transport.assert_done()
    assert pauses == [0.1]
    assert setting.gain_volts_per_amp == pytest.approx(1e9)
    assert setting.commands == ("SENS 9", "INVT 0")
    assert setting.describe() == "SR570 at 1 nA/V (1e+09 V/A)"


def test_exchange_over_pyserial_loop_url_is_cr_lf_terminated_and_audited(tmp_path):
    audit = AuditLog(tmp_path / "audit.log")
    link = SerialTransport("amplifier", "loop://", audit, **SERIAL_SETTINGS)
    preamp = SR570(link, pause=lambda s: None)
    preamp.configure("20 nA/V", invert=True)
    assert link._serial.read(17) == b"SENS 13\r\nINVT 1\r\n"
    assert preamp.gain_volts_per_amp == pytest.approx(5e7)
    assert preamp.setting.invert
    preamp.close()
    audit.close()
    assert [(i, c) for _, i, c in read_audit(tmp_path / "audit.log")] == [("amplifier", "SENS 13"), ("amplifier", "INVT 1")]


def test_serial_settings_are_the_manuals_9600_8n2():
    assert SERIAL_SETTINGS == dict(baudrate=9600, bytesize=8, parity="N", stopbits=2, termination="\r\n")


def test_gain_before_configure_is_an_error():
    with pytest.raises(RuntimeError, match="not been configured"):
        SR570(ScriptedTransport([])).gain_volts_per_amp
