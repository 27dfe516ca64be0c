"""The virtual lab: a station's preset instruments served on 127.0.0.1, coupled through the simulated junction.

The sources' outputs move a simulated tip through the station's Å-per-volt calibration
(`SimulatedJunction.tip_moved` at every change), the DMM reads the amplifier output, current × gain,
and faults can be armed: no reply, a garbage reply, a dropped connection, an error-queue entry, an
amplifier overload.
"""

from __future__ import annotations

import logging
import socket
import socketserver
import threading
from dataclasses import dataclass
from typing import Callable

from drivers.keysight_b2900 import channels_of_model
from drivers.keysight_dmm import OVERLOAD_VOLTS
from drivers.simulated.junction import SimulatedJunction
from drivers.simulated.tip import SimulatedTip
from drivers.sr570 import SR570Config
from drivers.station import FixedGain, StationConfig
from drivers.virtual_lab.instruments import B2900, SR570Amplifier, Truevolt
from drivers.virtual_lab.scpi import DATA_OUT_OF_RANGE, ScpiInstrument

log = logging.getLogger(__name__)

FAULTS = ("timeout", "garbage", "drop", "error", "overload")
GARBAGE = b"\xff\xfe#?!garbage\x15\n"
AMPLIFIER = "amplifier"
"""The name under which the lab serves an SR570 (it has no instrument entry in the station)."""


@dataclass
class Fault:
    """An armed fault: it strikes the first fitting command after `after_commands` commands, `count` times."""

    kind: str
    instrument: str
    after_commands: int = 0
    count: int | None = 1
    message: str = DATA_OUT_OF_RANGE
    seen: int = 0

    def fits(self, line: str) -> bool:
        query = "?" in line
        if self.kind in ("timeout", "garbage"):
            return query
        if self.kind == "overload":
            return query and line.strip().lstrip(":").upper().startswith("READ")
        if self.kind == "error":
            return not query
        return True  # drop


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, port: int, lab: "VirtualLab", name: str, listen_only: bool):
        self.lab, self.name, self.listen_only = lab, name, listen_only
        self.connections: set[socket.socket] = set()
        self.guard = threading.Lock()
        super().__init__(("127.0.0.1", port), _Handler)


class _Handler(socketserver.StreamRequestHandler):
    def handle(self) -> None:
        server: _Server = self.server
        self.request.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with server.guard:
            server.connections.add(self.request)
        try:
            for raw in self.rfile:
                line = raw.decode("ascii", "replace").strip()
                if not line:
                    continue
                reply = server.lab._serve(server.name, line)
                if reply is _DROP:
                    self.request.shutdown(socket.SHUT_RDWR)
                    return
                if reply is not None and not server.listen_only:
                    self.wfile.write(reply if isinstance(reply, bytes) else (reply + "\n").encode("ascii"))
        except OSError:
            pass  # the client went away, or the lab closed
        finally:
            with server.guard:
                server.connections.discard(self.request)


_DROP = object()


