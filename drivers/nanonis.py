"""A Nanonis SPM controller (SPECS) through its TCP programming interface: the tip's offsets and the current.

One controller is the whole station: it positions the tip (`FolMe.XYPosSet`, `ZCtrl.ZPosSet`) and reads the
tunnelling current (`Current.Get`). At connect nanofab reads where the tip is, X, Y and Z: that is the origin,
where the operator bonded the molecule, and every setpoint is an offset from it, in metres, so that the
envelope's zero is the origin and every return to zero (drivers/safety.py) is the return to it.

What it refuses and never does:
- it works only with the Z controller off: at connect it refuses to start while it is on (or its module is
  not plainly off), and before every Z move it asks again (`ZCtrl.OnOffGet`); the Z controller switched on
  behind its back is an instrument fault, and Z is then never written again (the feedback has moved it).
- it never switches the feedback on or off (no `ZCtrl.OnOffSet`), never withdraws, never changes the bias.
- it sets the Follow Me speed to the axes' lateral slew limit (`FolMe.SpeedSet`), and sets back the speed
  it found when it closes.

Every request is written to the audit log as the codec describes it (drivers/nanonis_protocol.py), the
values as sent. A non-zero error status is an InstrumentError with the controller's own text. A timeout or a
lost connection closes the socket (a late reply must never answer a later request); the next request
connects again, so that the return to the origin can still be made on a controller that dropped one
connection. A dry run connects to nothing and answers every request from what it was last sent.
"""

from __future__ import annotations

import logging
import math
import socket
from dataclasses import dataclass
from typing import Any, Mapping

from drivers import nanonis_protocol as protocol
from drivers.audit import AuditLog
from drivers.errors import InstrumentError
from drivers.nanonis_protocol import Command, ProtocolError
from drivers.registry import ConfigField, ControllerDriver
from drivers.safety import ChannelLimits
from drivers.units import METRES

log = logging.getLogger(__name__)

NAME = "nanonis"
CHANNELS = ("X", "Y", "Z")
"""The envelope's channels: the controller's own names of the axes x, y and z."""
DEFAULT_PORT = 6501
DEFAULT_TIMEOUT_MS = 2000
AT_ORIGIN_M = 1e-12
"""How close to the origin (0.01 Å on each axis) the tip must read back to be said to be at it."""


@dataclass(frozen=True)
class NanonisConfig:
    """Where the controller's TCP programming interface listens, and how long a reply may take."""

    host: str
    port: int = DEFAULT_PORT
    timeout_ms: int = DEFAULT_TIMEOUT_MS

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"


class ControllerError(InstrumentError):
    """The controller answered with a non-zero error status."""


class ZControllerOnError(InstrumentError):
    """The Z controller is on, where nanofab needs it off."""


# --- links: how requests reach the controller


