"""The Nanonis TCP programming interface, as bytes: requests packed, responses unpacked, nothing sent.

From SPECS' "TCP Protocol" document (shipped with the controller). Everything is big-endian.

- A request is a 40-byte header and a body. The header: the command name (ASCII, 32 bytes, zero-padded),
  the body's size (int32), the "send response" flag (uint16; 1: the controller answers, 0: it does not)
  and 2 zero bytes. The body: the arguments, each in its type.
- A response is a 40-byte header (the command name, 32 bytes; the body's size, int32; 4 unused bytes)
  and a body: the return values, then the error status (uint32, 0 for none), the error text's length
  (int32) and the text.
- A string in a body is its length (int32) and its bytes.

The commands nanofab uses are declared below, with their argument and return layouts (`COMMANDS`); the
driver (drivers/nanonis.py) calls them and nothing else. This module does no I/O, so that its tests can
check every byte, and the virtual controller (drivers/virtual_nanonis/) does not use it: it is written
from the document on its own, so that each checks the other.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, Sequence

HEADER_BYTES = 40
NAME_BYTES = 32
ERROR_TRAILER_BYTES = 8
"""The error status (uint32) and the error text's length (int32) at the end of every response body."""
BODY_MAX_BYTES = 1 << 20
"""The largest response body accepted: nanofab's commands answer a few dozen bytes; a size beyond this is garbage."""


class ProtocolError(ValueError):
    """Bytes that are not what the protocol says (a response too short, a size out of bounds, a wrong name)."""


@dataclass(frozen=True)
class Type:
    """A body element's type: its name in the document and its struct format (big-endian)."""

    name: str
    format: str | None
    """The struct format of a fixed-size type; None for a string (int32 length, then bytes)."""

    def pack(self, value: Any) -> bytes:
        """The value's bytes in a body."""
        if self.format is None:
            data = str(value).encode("utf-8")
            return struct.pack(">i", len(data)) + data
        return struct.pack(">" + self.format, value)

    def unpack(self, body: bytes, offset: int) -> tuple[Any, int]:
        """The value at `offset` and the offset after it; ProtocolError if the body ends before it does."""
        if self.format is None:
            (length,), offset = _unpack(">i", body, offset, "a string's length")
            if length < 0 or offset + length > len(body):
                raise ProtocolError(f"a string of {length} bytes at byte {offset} of a {len(body)}-byte body")
            return body[offset:offset + length].decode("utf-8", "replace"), offset + length
        (value,), offset = _unpack(">" + self.format, body, offset, self.name)
        return value, offset

    def exact(self, value: Any) -> Any:
        """The value as the controller receives it (a float32 rounds), for the audit log and the checks."""
        if self.format is None:
            return str(value)
        return struct.unpack(">" + self.format, struct.pack(">" + self.format, value))[0]

    def text(self, value: Any) -> str:
        """The value as the audit log writes it: enough digits to give back the very value sent."""
        if self.format == "d":
            return f"{value:+.17g}"
        if self.format == "f":
            return f"{value:+.9g}"
        return repr(value) if self.format is None else str(value)


F64 = Type("float64", "d")
F32 = Type("float32", "f")
U32 = Type("unsigned int32", "I")
I32 = Type("int32", "i")
U16 = Type("unsigned int16", "H")
STRING = Type("string", None)


def _unpack(fmt: str, body: bytes, offset: int, what: str) -> tuple[tuple, int]:
    size = struct.calcsize(fmt)
    if offset + size > len(body):
        raise ProtocolError(f"the body ends at byte {len(body)}, before {what} at byte {offset}")
    return struct.unpack_from(fmt, body, offset), offset + size


@dataclass(frozen=True)
class Command:
    """One command of the interface: its name, its arguments and its return values, each (name, Type)."""

    name: str
    arguments: tuple[tuple[str, Type], ...] = ()
    returns: tuple[tuple[str, Type], ...] = ()

    def __post_init__(self) -> None:
        if len(self.name.encode("ascii")) > NAME_BYTES:
            raise ValueError(f"a command name is at most {NAME_BYTES} bytes: {self.name!r}")

    def body(self, values: Sequence[Any]) -> bytes:
        """The request body of these argument values, in the order of `arguments`."""
        if len(values) != len(self.arguments):
            raise ValueError(f"{self.name} takes {len(self.arguments)} argument(s), given {len(values)}")
        return b"".join(kind.pack(value) for (_, kind), value in zip(self.arguments, values))

    def describe(self, values: Sequence[Any]) -> str:
        """The request as the audit log writes it: `ZCtrl.ZPosSet Z=+1.5e-09` (the values as sent)."""
        parts = [f"{name}={kind.text(kind.exact(value))}" for (name, kind), value in zip(self.arguments, values)]
        return " ".join([self.name] + parts)


