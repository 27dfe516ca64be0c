"""A virtual Nanonis SPM controller: the TCP programming interface served on 127.0.0.1, with armable faults.

Written from SPECS' "TCP Protocol" document on its own (struct formats here, not drivers/nanonis_protocol.py),
so that the driver's codec and this server check each other. A request: a 40-byte header (the command name
zero-padded to 32 bytes, the body size as int32, the "send response" flag as uint16, 2 zero bytes) and its
body; a response: a 40-byte header (name, body size, 4 unused bytes), the return values, the error status
(uint32), the error text's length (int32) and the text. Big-endian throughout.

The controller holds the tip's X, Y (float64, m) and Z (float32, m), the Z controller's state, the Follow
Me speed and the bias. The tip starts at `origin_m`, where the molecule is bonded; its offset from there (in
Å) moves the simulated junction, and `Current.Get` reads the junction's current. A Follow Me move that
waits takes its distance over the Follow Me speed. With the Z controller on, `ZCtrl.ZPosSet` is refused
with an error status (the document: the Z controller must be off), and the feedback moves Z.

Faults (`inject`): `error` answers a set command with a non-zero error status and a text; `drop` closes the
connection at the next command; `timeout` runs the next command but never answers it; `z_on` switches
the Z controller on behind the client's back (as the operator could from the controller's own window).
"""

from __future__ import annotations

import logging
import socket
import socketserver
import struct
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

from drivers.simulated.junction import SimulatedJunction
from drivers.simulated.tip import SimulatedTip

log = logging.getLogger(__name__)

FAULTS = ("error", "drop", "timeout", "z_on")
DEFAULT_ORIGIN_M = (1.25e-7, -7.5e-8, 2.0e-8)
"""Where the tip is when the controller starts (X, Y, Z in m): anywhere in the scan range, not at 0."""
METRES_PER_ANGSTROM = 1e-10
FEEDBACK_SHIFT_M = -3e-11
"""How far the feedback moves Z when the Z controller is switched on (0.3 Å towards the surface)."""
WITHDRAWN_Z_M = 2.0e-7
"""Z after a withdraw: the top of the Z piezo's range."""
MOVE_TIME_MAX_S = 2.0
DEFAULT_ERROR = "Invalid value (virtual Nanonis fault)"
Z_ON_REFUSAL = "Z-Controller is on. Switch it off to set the Z position"

_HEADER = struct.Struct(">32siHH")  # request: name, body size, send response flag, 2 zero bytes
_REPLY_HEADER = struct.Struct(">32si4x")  # response: name, body size, 4 unused bytes


@dataclass
class Fault:
    """An armed fault: it strikes the first fitting command after `after_commands` commands, `count` times."""

    kind: str
    after_commands: int = 0
    count: int | None = 1
    message: str = DEFAULT_ERROR
    command: str | None = None
    """Only this command (e.g. "ZCtrl.ZPosSet"); None: any that fits the kind."""
    seen: int = 0

    def fits(self, name: str) -> bool:
        if self.command is not None and name != self.command:
            return False
        if self.kind == "error":
            return name.endswith("Set")
        return True


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, port: int, controller: "VirtualNanonis"):
        self.controller = controller
        self.connections: set[socket.socket] = set()
        self.guard = threading.Lock()
        super().__init__(("127.0.0.1", port), _Handler)


def _read_exactly(stream, size: int) -> bytes | None:
    data = stream.read(size)
    return data if data is not None and len(data) == size else None


class _Handler(socketserver.StreamRequestHandler):
    def handle(self) -> None:
        server: _Server = self.server
        self.request.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with server.guard:
            server.connections.add(self.request)
        try:
            while True:
                header = _read_exactly(self.rfile, _HEADER.size)
                if header is None:
                    return
                raw_name, size, respond, _ = _HEADER.unpack(header)
                body = _read_exactly(self.rfile, size) if size > 0 else b""
                if body is None:
                    return
                name = raw_name.rstrip(b"\0").decode("ascii", "replace")
                reply = server.controller._serve(name, body, respond == 1)
                if reply is _DROP:
                    self.request.shutdown(socket.SHUT_RDWR)
                    return
                if reply is not None:
                    self.wfile.write(reply)
        except OSError:
            pass  # the client went away, or the controller closed
        finally:
            with server.guard:
                server.connections.discard(self.request)


_DROP = object()


class _Refused(Exception):
    """A command the controller answers with a non-zero error status; the text is its error text."""


def _f32(value: float) -> float:
    return struct.unpack(">f", struct.pack(">f", value))[0]