class TcpLink:
    """One TCP connection to the programming interface; each request audited, each failure closes it."""

    def __init__(self, config: NanonisConfig, audit: AuditLog, name: str = NAME):
        self.config = config
        self.audit = audit
        self.name = name
        self.timeout_s = config.timeout_ms / 1000.0
        self._socket: socket.socket | None = None
        self._connections = 0

    def _connect(self) -> socket.socket:
        try:
            sock = socket.create_connection((self.config.host, self.config.port), timeout=self.timeout_s)
        except OSError as exc:
            raise InstrumentError(
                f"{self.name}: cannot connect to {self.config.address} ({exc.strerror or exc}); check that the "
                "controller software runs and that its TCP Programming Interface listens on that port"
            ) from None
        sock.settimeout(self.timeout_s)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._connections += 1
        if self._connections > 1:
            log.warning("%s: connected again to %s", self.name, self.config.address)
        return sock

    def call(self, command: Command, values: tuple = (), respond: bool = True) -> tuple:
        """Send one request; its return values (none when `respond` is False). InstrumentError on any failure."""
        data = protocol.request(command, values, send_response=respond)
        if self._socket is None:
            self._socket = self._connect()
        self.audit.record(self.name, command.describe(values) + ("" if respond else " (no response asked)"))
        try:
            self._socket.sendall(data)
            if not respond:
                return ()
            size = protocol.response_header(self._receive(protocol.HEADER_BYTES), command)
            response = protocol.response_body(self._receive(size), command)
        except BaseException as exc:  # Ctrl-C too: the reply may still come, and must not answer the next request
            self.close()
            if isinstance(exc, socket.timeout):
                raise InstrumentError(f"{self.name}: no reply to {command.name} within {self.config.timeout_ms} ms "
                                      f"({self.config.address}); check that the controller software runs and is "
                                      "not busy") from None
            if isinstance(exc, ProtocolError):
                raise InstrumentError(f"{self.name}: garbled reply to {command.name} ({exc}); check that "
                                      f"{self.config.address} is the controller's TCP Programming Interface") from None
            if isinstance(exc, OSError):
                raise InstrumentError(f"{self.name}: lost the connection at {command.name} ({exc.strerror or exc}); "
                                      "check the network and the controller software (each of its ports takes one "
                                      "client at a time)") from None
            raise
        if response.failed:
            raise ControllerError(f"{self.name}: the controller refused {command.describe(values)}: error "
                                  f"{response.status}, {response.error!r}")
        return response.values

    def _receive(self, size: int) -> bytes:
        chunks, left = [], size
        while left > 0:
            chunk = self._socket.recv(min(left, 65536))
            if not chunk:
                raise ConnectionResetError(0, "the controller closed the connection")
            chunks.append(chunk)
            left -= len(chunk)
        return b"".join(chunks)

    def close(self) -> None:
        """Close the connection (idempotent)."""
        sock, self._socket = self._socket, None
        if sock is not None:
            try:
                sock.close()
            except OSError:
                pass


class DryRunLink:
    """`--dry-run`: audits every request it would send and sends none; the tip is where it was last sent."""

    def __init__(self, audit: AuditLog, name: str = NAME):
        self.audit = audit
        self.name = f"{name} (dry run)"
        self.sent: list[str] = []
        self._state: dict[str, tuple] = {
            protocol.XY_POS_GET.name: (0.0, 0.0), protocol.Z_POS_GET.name: (0.0,), protocol.Z_ON_OFF_GET.name: (0,),
            protocol.Z_STATUS_GET.name: (1,), protocol.SPEED_GET.name: (1e-9, 1), protocol.CURRENT_GET.name: (1e-9,),
            protocol.BIAS_GET.name: (0.01,),
        }

    def call(self, command: Command, values: tuple = (), respond: bool = True) -> tuple:
        """Audit the request, send nothing; the return values from what was last sent (or a plausible start)."""
        text = command.describe(values)
        self.audit.record(self.name, text)
        self.sent.append(text)
        log.info("dry run, not sent to the controller: %s", text)
        exact = tuple(kind.exact(v) for (_, kind), v in zip(command.arguments, values))
        if command is protocol.XY_POS_SET:
            self._state[protocol.XY_POS_GET.name] = exact[:2]
        elif command is protocol.Z_POS_SET:
            self._state[protocol.Z_POS_GET.name] = exact
        elif command is protocol.SPEED_SET:
            self._state[protocol.SPEED_GET.name] = exact
        return self._state.get(command.name, ()) if respond else ()

    def close(self) -> None:
        """Nothing to release."""
        pass


# --- the controller


class NanonisReadout:
    """A JunctionReadout: the controller's `Current.Get`. No frequency-shift channel is read."""

    def __init__(self, link):
        self.link = link

    def read_current(self) -> float:
        """The tunnelling current in A."""
        (current,) = self.link.call(protocol.CURRENT_GET)
        return float(current)

    def read_frequency_shift(self) -> float | None:
        """None: the frequency shift is not read."""
        return None