class VirtualLab:
    """The emulated instruments of `station`, one TCP server each on 127.0.0.1, lifting with `tip`.

    `seed` seeds the junction's noise; a `junction` given replaces the lab's own (tip and seed then unused).
    """

    def __init__(
        self,
        station: StationConfig,
        seed: int = 0,
        tip: SimulatedTip = SimulatedTip(),
        junction: SimulatedJunction | None = None,
    ):
        self.base_station = station
        self.junction = junction or SimulatedJunction(tip, seed=seed)
        self._lock = threading.RLock()
        self.faults: list[Fault] = []
        self.received: list[tuple[str, str]] = []
        self.instruments: dict[str, ScpiInstrument] = {}
        self.amplifier: SR570Amplifier | None = None
        self._servers: dict[str, _Server] = {}
        self._threads: list[threading.Thread] = []
        self._axes = {(a.instrument, a.channel): (i, a.angstrom_per_unit)
                      for i, a in enumerate(station.axes[x] for x in ("x", "y", "z"))}
        for name in station.source_instruments():
            inst = station.instruments[name]
            if inst.driver != "keysight_b2900":
                raise ValueError(f"the virtual lab emulates B2900 sources only; {name} is a {inst.driver}")
            n_channels = channels_of_model(inst.expected_idn) or 2
            self.instruments[name] = B2900(_identity(inst.expected_idn, name), n_channels, self._tip_moved)
        dmm = station.instruments[station.readout.dmm]
        if dmm.driver != "keysight_dmm":
            raise ValueError(f"the virtual lab emulates a Keysight DMM only; {dmm.name} is a {dmm.driver}")
        self.instruments[dmm.name] = Truevolt(_identity(dmm.expected_idn, dmm.name), self._amplifier_output)
        amplifier = station.readout.amplifier
        self.fixed_gain = amplifier.gain_volts_per_amp if isinstance(amplifier, FixedGain) else None
        if isinstance(amplifier, SR570Config):
            self.amplifier = SR570Amplifier()

    # --- physics

    def _tip_moved(self) -> None:
        position = [0.0, 0.0, 0.0]
        for (name, channel), (index, angstrom_per_volt) in self._axes.items():
            source = self.instruments[name]
            position[index] = source.channels[int(channel)].output_volts * angstrom_per_volt
        self.junction.tip_moved(tuple(position))

    def _amplifier_output(self) -> float:
        gain = self.fixed_gain if self.amplifier is None else self.amplifier.gain_volts_per_amp
        return self.junction.current() * gain

    def output_volts(self, instrument: str, channel: int | str) -> float:
        """What one source channel puts out now, V."""
        with self._lock:
            return self.instruments[instrument].channels[int(channel)].output_volts

    def set_output(self, instrument: str, channel: int | str, volts: float, on: bool = True) -> None:
        """Put a channel in a state by hand (as a previous run may have left it)."""
        with self._lock:
            state = self.instruments[instrument].channels[int(channel)]
            state.volts, state.output = float(volts), on
            self._tip_moved()

    @property
    def tip_position(self):
        return self.junction.position

    # --- faults

    def inject(self, kind: str, instrument: str | None = None, after_commands: int = 0,
               count: int | None = 1, message: str = DATA_OUT_OF_RANGE) -> Fault:
        """Arm a fault on an instrument (default: the DMM for an overload, the z-axis source otherwise).

        timeout: the next `count` queries get no reply; garbage: a reply that is not text;
        drop: the connection is closed at the next command; error: the next `count` writes are
        refused with `message` in the error queue; overload: READ? returns +9.9E+37.
        `count=None` strikes forever (e.g. an instrument that hangs).
        """
        if kind not in FAULTS:
            raise ValueError(f"unknown fault {kind!r} (one of {', '.join(FAULTS)})")
        if instrument is None:
            instrument = self.base_station.readout.dmm if kind == "overload" else self.base_station.axes["z"].instrument
        if instrument not in self.instruments:
            raise ValueError(f"no emulated instrument {instrument!r} (have {', '.join(self.instruments)})")
        fault = Fault(kind, instrument, after_commands, count, message)
        with self._lock:
            self.faults.append(fault)
        return fault

    def _serve(self, name: str, line: str):
        with self._lock:
            self.received.append((name, line))
            if name == AMPLIFIER:
                self.amplifier.handle(line)
                return None
            for fault in self.faults:
                if fault.instrument != name:
                    continue
                fault.seen += 1
                if fault.seen > fault.after_commands and fault.fits(line):
                    if fault.count is not None:
                        fault.count -= 1
                        if fault.count <= 0:
                            self.faults.remove(fault)
                    log.info("virtual lab: %s fault on %s at %r", fault.kind, name, line)
                    return self._strike(fault, line)
            return self.instruments[name].handle(line)

    def _strike(self, fault: Fault, line: str):
        if fault.kind == "timeout":
            return None
        if fault.kind == "garbage":
            return GARBAGE
        if fault.kind == "drop":
            return _DROP
        if fault.kind == "error":
            self.instruments[fault.instrument].push_error(fault.message)
            return None
        return f"{OVERLOAD_VOLTS:+.8E}"

    # --- serving

    def start(self, port: int = 0) -> "VirtualLab":
        """Listen: with port 0 each instrument on a free port, else on port, port+1, ... in station order."""
        names = list(self.instruments) + ([AMPLIFIER] if self.amplifier is not None else [])
        try:
            for i, name in enumerate(names):
                server = _Server(0 if port == 0 else port + i, self, name, listen_only=(name == AMPLIFIER))
                self._servers[name] = server
                thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05},
                                          name=f"virtual-lab-{name}", daemon=True)
                thread.start()
                self._threads.append(thread)
        except BaseException:
            self.close()
            raise
        return self

    @property
    def ports(self) -> dict[str, int]:
        return {name: server.server_address[1] for name, server in self._servers.items()}

    @property
    def addresses(self) -> dict[str, str]:
        """Each instrument's VISA address (and the amplifier's pyserial URL)."""
        return {name: (f"socket://127.0.0.1:{port}" if name == AMPLIFIER else f"TCPIP::127.0.0.1::{port}::SOCKET")
                for name, port in self.ports.items()}

    @property
    def station(self) -> StationConfig:
        """The station, at the lab's addresses."""
        addresses = self.addresses
        amplifier_port = addresses.pop(AMPLIFIER, None)
        return self.base_station.with_addresses(addresses, amplifier_port)

    def open_connections(self) -> dict[str, int]:
        """How many clients each emulated instrument has now."""
        result = {}
        for name, server in self._servers.items():
            with server.guard:
                result[name] = len(server.connections)
        return result

    def drop_connections(self) -> None:
        """Close every client connection (a cable pulled)."""
        for server in self._servers.values():
            with server.guard:
                connections = list(server.connections)
            for connection in connections:
                try:
                    connection.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def close(self) -> None:
        """Stop serving and close every connection."""
        for server in self._servers.values():
            server.shutdown()
        self.drop_connections()
        for server in self._servers.values():
            server.server_close()
        for thread in self._threads:
            thread.join(timeout=1.0)
        self._servers.clear()
        self._threads.clear()

    def __enter__(self) -> "VirtualLab":
        return self if self._servers else self.start()

    def __exit__(self, *exc_info) -> None:
        self.close()


def _identity(expected: str, name: str) -> str:
    if "," in expected:
        return f"{expected},VLAB-{name},1.0"
    return f"Keysight Technologies,{expected},VLAB-{name},1.0 (nanofab virtual lab)"


def serve(station: StationConfig, port: int, out: Callable[[str], None] = print, **kwargs) -> None:
    """Run a lab until Ctrl-C (for `python -m drivers.virtual_lab`)."""
    import time

    lab = VirtualLab(station, **kwargs).start(port)
    try:
        for name, address in lab.addresses.items():
            out(f"{name}: {address}")
        out(f"virtual lab on 127.0.0.1: {len(lab.ports)} instruments serving; Ctrl-C to stop")
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        lab.close()
