"""Transports: how a driver's commands reach an instrument, and what comes back.

A driver takes a transport, so a test can script the exchange. Every transport appends each command
it sends to the audit log before sending it. VISA errors, timeouts and garbled replies become
`InstrumentError`s naming the instrument and the command.
"""

from __future__ import annotations

import logging
import re
import socket
from typing import Iterable, Mapping, Protocol

from drivers.audit import AuditLog
from drivers.errors import InstrumentError

log = logging.getLogger(__name__)

IDENTITY_QUERY = "*IDN?"
ERROR_QUERY = ":SYST:ERR?"  # SCPI-99: the oldest entry of the error queue, `+0,"No error"` when empty
ERROR_QUEUE_MAX = 32
LATE_REPLY_WAIT_MS = 50
"""After a timeout, how long the next query first waits for the late reply, to throw it away."""

_ERROR_ENTRY = re.compile(r"^\s*([+-]?\d+)\s*(?:,|$)")


class Transport(Protocol):
    """A line-oriented connection to one instrument."""

    name: str

    def write(self, command: str) -> None:
        """Send one command."""

    def query(self, command: str) -> str:
        """Send one command and return the instrument's reply, without termination."""

    def close(self) -> None:
        """Release the connection (idempotent)."""


def query_float(transport: Transport, command: str) -> float:
    """A query whose reply is one number; anything else is an InstrumentError."""
    reply = transport.query(command)
    try:
        return float(reply.strip())
    except ValueError:
        raise InstrumentError(
            f"{transport.name}: garbled reply {reply!r} to {command!r} (expected a number); "
            "check the instrument and the termination settings"
        ) from None


def check_identity(transport: Transport, expected: str) -> str:
    """Ask *IDN? and refuse an instrument whose identity does not contain `expected`."""
    identity = transport.query(IDENTITY_QUERY).strip()
    if expected.lower() not in identity.lower():
        raise InstrumentError(
            f"{transport.name}: *IDN? answered {identity!r}, which does not contain {expected!r}; "
            "check the address and expected_idn in the station file"
        )
    return identity


def check_errors(transport: Transport, after: str = "", query: str = ERROR_QUERY) -> None:
    """Read the error queue until it is empty; raise InstrumentError naming what it held and `after`."""
    entries = []
    for _ in range(ERROR_QUEUE_MAX):
        reply = transport.query(query).strip()
        match = _ERROR_ENTRY.match(reply)
        if match is None:
            raise InstrumentError(
                f"{transport.name}: garbled reply {reply!r} to {query!r}; check the instrument and the termination settings"
            )
        if int(match.group(1)) == 0:
            break
        entries.append(reply)
    else:
        entries.append(f"(and more: the queue did not empty after {ERROR_QUEUE_MAX} reads)")
    if entries:
        where = f" after {after!r}" if after else ""
        raise InstrumentError(
            f"{transport.name} reported {'; '.join(entries)}{where}; check the command and the instrument's state"
        )


def resource_manager(backend: str):
    """A pyvisa ResourceManager for the station's backend ("@py" is pyvisa-py)."""
    import pyvisa

    try:
        return pyvisa.ResourceManager(backend)
    except Exception as exc:  # pyvisa raises ValueError, OSError or its own errors for a bad backend
        raise InstrumentError(
            f"cannot load the VISA backend {backend!r} ({exc}); name another with visa_backend in the station file"
        ) from None


class VisaTransport:
    """A pyvisa resource; every command is audited, every failure names the instrument and the command."""

    def __init__(
        self,
        manager,
        name: str,
        address: str,
        audit: AuditLog,
        timeout_ms: int = 2000,
        read_termination: str = "\n",
        write_termination: str = "\n",
    ):
        import pyvisa

        self.name = name
        self.address = address
        self.audit = audit
        self.timeout_ms = timeout_ms
        self._visa = pyvisa
        self._late_reply_possible = False
        try:
            self._resource = manager.open_resource(
                address,
                read_termination=read_termination,
                write_termination=write_termination,
                timeout=timeout_ms,
                open_timeout=timeout_ms,
            )
        except Exception as exc:
            raise InstrumentError(
                f"{name}: cannot open {address} ({exc}); check the address and that the instrument is on and reachable"
            ) from None
        if address.upper().endswith("::SOCKET"):
            _set_nodelay(self._resource, name)

    def write(self, command: str) -> None:
        self.audit.record(self.name, command)
        try:
            self._resource.write(command)
        except Exception as exc:
            raise self._error(command, exc) from None

    def query(self, command: str) -> str:
        if self._late_reply_possible:
            self._discard_late_reply()
        self.audit.record(self.name, command)
        try:
            self._resource.write(command)
            return self._resource.read()
        except BaseException as exc:  # Ctrl-C too: the reply may still come, and must not answer the next query
            self._late_reply_possible = True
            if isinstance(exc, Exception):
                raise self._error(command, exc) from None
            raise

    def _discard_late_reply(self) -> None:
        self._late_reply_possible = False
        try:
            self._resource.timeout = LATE_REPLY_WAIT_MS
            late = self._resource.read()
            log.warning("%s: discarded a late reply %r", self.name, late)
        except Exception:
            pass
        finally:
            try:
                self._resource.timeout = self.timeout_ms
            except Exception:
                pass

    def _error(self, command: str, exc: Exception) -> InstrumentError:
        errors = self._visa.errors
        if isinstance(exc, errors.VisaIOError) and exc.error_code == self._visa.constants.StatusCode.error_timeout:
            return InstrumentError(
                f"{self.name}: no reply to {command!r} within {self.timeout_ms} ms ({self.address}); "
                "check that the instrument is on, connected and not hung"
            )
        if isinstance(exc, ConnectionRefusedError):
            return InstrumentError(
                f"{self.name}: {self.address} refused the connection (at {command!r}); "
                "check the address and that the instrument is on"
            )
        if isinstance(exc, UnicodeDecodeError):
            return InstrumentError(
                f"{self.name}: garbled reply to {command!r} (not text); check the termination settings and the cable"
            )
        return InstrumentError(
            f"{self.name}: lost the connection at {command!r} ({exc.__class__.__name__}: {exc}); "
            "check the cable and the instrument"
        )

    def close(self) -> None:
        resource, self._resource = getattr(self, "_resource", None), None
        if resource is not None:
            try:
                resource.close()
            except Exception as exc:
                log.debug("%s: error on close ignored (%s)", self.name, exc)