class NanonisController:
    """The controller as a SetpointSource in m (channels X, Y, Z: offsets from the origin) with its readout.

    Opening it (`open`) reads the origin and refuses a Z controller that is on; closing it sets back the
    Follow Me speed it found.
    """

    unit = METRES.symbol
    channels = CHANNELS

    def __init__(self, link, config: NanonisConfig | None, speed_m_per_s: float):
        self.link = link
        self.config = config
        self.speed_m_per_s = speed_m_per_s
        self.readout = NanonisReadout(link)
        self.origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.bias_volts: float | None = None
        self.z_controller_found_on = False
        self._sent = {channel: 0.0 for channel in CHANNELS}  # the offsets last sent, or read back
        self._speed_found: tuple[float, int] | None = None

    # -- connect

    def open(self) -> "NanonisController":
        """Check the Z controller is off, read the origin and the bias, set the Follow Me speed. Nothing moves."""
        self._require_z_controller_off(at_start=True)
        (status,) = self.link.call(protocol.Z_STATUS_GET)
        if status != 1:
            state = protocol.Z_STATUS.get(status, f"in state {status}")
            raise ZControllerOnError(
                f"{NAME}: the Z controller module is {state} (ZCtrl.StatusGet answered {status}); nanofab starts only "
                "with it plainly off: wait for it, or switch it off in the Z-Controller module, then run again; "
                "nothing was moved")
        x, y = self.link.call(protocol.XY_POS_GET, (0,))
        (z,) = self.link.call(protocol.Z_POS_GET)
        if not all(math.isfinite(v) for v in (x, y, z)):
            raise InstrumentError(f"{NAME}: the controller reports the tip at X {x}, Y {y}, Z {z}; "
                                  "check the controller; nothing was moved")
        self.origin = (float(x), float(y), float(z))
        (bias,) = self.link.call(protocol.BIAS_GET)
        self.bias_volts = float(bias)
        speed, custom = self.link.call(protocol.SPEED_GET)
        self._speed_found = (float(speed), int(custom))
        self.link.call(protocol.SPEED_SET, (self.speed_m_per_s, 1))
        log.info("%s: origin X %s m, Y %s m, Z %s m; bias %s V", NAME, *self.origin, self.bias_volts)
        return self

    def _require_z_controller_off(self, at_start: bool = False) -> None:
        (on,) = self.link.call(protocol.Z_ON_OFF_GET)
        if on == 0:
            return
        self.z_controller_found_on = True
        if at_start:
            raise ZControllerOnError(
                f"{NAME}: the Z controller is on (ZCtrl.OnOffGet answered {on}); nanofab works with the feedback off "
                "and never switches it: with the molecule bonded at the tip, switch the Z controller off in its "
                "module, then run again; nothing was moved")
        raise ZControllerOnError(
            f"{NAME}: the Z controller was switched on during the run (ZCtrl.OnOffGet answered {on}), not by nanofab; "
            "Z is not written while it is on")

    # -- SetpointSource

    def write_setpoint(self, channel: str, level: float, confirm: bool = True) -> None:
        """Move one axis to `level` m from the origin; X and Y go together in one Follow Me move.

        Unconfirmed (`confirm=False`, the envelope's last resort) the request asks for no response; Z is
        then written only if the Z controller was never found on.
        """
        x0, y0, z0 = self.origin
        if channel == "Z":
            if confirm:
                self._require_z_controller_off()
            elif self.z_controller_found_on:
                raise ZControllerOnError(f"{NAME}: Z not written: the Z controller was found on during the run")
            self.link.call(protocol.Z_POS_SET, (z0 + level,), respond=confirm)
        elif channel in ("X", "Y"):
            offsets = {**self._sent, channel: level}
            self.link.call(protocol.XY_POS_SET, (x0 + offsets["X"], y0 + offsets["Y"], 1), respond=confirm)
        else:
            raise KeyError(f"no channel {channel!r} on the Nanonis controller (X, Y or Z)")
        self._sent[channel] = level

    def read_setpoint(self, channel: str) -> float:
        """Where the controller says the axis is, m from the origin (and the offset the partner axis keeps)."""
        x0, y0, z0 = self.origin
        if channel == "Z":
            (z,) = self.link.call(protocol.Z_POS_GET)
            offsets = {"Z": float(z) - z0}
        elif channel in ("X", "Y"):
            x, y = self.link.call(protocol.XY_POS_GET, (0,))
            offsets = {"X": float(x) - x0, "Y": float(y) - y0}
        else:
            raise KeyError(f"no channel {channel!r} on the Nanonis controller (X, Y or Z)")
        self._sent[channel] = offsets[channel]  # the controller's word is what the other axis's move keeps
        return offsets[channel]

    # -- what it is, and where it is left

    def describe(self) -> str:
        x0, y0, z0 = self.origin
        where = "dry run" if self.config is None else self.config.address
        bias = "" if self.bias_volts is None else f", bias {self.bias_volts * 1e3:+.4g} mV"
        return (f"Nanonis controller at {where}: origin X {x0:+.6g} m, Y {y0:+.6g} m, Z {z0:+.6g} m{bias}; current via "
                "Current.Get")

    def record(self) -> dict[str, Any]:
        """What the run's settings keep of the controller."""
        return {"driver": NAME, "address": None if self.config is None else self.config.address,
                "origin_m": list(self.origin), "bias_volts": self.bias_volts,
                "follow_me_speed_m_per_s": self.speed_m_per_s,
                "follow_me_speed_found": None if self._speed_found is None else list(self._speed_found)}

    def where_left(self) -> str:
        """Where the tip is left and the Z controller's state, as the controller reads them now."""
        if self.config is None:
            return "a dry run: nothing was sent to the controller, and the tip was not moved"
        x0, y0, z0 = self.origin
        origin = f"X {x0:+.6g} m, Y {y0:+.6g} m, Z {z0:+.6g} m"
        try:
            (on,) = self.link.call(protocol.Z_ON_OFF_GET)
            x, y = self.link.call(protocol.XY_POS_GET, (0,))
            (z,) = self.link.call(protocol.Z_POS_GET)
        except InstrumentError as exc:
            return f"where the tip is left could not be read ({exc}); the origin is {origin}"
        offsets = (x - x0, y - y0, z - z0)
        if all(abs(o) <= AT_ORIGIN_M for o in offsets):
            where = f"the tip is left at the origin ({origin})"
        else:
            where = (f"the tip is left at x {offsets[0] * 1e10:+.3f} Å, y {offsets[1] * 1e10:+.3f} Å, "
                     f"z {offsets[2] * 1e10:+.3f} Å from the origin ({origin})")
        if on:
            return f"{where}; the Z controller is on: it was switched on during the run, not by nanofab"
        return f"{where}, the Z controller is still off"

    def close(self) -> None:
        """Set back the Follow Me speed found at connect, then close the connection."""
        try:
            if self._speed_found is not None:
                self.link.call(protocol.SPEED_SET, self._speed_found)
        except InstrumentError as exc:
            log.warning("%s: could not set back the Follow Me speed %s m/s (%s)", NAME, self._speed_found[0], exc)
        finally:
            self.link.close()


