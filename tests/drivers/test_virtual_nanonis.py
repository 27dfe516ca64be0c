"""The virtual Nanonis controller on the wire: raw requests as the protocol document writes them."""

import socket
import struct

import pytest

from drivers.virtual_nanonis import VirtualNanonis


def exchange(port, name, body=b"", respond=True, timeout=1.0):
    """One raw request; the (name, body) of the response, or None if none came within `timeout`."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
        sock.sendall(name.encode().ljust(32, b"\0") + struct.pack(">iHH", len(body), 1 if respond else 0, 0) + body)
        try:
            header = sock.recv(40)
        except socket.timeout:
            return None
        if not header:
            return None
        size = struct.unpack(">i", header[32:36])[0]
        data = b""
        while len(data) < size:
            data += sock.recv(size - len(data))
        return header[:32].rstrip(b"\0").decode(), data


@pytest.fixture
def controller():
    with VirtualNanonis(origin_m=(1e-7, 2e-7, 3e-8)).start() as running:
        yield running


def test_a_get_answers_its_values_then_a_zero_error_status_and_an_empty_text(controller):
    name, body = exchange(controller.port, "FolMe.XYPosGet", struct.pack(">I", 0))
    assert name == "FolMe.XYPosGet"
    assert body == struct.pack(">dd", 1e-7, 2e-7) + struct.pack(">Ii", 0, 0)


def test_a_set_moves_the_tip_and_the_junction_by_its_offset_from_the_origin(controller):
    exchange(controller.port, "ZCtrl.ZPosSet", struct.pack(">f", 3e-8 + 1e-10))
    assert controller.offset_angstrom[2] == pytest.approx(1.0, abs=1e-4)
    _, body = exchange(controller.port, "ZCtrl.ZPosGet")
    assert struct.unpack(">f", body[:4])[0] == pytest.approx(3.01e-8, rel=1e-6)


def test_an_unknown_command_and_a_z_move_under_feedback_answer_a_nonzero_status_with_a_text(controller):
    _, body = exchange(controller.port, "Scan.Action", b"\0" * 6)
    assert struct.unpack(">I", body[:4])[0] == 1 and b"Unknown command Scan.Action" in body
    controller.switch_z_controller(True)
    _, body = exchange(controller.port, "ZCtrl.ZPosSet", struct.pack(">f", 0.0))
    status, length = struct.unpack(">Ii", body[:8])
    assert status == 1 and body[8:].decode() == "Z-Controller is on. Switch it off to set the Z position"
    assert length == len(body) - 8


def test_a_request_without_the_response_flag_is_run_and_not_answered(controller):
    assert exchange(controller.port, "FolMe.XYPosSet", struct.pack(">ddI", 1e-7, 2e-7 + 3e-11, 0),
                    respond=False, timeout=0.2) is None
    assert controller.offset_angstrom[1] == pytest.approx(0.3)


def test_the_faults_strike_as_armed(controller):
    controller.inject("timeout")
    assert exchange(controller.port, "Current.Get", timeout=0.2) is None
    controller.inject("drop")
    assert exchange(controller.port, "Current.Get") is None
    controller.inject("error", message="no way")
    _, body = exchange(controller.port, "FolMe.SpeedSet", struct.pack(">fI", 1e-9, 1))
    assert body == struct.pack(">Ii", 1, 6) + b"no way"
    controller.inject("z_on")
    exchange(controller.port, "Current.Get")
    assert controller.z_controller_on
    assert [name for name, _ in controller.received] == ["Current.Get"] * 2 + ["FolMe.SpeedSet", "Current.Get"]
