import socket
import threading
import time

import pytest

from drivers.audit import AuditLog
from drivers.errors import InstrumentError
from drivers.transport import (
    DryRunTransport,
    ScriptedTransport,
    SerialTransport,
    VisaTransport,
    check_errors,
    check_identity,
    query_float,
    resource_manager,
)
from labtools import SIM, read_audit

B2900_SIM = f"{SIM / 'b2900.yaml'}@sim"
B2900_ADDRESS = "TCPIP::192.168.10.21::5025::SOCKET"


def test_query_float_names_instrument_and_command_on_a_garbled_reply():
    transport = ScriptedTransport([(":SOUR1:VOLT?", "#garbage")], name="piezo_z")
    with pytest.raises(InstrumentError, match=r"piezo_z: garbled reply '#garbage' to ':SOUR1:VOLT\?'"):
        query_float(transport, ":SOUR1:VOLT?")


def test_identity_mismatch_is_refused_naming_what_answered():
    transport = ScriptedTransport([("*IDN?", "Keysight Technologies,34461A,MY1,A.01")], name="dmm")
    with pytest.raises(InstrumentError, match=r"dmm: \*IDN\? answered '.*34461A.*', which does not contain '34465A'"):
        check_identity(transport, "34465A")


def test_identity_is_matched_case_insensitively():
    transport = ScriptedTransport([("*IDN?", "KEYSIGHT TECHNOLOGIES,B2962A,MY1,3.4\n")])
    assert check_identity(transport, "b2962a") == "KEYSIGHT TECHNOLOGIES,B2962A,MY1,3.4"


def test_error_queue_is_read_until_empty_and_reported_with_the_command():
    transport = ScriptedTransport([
        (":SYST:ERR?", '-222,"Data out of range"'),
        (":SYST:ERR?", '-113,"Undefined header"'),
        (":SYST:ERR?", '+0,"No error"'),
    ], name="piezo_xy")
    with pytest.raises(InstrumentError) as info:
        check_errors(transport, after=":SOUR1:VOLT 5")
    assert str(info.value).startswith(
        """piezo_xy reported -222,"Data out of range"; -113,"Undefined header" after ':SOUR1:VOLT 5'"""
    )
    transport.assert_done()


def test_empty_error_queue_passes_with_one_query():
    transport = ScriptedTransport([(":SYST:ERR?", '+0,"No error"')])
    check_errors(transport)
    transport.assert_done()


def test_garbled_error_queue_reply_is_an_instrument_error():
    transport = ScriptedTransport([(":SYST:ERR?", "\x15?")], name="dmm")
    with pytest.raises(InstrumentError, match=r"dmm: garbled reply .* to ':SYST:ERR\?'"):
        check_errors(transport)


def test_error_queue_that_never_empties_is_reported():
    transport = ScriptedTransport([(":SYST:ERR?", '-350,"Queue overflow"')] * 32)
    with pytest.raises(InstrumentError, match="did not empty"):
        check_errors(transport)


def test_dry_run_sends_nothing_audits_everything_and_echoes_settings(tmp_path):
    audit = AuditLog(tmp_path / "audit.log")
    transport = DryRunTransport("piezo_z", audit, {"*IDN?": "B2961A (dry run)"})
    transport.write(":SOUR1:VOLT 1.000000E-02")
    assert transport.query(":SOUR1:VOLT?") == "1.000000E-02"
    assert transport.query("*IDN?") == "B2961A (dry run)"
    assert transport.query(":SYST:ERR?") == '+0,"No error"'
    assert transport.query(":OUTP1?") == "0"
    audit.close()
    rows = read_audit(tmp_path / "audit.log")
    assert [(i, c) for _, i, c in rows] == [
        ("piezo_z (dry run)", ":SOUR1:VOLT 1.000000E-02"),
        ("piezo_z (dry run)", ":SOUR1:VOLT?"),
        ("piezo_z (dry run)", "*IDN?"),
        ("piezo_z (dry run)", ":SYST:ERR?"),
        ("piezo_z (dry run)", ":OUTP1?"),
    ]