def _set_nodelay(resource, name: str) -> None:
    """TCP_NODELAY on a raw socket resource: a query right after a write would otherwise wait for the
    instrument's delayed ACK (Nagle), some 40 ms per exchange."""
    import pyvisa

    try:
        resource.set_visa_attribute(pyvisa.constants.ResourceAttribute.tcpip_nodelay, True)
        return
    except Exception:
        pass
    # pyvisa-py 0.7-0.8 routes this attribute's setter to a stub that refuses it; set it on its socket.
    try:
        sock = resource.visalib.sessions[resource.session].interface
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    except Exception:
        log.debug("%s: could not set TCP_NODELAY; each query after a write may wait for a delayed ACK", name)


class SerialTransport:
    """A listen-only RS-232 link (pyserial; a device path or a URL such as loop:// or socket://)."""

    def __init__(
        self,
        name: str,
        port: str,
        audit: AuditLog,
        baudrate: int = 9600,
        bytesize: int = 8,
        parity: str = "N",
        stopbits: float = 2,
        termination: str = "\r\n",
        write_timeout_s: float = 1.0,
    ):
        import serial

        self.name = name
        self.port = port
        self.audit = audit
        self.termination = termination
        try:
            self._serial = serial.serial_for_url(
                port, baudrate=baudrate, bytesize=bytesize, parity=parity, stopbits=stopbits,
                timeout=write_timeout_s, write_timeout=write_timeout_s,
            )
        except (serial.SerialException, ValueError, OSError) as exc:
            raise InstrumentError(f"{name}: cannot open serial port {port} ({exc}); check the port in the station file") from None

    def write(self, command: str) -> None:
        self.audit.record(self.name, command)
        try:
            self._serial.write((command + self.termination).encode("ascii"))
            self._serial.flush()
        except Exception as exc:
            raise InstrumentError(f"{self.name}: could not send {command!r} on {self.port} ({exc}); check the cable") from None

    def query(self, command: str) -> str:
        raise InstrumentError(f"{self.name}: listens only, it cannot answer {command!r}")

    def close(self) -> None:
        port, self._serial = getattr(self, "_serial", None), None
        if port is not None:
            port.close()


class DryRunTransport:
    """`--dry-run`: logs and audits every command it would send, sends none; queries get plausible replies.

    A query `HEADER?` answers the value last written with `HEADER value`, else `replies[query]`, else "0".
    """

    def __init__(self, name: str, audit: AuditLog, replies: Mapping[str, str] | None = None):
        self.name = name
        self.audit = audit
        self.replies = {IDENTITY_QUERY: f"{name} (dry run)", ERROR_QUERY: '+0,"No error"', **(replies or {})}
        self.sent: list[str] = []
        self._state: dict[str, str] = {}

    def _send(self, command: str) -> None:
        self.audit.record(f"{self.name} (dry run)", command)
        self.sent.append(command)
        log.info("dry run, not sent to %s: %s", self.name, command)

    def write(self, command: str) -> None:
        self._send(command)
        header, _, value = command.strip().partition(" ")
        if value:
            self._state[header.upper()] = value

    def query(self, command: str) -> str:
        self._send(command)
        if command in self.replies:
            return self.replies[command]
        return self._state.get(command.strip().rstrip("?").upper(), "0")

    def close(self) -> None:
        pass


class ScriptedTransport:
    """For tests: plays an expected exchange of (command, reply) pairs; reply None for a write.

    A reply that is an exception is raised instead of answered. Any other command is an AssertionError.
    """

    def __init__(self, exchange: Iterable[tuple[str, object]], name: str = "scripted"):
        self.name = name
        self.exchange = list(exchange)
        self.sent: list[str] = []
        self.closed = False

    def _next(self, command: str, is_query: bool):
        self.sent.append(command)
        assert self.exchange, f"unexpected {command!r}: the script has ended"
        expected, reply = self.exchange.pop(0)
        assert command == expected, f"sent {command!r}, the script expected {expected!r}"
        if isinstance(reply, BaseException):
            raise reply
        assert (reply is not None) == is_query, f"{command!r}: {'query' if is_query else 'write'} not in the script"
        return reply

    def write(self, command: str) -> None:
        self._next(command, is_query=False)

    def query(self, command: str) -> str:
        return self._next(command, is_query=True)

    def close(self) -> None:
        self.closed = True

    def assert_done(self) -> None:
        assert not self.exchange, f"not sent: {[c for c, _ in self.exchange]}"