class VirtualNanonis:
    """The controller's state, its commands, its faults and its TCP server.

    `received` holds every request decoded, as (name, arguments), and `refused` every one answered with a
    non-zero error status, as (name, error text); a junction given replaces the controller's own (tip and seed
    then unused).
    """

    def __init__(self, origin_m: tuple[float, float, float] = DEFAULT_ORIGIN_M, tip: SimulatedTip = SimulatedTip(),
                 seed: int = 0, junction: SimulatedJunction | None = None, sleep: Callable[[float], None] = time.sleep):
        self.origin_m = (float(origin_m[0]), float(origin_m[1]), _f32(origin_m[2]))
        self.junction = junction or SimulatedJunction(tip, seed=seed)
        self.x, self.y, self.z = self.origin_m
        self.z_controller_on = False
        self.speed_m_per_s = 2e-9
        self.custom_speed = 0
        self.bias_volts = self.junction.model.bias_volts
        self.faults: list[Fault] = []
        self.received: list[tuple[str, tuple]] = []
        self.refused: list[tuple[str, str]] = []
        self._sleep = sleep
        self._lock = threading.RLock()
        self._server: _Server | None = None
        self._thread: threading.Thread | None = None
        # name -> (argument format, handler(arguments) -> (return format, values))
        self._commands: dict[str, tuple[str, Callable[[tuple], tuple[str, tuple]]]] = {
            "FolMe.XYPosSet": (">ddI", self._xy_pos_set),
            "FolMe.XYPosGet": (">I", lambda a: (">dd", (self.x, self.y))),
            "FolMe.SpeedSet": (">fI", self._speed_set),
            "FolMe.SpeedGet": ("", lambda a: (">fI", (self.speed_m_per_s, self.custom_speed))),
            "ZCtrl.OnOffGet": ("", lambda a: (">I", (1 if self.z_controller_on else 0,))),
            "ZCtrl.OnOffSet": (">I", self._on_off_set),
            "ZCtrl.ZPosSet": (">f", self._z_pos_set),
            "ZCtrl.ZPosGet": ("", lambda a: (">f", (self.z,))),
            "ZCtrl.StatusGet": ("", lambda a: (">H", (2 if self.z_controller_on else 1,))),
            "ZCtrl.Withdraw": (">Ii", self._withdraw),
            "Current.Get": ("", lambda a: (">f", (self.junction.current(),))),
            "Bias.Get": ("", lambda a: (">f", (self.bias_volts,))),
        }

    # --- physics

    def _tip_moved(self) -> None:
        x0, y0, z0 = self.origin_m
        self.junction.tip_moved(tuple((v - o) / METRES_PER_ANGSTROM for v, o in ((self.x, x0), (self.y, y0), (self.z, z0))))

    @property
    def offset_angstrom(self) -> tuple[float, float, float]:
        """Where the tip is, in Å from the origin."""
        with self._lock:
            return self.junction.position

    @property
    def at_origin(self) -> bool:
        """Is the tip exactly where it started (X, Y, Z)?"""
        with self._lock:
            return (self.x, self.y, self.z) == self.origin_m

    def switch_z_controller(self, on: bool) -> None:
        """Switch the Z controller as the operator would, from the controller's own window."""
        with self._lock:
            if on and not self.z_controller_on:
                self.z = _f32(self.z + FEEDBACK_SHIFT_M)
                self._tip_moved()
            self.z_controller_on = on

    def place_tip(self, x: float, y: float, z: float) -> None:
        """Put the tip somewhere by hand."""
        with self._lock:
            self.x, self.y, self.z = float(x), float(y), _f32(z)
            self._tip_moved()

    # --- commands

    def _xy_pos_set(self, arguments: tuple) -> tuple[str, tuple]:
        x, y, wait = arguments
        distance = ((x - self.x) ** 2 + (y - self.y) ** 2) ** 0.5
        self.x, self.y = x, y
        self._tip_moved()
        if wait and self.speed_m_per_s > 0:
            self._sleep(min(distance / self.speed_m_per_s, MOVE_TIME_MAX_S))
        return "", ()

    def _speed_set(self, arguments: tuple) -> tuple[str, tuple]:
        speed, custom = arguments
        if not speed > 0:
            raise _Refused("Invalid speed")
        self.speed_m_per_s, self.custom_speed = speed, custom
        return "", ()

    def _on_off_set(self, arguments: tuple) -> tuple[str, tuple]:
        self.switch_z_controller(bool(arguments[0]))
        return "", ()

    def _z_pos_set(self, arguments: tuple) -> tuple[str, tuple]:
        if self.z_controller_on:
            raise _Refused(Z_ON_REFUSAL)
        self.z = arguments[0]
        self._tip_moved()
        return "", ()

    def _withdraw(self, arguments: tuple) -> tuple[str, tuple]:
        self.z_controller_on = False
        self.z = _f32(WITHDRAWN_Z_M)
        self._tip_moved()
        return "", ()

    # --- faults

    def inject(self, kind: str, after_commands: int = 0, count: int | None = 1, message: str = DEFAULT_ERROR,
               command: str | None = None) -> Fault:
        """Arm a fault; `count=None` strikes for ever (a controller that hangs). See the module's docstring."""
        if kind not in FAULTS:
            raise ValueError(f"unknown fault {kind!r} (one of {', '.join(FAULTS)})")
        fault = Fault(kind, after_commands, count, message, command)
        with self._lock:
            self.faults.append(fault)
        return fault

    def _strikes(self, name: str) -> Fault | None:
        for fault in self.faults:
            fault.seen += 1
            if fault.seen > fault.after_commands and fault.fits(name):
                if fault.count is not None:
                    fault.count -= 1
                    if fault.count <= 0:
                        self.faults.remove(fault)
                log.info("virtual Nanonis: %s fault at %s", fault.kind, name)
                return fault
        return None

    # --- the wire

    def _serve(self, name: str, body: bytes, respond: bool):
        with self._lock:
            spec = self._commands.get(name)
            arguments: tuple = ()
            if spec is not None and spec[0] and len(body) == struct.calcsize(spec[0]):
                arguments = struct.unpack(spec[0], body)
            self.received.append((name, arguments))
            fault = self._strikes(name)
            if fault is not None and fault.kind == "drop":
                return _DROP
            if fault is not None and fault.kind == "z_on":
                self.switch_z_controller(True)
                fault = None
            returns, values, status, text = "", (), 0, ""
            try:
                if fault is not None and fault.kind == "error":
                    raise _Refused(fault.message)
                if spec is None:
                    raise _Refused(f"Unknown command {name}")
                if len(body) != (struct.calcsize(spec[0]) if spec[0] else 0):
                    raise _Refused(f"Wrong body size for {name}: {len(body)} bytes")
                returns, values = spec[1](arguments)
            except _Refused as refusal:
                # The document's return values come first whatever the status; zeros stand in for them.
                status, text = 1, str(refusal)
                self.refused.append((name, text))
                returns = self._return_format(name)
                values = tuple(0 for _ in returns.lstrip(">"))
            if (fault is not None and fault.kind == "timeout") or not respond:
                return None  # a timeout's command has run: only its answer never comes
            encoded = text.encode("utf-8")
            payload = (struct.pack(returns, *values) if returns else b"") + struct.pack(">Ii", status, len(encoded))
            payload += encoded
            return _REPLY_HEADER.pack(name.encode("ascii"), len(payload)) + payload

    def _return_format(self, name: str) -> str:
        formats = {"FolMe.XYPosGet": ">dd", "FolMe.SpeedGet": ">fI", "ZCtrl.OnOffGet": ">I", "ZCtrl.ZPosGet": ">f",
                   "ZCtrl.StatusGet": ">H", "Current.Get": ">f", "Bias.Get": ">f"}
        return formats.get(name, "")

    # --- serving

    def start(self, port: int = 0) -> "VirtualNanonis":
        """Listen on 127.0.0.1:`port` (0: a free port)."""
        self._server = _Server(port, self)
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.05},
                                        name="virtual-nanonis", daemon=True)
        self._thread.start()
        return self

    @property
    def port(self) -> int:
        return self._server.server_address[1]

    def open_connections(self) -> int:
        """How many clients are connected now."""
        if self._server is None:
            return 0
        with self._server.guard:
            return len(self._server.connections)

    def drop_connections(self) -> None:
        """Close every client connection (a cable pulled)."""
        if self._server is None:
            return
        with self._server.guard:
            connections = list(self._server.connections)
        for connection in connections:
            try:
                connection.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def commands_received(self, name: str) -> list[tuple]:
        """The arguments of every `name` request received, in order."""
        with self._lock:
            return [arguments for command, arguments in self.received if command == name]

    def close(self) -> None:
        """Stop serving and close every connection."""
        if self._server is None:
            return
        self._server.shutdown()
        self.drop_connections()
        self._server.server_close()
        self._thread.join(timeout=1.0)
        self._server = None

    def __enter__(self) -> "VirtualNanonis":
        return self if self._server is not None else self.start()

    def __exit__(self, *exc_info: Any) -> None:
        self.close()


def serve(port: int, out: Callable[[str], None] = print, **kwargs: Any) -> None:
    """Run a controller until Ctrl-C (for `python -m drivers.virtual_nanonis`)."""
    controller = VirtualNanonis(**kwargs).start(port)
    try:
        out(f"nanonis: 127.0.0.1:{controller.port}")
        out(f"virtual Nanonis controller on 127.0.0.1:{controller.port}, tip at X {controller.origin_m[0]:g} m, "
            f"Y {controller.origin_m[1]:g} m, Z {controller.origin_m[2]:g} m; Ctrl-C to stop")
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        controller.close()
