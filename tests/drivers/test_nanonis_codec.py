"""The Nanonis codec against bytes written out by hand from the TCP protocol document (big-endian)."""

import struct

import pytest

from drivers import nanonis_protocol as p


def name32(text):
    return text.encode("ascii") + b"\0" * (32 - len(text))


def test_a_request_is_the_name_padded_to_32_bytes_the_body_size_the_response_flag_two_zero_bytes_and_the_body():
    data = p.request(p.XY_POS_SET, (1.0, -2.0, 1))
    body = bytes.fromhex("3ff0000000000000") + bytes.fromhex("c000000000000000") + b"\0\0\0\x01"  # 1.0, -2.0, 1
    assert data == name32("FolMe.XYPosSet") + b"\0\0\0\x14" + b"\0\x01" + b"\0\0" + body
    assert len(data) == 40 + 20


def test_a_request_without_a_response_clears_the_flag():
    data = p.request(p.Z_POS_SET, (1.0,), send_response=False)
    assert data[32:40] == b"\0\0\0\x04" + b"\0\0" + b"\0\0"
    assert data[40:] == b"\x3f\x80\x00\x00"  # 1.0 as a big-endian float32


def test_a_request_without_arguments_has_an_empty_body():
    assert p.request(p.CURRENT_GET) == name32("Current.Get") + b"\0\0\0\0\0\x01\0\0"


def test_the_wrong_number_of_arguments_is_refused_before_any_byte():
    with pytest.raises(ValueError, match="FolMe.XYPosSet takes 3 argument"):
        p.request(p.XY_POS_SET, (0.0, 0.0))


def test_a_response_header_gives_its_body_size_and_must_answer_the_command_sent():
    header = name32("ZCtrl.ZPosGet") + b"\0\0\0\x0c" + b"\0\0\0\0"
    assert p.response_header(header, p.Z_POS_GET) == 12
    with pytest.raises(p.ProtocolError, match="a response to 'ZCtrl.ZPosGet', not to 'Current.Get'"):
        p.response_header(header, p.CURRENT_GET)
    with pytest.raises(p.ProtocolError, match="body size of 4 bytes"):
        p.response_header(name32("ZCtrl.ZPosGet") + b"\0\0\0\x04" + b"\0" * 4, p.Z_POS_GET)
    with pytest.raises(p.ProtocolError, match="body size of -1 bytes"):
        p.response_header(name32("ZCtrl.ZPosGet") + b"\xff\xff\xff\xff" + b"\0" * 4, p.Z_POS_GET)
    with pytest.raises(p.ProtocolError, match="40 bytes"):
        p.response_header(header[:39], p.Z_POS_GET)


def test_a_response_body_is_the_values_then_the_error_status_its_text_length_and_its_text():
    body = struct.pack(">dd", 1e-7, -3e-8) + b"\0\0\0\0" + b"\0\0\0\0"
    assert p.response_body(body, p.XY_POS_GET) == p.Response((1e-7, -3e-8), 0, "")
    failed = b"\x3f\x80\x00\x00" + b"\0\0\0\x01" + b"\0\0\0\x0b" + b"Z is locked"
    response = p.response_body(failed, p.Z_POS_GET)
    assert response.failed and response.status == 1 and response.error == "Z is locked"
    assert response.values == (1.0,)


def test_an_error_without_the_return_values_is_read_as_the_error():
    body = b"\0\0\0\x02" + b"\0\0\0\x04" + b"busy"
    assert p.response_body(body, p.XY_POS_GET) == p.Response((), 2, "busy")


@pytest.mark.parametrize("body, message", [
    (b"\0\0\0\0", "before the error status"),  # a u32 value, then nothing
    (struct.pack(">f", 1.0) + b"\0\0\0\0" + b"\0\0\0\x05" + b"abc", "an error text of 5 bytes where 3 are left"),
    (struct.pack(">f", 1.0) + b"\0\0\0\0" + b"\0\0\0\0" + b"extra", "an error text of 0 bytes where 5 are left"),
])
def test_a_body_that_does_not_add_up_is_a_protocol_error(body, message):
    with pytest.raises(p.ProtocolError, match=message):
        p.response_body(body, p.Z_POS_GET if len(body) != 4 else p.Z_ON_OFF_GET)


def test_a_string_is_its_int32_length_and_its_bytes():
    assert p.STRING.pack("ab") == b"\0\0\0\x02ab"
    assert p.STRING.unpack(b"\0\0\0\x02abX", 0) == ("ab", 6)
    with pytest.raises(p.ProtocolError):
        p.STRING.unpack(b"\0\0\0\x09ab", 0)


def test_the_audit_text_of_a_request_is_the_value_sent_float32_rounding_included():
    text = p.Z_POS_SET.describe((1e-10,))
    assert text == "ZCtrl.ZPosSet Z=+1.00000001e-10"
    value = float(text.split("=")[1])
    assert struct.pack(">f", value) == struct.pack(">f", 1e-10)  # it reads back to the very float32 sent
    assert p.XY_POS_SET.describe((0.1 + 0.2, 0.0, 1)) == "FolMe.XYPosSet X=+0.30000000000000004 Y=+0 wait=1"


def test_every_command_name_fits_the_header_and_none_switches_the_feedback():
    names = [c.name for c in p.COMMANDS]
    assert all(len(n) <= 32 for n in names) and len(set(names)) == len(names)
    assert "ZCtrl.OnOffSet" not in names and "ZCtrl.Withdraw" not in names