def test_scripted_transport_refuses_a_command_off_the_script():
    transport = ScriptedTransport([("*CLS", None)])
    with pytest.raises(AssertionError, match="the script expected"):
        transport.write("*RST")


def test_visa_transport_audits_every_command_with_a_timestamp(tmp_path):
    audit = AuditLog(tmp_path / "audit.log")
    transport = VisaTransport(resource_manager(B2900_SIM), "piezo_xy", B2900_ADDRESS, audit, timeout_ms=300)
    assert "B2962A" in transport.query("*IDN?")
    transport.write(":SOUR1:VOLT 2.500000E-01")
    assert query_float(transport, ":SOUR1:VOLT?") == 0.25
    transport.close()
    transport.close()  # idempotent
    audit.close()
    rows = read_audit(tmp_path / "audit.log")
    assert [c for _, _, c in rows] == ["*IDN?", ":SOUR1:VOLT 2.500000E-01", ":SOUR1:VOLT?"]
    assert all(i == "piezo_xy" and "T" in t for t, i, _ in rows)


def test_unknown_visa_backend_is_a_clear_error():
    with pytest.raises(InstrumentError, match="cannot load the VISA backend '@nonesuch'.*visa_backend"):
        resource_manager("@nonesuch")


def test_refused_connection_names_the_instrument_and_its_address():
    probe = socket.create_server(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nobody listens there now
    address = f"TCPIP::127.0.0.1::{port}::SOCKET"
    transport = VisaTransport(resource_manager("@py"), "dmm", address, AuditLog(None), timeout_ms=200)
    try:
        with pytest.raises(InstrumentError, match=rf"dmm: {address} refused the connection \(at '\*IDN\?'\)"):
            transport.query("*IDN?")
    finally:
        transport.close()


class SilentThenLateServer:
    """A loopback server: the first query is answered `late_s` late, every later one at once."""

    def __init__(self, late_s):
        self.late_s = late_s
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.listener.settimeout(2.0)
        self.port = self.listener.getsockname()[1]
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        try:
            connection, _ = self.listener.accept()
        except OSError:
            return
        connection.settimeout(2.0)
        with connection:
            buffer, first = b"", True
            try:
                while True:
                    chunk = connection.recv(1024)
                    if not chunk:
                        return
                    buffer += chunk
                    while b"\n" in buffer:
                        line, buffer = buffer.split(b"\n", 1)
                        if first:
                            time.sleep(self.late_s)
                            first = False
                        connection.sendall(b"reply to " + line + b"\n")
            except OSError:
                return

    def close(self):
        self.listener.close()
        self.thread.join(timeout=2.0)


def test_timeout_names_instrument_command_and_time_and_the_late_reply_is_discarded():
    server = SilentThenLateServer(late_s=0.25)
    manager = resource_manager("@py")
    transport = VisaTransport(manager, "dmm", f"TCPIP::127.0.0.1::{server.port}::SOCKET", AuditLog(None), timeout_ms=100)
    try:
        with pytest.raises(InstrumentError, match=r"dmm: no reply to 'READ\?' within 100 ms .*not hung"):
            transport.query("READ?")
        time.sleep(0.2)  # the late reply arrives
        assert transport.query("*IDN?") == "reply to *IDN?"
    finally:
        transport.close()
        server.close()


def test_serial_transport_sends_cr_lf_terminated_commands_on_loop(tmp_path):
    audit = AuditLog(tmp_path / "audit.log")
    transport = SerialTransport("amplifier", "loop://", audit)
    transport.write("SENS 9")
    assert transport._serial.read(8) == b"SENS 9\r\n"
    with pytest.raises(InstrumentError, match="listens only"):
        transport.query("*IDN?")
    transport.close()
    audit.close()
    assert [c for _, _, c in read_audit(tmp_path / "audit.log")] == ["SENS 9"]


def test_serial_port_that_cannot_be_opened_names_it():
    with pytest.raises(InstrumentError, match=r"amplifier: cannot open serial port /dev/nonexistent-tty"):
        SerialTransport("amplifier", "/dev/nonexistent-tty", AuditLog(None))