XY_POS_SET = Command("FolMe.XYPosSet", (("X", F64), ("Y", F64), ("wait", U32)))
"""Move the tip to X, Y (m, absolute); wait 1: answer once the tip is there (it moves at the Follow Me speed)."""
XY_POS_GET = Command("FolMe.XYPosGet", (("wait_newest", U32),), (("X", F64), ("Y", F64)))
"""The tip's X, Y (m); wait_newest 0: the value at hand, without waiting for a new acquisition period."""
SPEED_SET = Command("FolMe.SpeedSet", (("speed", F32), ("custom", U32)))
"""The Follow Me speed (m/s); custom 1: this speed, not the scan speed."""
SPEED_GET = Command("FolMe.SpeedGet", (), (("speed", F32), ("custom", U32)))
Z_ON_OFF_GET = Command("ZCtrl.OnOffGet", (), (("on", U32),))
"""The Z controller's state in the real-time controller: 0 off, 1 on."""
Z_POS_SET = Command("ZCtrl.ZPosSet", (("Z", F32),))
"""The tip's Z (m, absolute); the Z controller must be off."""
Z_POS_GET = Command("ZCtrl.ZPosGet", (), (("Z", F32),))
Z_STATUS_GET = Command("ZCtrl.StatusGet", (), (("status", U16),))
"""The Z controller module's status: 1 off, 2 on, 3 hold, 4 switching off, 5 safe tip event, 6 withdrawing."""
CURRENT_GET = Command("Current.Get", (), (("current", F32),))
"""The tunnelling current (A)."""
BIAS_GET = Command("Bias.Get", (), (("bias", F32),))
"""The bias (V)."""

COMMANDS = (XY_POS_SET, XY_POS_GET, SPEED_SET, SPEED_GET, Z_ON_OFF_GET, Z_POS_SET, Z_POS_GET, Z_STATUS_GET,
            CURRENT_GET, BIAS_GET)
"""Every command nanofab sends. It never sends ZCtrl.OnOffSet (it never switches the feedback on or off),
ZCtrl.Withdraw, nor anything that changes the bias or the scan."""

Z_STATUS = {1: "off", 2: "on", 3: "on hold", 4: "switching off", 5: "stopped by a Safe Tip event", 6: "withdrawing"}


def request(command: Command, values: Sequence[Any] = (), send_response: bool = True) -> bytes:
    """The bytes of one request: header (name, body size, response flag, 2 zero bytes) and body."""
    body = command.body(values)
    name = command.name.encode("ascii").ljust(NAME_BYTES, b"\0")
    return name + struct.pack(">iHH", len(body), 1 if send_response else 0, 0) + body


@dataclass(frozen=True)
class Response:
    """A response's return values (in the order of the command's `returns`), its error status and text."""

    values: tuple[Any, ...]
    status: int
    error: str

    @property
    def failed(self) -> bool:
        """Did the controller report an error (a non-zero status)?"""
        return self.status != 0


def response_header(header: bytes, expected: Command) -> int:
    """The body size a response header announces; ProtocolError unless it answers `expected`."""
    if len(header) != HEADER_BYTES:
        raise ProtocolError(f"a response header is {HEADER_BYTES} bytes, got {len(header)}")
    name = header[:NAME_BYTES].rstrip(b"\0").decode("ascii", "replace")
    (size,) = struct.unpack_from(">i", header, NAME_BYTES)
    if name != expected.name:
        raise ProtocolError(f"a response to {name!r}, not to {expected.name!r}")
    if not ERROR_TRAILER_BYTES <= size <= BODY_MAX_BYTES:
        raise ProtocolError(f"a body size of {size} bytes (expected {ERROR_TRAILER_BYTES} to {BODY_MAX_BYTES})")
    return size


def response_body(body: bytes, command: Command) -> Response:
    """The return values, error status and error text of `command`'s response body.

    A controller that reports an error may leave the return values out: a body that is an error trailer
    alone, with a non-zero status, is read as that error with no values.
    """
    try:
        return _response_body(body, command)
    except ProtocolError:
        if command.returns:
            try:
                alone = _response_body(body, Command(command.name))
            except ProtocolError:
                alone = None
            if alone is not None and alone.failed:
                return alone
        raise


def _response_body(body: bytes, command: Command) -> Response:
    values = []
    offset = 0
    for _, kind in command.returns:
        value, offset = kind.unpack(body, offset)
        values.append(value)
    (status, length), offset = _unpack(">Ii", body, offset, "the error status")
    if length < 0 or offset + length != len(body):
        raise ProtocolError(f"an error text of {length} bytes where {len(body) - offset} are left")
    return Response(tuple(values), status, body[offset:].decode("utf-8", "replace").strip())