def open_controller(config: NanonisConfig, audit: AuditLog, dry_run: bool,
                    limits: Mapping[str, ChannelLimits]) -> NanonisController:
    """Connect (or a dry run's link), check, read the origin and set the Follow Me speed to the lateral slew limit.

    `limits` are the envelope's, by channel (X, Y, Z). On any failure the connection is closed again.
    """
    link = DryRunLink(audit) if dry_run else TcpLink(config, audit)
    speed = min(limits["X"].max_slew_per_s, limits["Y"].max_slew_per_s)
    controller = NanonisController(link, None if dry_run else config, speed)
    try:
        return controller.open()
    except BaseException:
        link.close()
        raise


def _port(value: float) -> int:
    if value != int(value) or not 1 <= value <= 65535:
        raise ValueError(f"must be a port number, 1 to 65535, found {value:g}")
    return int(value)


def _timeout_ms(value: float) -> int:
    if value != int(value) or not 1 <= value <= 60_000:
        raise ValueError(f"must be a whole number of ms between 1 and 60000, found {value:g}")
    return int(value)


DRIVERS = (
    ControllerDriver(
        name=NAME,
        unit=METRES,
        channels=CHANNELS,
        config=NanonisConfig,
        fields={
            "host": ConfigField(str),
            "port": ConfigField(float, required=False, default=DEFAULT_PORT, normalise=_port),
            "timeout_ms": ConfigField(float, required=False, default=DEFAULT_TIMEOUT_MS, normalise=_timeout_ms),
        },
        open=open_controller,
        label="Nanonis controller",
    ),
)
