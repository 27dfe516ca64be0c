"""The only place that turns a station description into driver objects, simulated or real.

Real instruments are opened by the drivers registered in drivers/registry.py; what is simulated, what
is a dry run, what is a VISA connection and what is a serial link (an amplifier's) is known here alone.
A station that is one SPM controller (a ControllerStation, e.g. a Nanonis) is opened by its controller
driver: the controller is the envelope's source and gives the readout.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from drivers import registry
from drivers.audit import AuditLog
from drivers.composite_source import CompositeSource
from drivers.errors import DriverError
from drivers.current_readout import CurrentReadout
from drivers.protocols import JunctionReadout, Positioner, SetpointSource
from drivers.safety import Axis, ChannelLimits, OffsetEnvelope, PiezoPositioner
from drivers.simulated.junction import SimulatedJunction, SimulatedReadout, SimulatedSource
from drivers.simulated.nonstationary import Nonstationarity
from drivers.simulated.tip import SimulatedTip
from drivers.station import ControllerStation, FixedGain, InstrumentConfig, StationConfig
from drivers.transport import DryRunTransport, SerialTransport, VisaTransport, check_identity, resource_manager

log = logging.getLogger(__name__)

# The simulated microscope's piezo offsets, in the form a station file gives them: +-50 Å laterally, more than
# the 140 lateral steps (42 Å) an episode can take, and -2.5 to 20 Å in z.
SIMULATED_ANGSTROM_PER_VOLT = {"x": 20.0, "y": 20.0, "z": 5.0}
SIMULATED_LIMITS = {
    "x": ChannelLimits(-2.5, 2.5, max_step=0.01, max_slew_per_s=1.0),
    "y": ChannelLimits(-2.5, 2.5, max_step=0.01, max_slew_per_s=1.0),
    "z": ChannelLimits(-0.5, 4.0, max_step=0.01, max_slew_per_s=1.0),
}


@dataclass(frozen=True)
class SimulatedStation:
    """A simulated microscope: the tip it lifts with (whose corridor it ruptures by), and its seed."""

    tip: SimulatedTip = SimulatedTip()
    seed: int = 0
    nonstationarity: Nonstationarity | None = None
    """How its tip changes and drifts (`drivers/simulated/nonstationary.py`); None: it does not."""
    sleep: Callable[[float], None] = field(default=lambda seconds: None, compare=False)


@dataclass
class ConnectedMicroscope:
    """An opened microscope (a drivers.protocols.Microscope): its positioner and readout, what they are, and
    what to release when it is closed."""

    positioner: Positioner
    readout: JunctionReadout
    description: str
    simulated: bool
    sources: list[SetpointSource] = field(default_factory=list)
    closers: list[Callable[[], None]] = field(default_factory=list)
    """Released after the sources: the readout's instruments, the audit log."""
    settings: dict[str, Any] = field(default_factory=dict)
    """What was found and set at connect (identities, amplifier gain, audit log), for the run's record."""
    changes_of_tip: Callable[[], list[dict]] | None = None
    """The simulated microscope's record of its tip's changes; None for instruments (they cannot know)."""
    ask_where_left: Callable[[], str] | None = None
    """Asked once the offsets are back at zero, before anything is released: where the tip is left, in words,
    where the station has more to say than "at the origin" (a Nanonis controller: the origin and the Z controller)."""
    where_left: str | None = None
    """`ask_where_left`'s answer, once closed (None without it)."""

    def tip_changes(self) -> list[dict]:
        """The changes of the apex since the last call, if the microscope knows them (a simulated one); else []."""
        return [] if self.changes_of_tip is None else self.changes_of_tip()

    def close(self) -> None:
        """Return the offsets to the origin, then release the instruments (each, even if one fails)."""
        try:
            self.positioner.return_to_origin()
        finally:
            if self.ask_where_left is not None:
                try:
                    self.where_left = self.ask_where_left()
                except Exception as exc:
                    log.warning("where the tip is left could not be told: %s", exc)
            for release in [source.close for source in self.sources] + list(self.closers):
                try:
                    release()
                except Exception as exc:
                    log.warning("releasing an instrument failed: %s", exc)

    def __enter__(self) -> "ConnectedMicroscope":
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        try:
            self.close()
        except DriverError as error:
            if error.where_left is None:
                error.where_left = self.where_left
            raise
        if isinstance(exc, DriverError) and exc.where_left is None:
            exc.where_left = self.where_left  # the error that ended the run says where it left the tip


def open_simulated(station: SimulatedStation) -> ConnectedMicroscope:
    """The simulated microscope, through the same envelope and positioner as real instruments."""
    junction = SimulatedJunction(station.tip, seed=station.seed, nonstationarity=station.nonstationarity)
    source = SimulatedSource(junction, SIMULATED_ANGSTROM_PER_VOLT)
    envelope = OffsetEnvelope(source, SIMULATED_LIMITS, sleep=station.sleep)
    axes = {a: Axis(a, SIMULATED_ANGSTROM_PER_VOLT[a]) for a in ("x", "y", "z")}
    return ConnectedMicroscope(
        positioner=PiezoPositioner(envelope, axes),
        readout=SimulatedReadout(junction),
        description=f"simulated microscope ({station.tip.describe()}, seed {station.seed})",
        simulated=True,
        sources=[source],
        changes_of_tip=junction.tip_changes,
    )


def open_microscope(
    station,
    audit_path: str | Path | None = None,
    dry_run: bool = False,
    sleep: Callable[[float], None] = time.sleep,
) -> ConnectedMicroscope:
    """Driver objects for a station: a SimulatedStation, or a StationConfig of real instruments.

    For real instruments, every command is appended to the audit log at `audit_path` (the run's
    folder); `dry_run` sends nothing and logs what it would send. On any failure while connecting,
    whatever was opened is closed again.
    """
    if isinstance(station, SimulatedStation):
        return open_simulated(station)
    if isinstance(station, StationConfig):
        return open_instruments(station, audit_path=audit_path, dry_run=dry_run, sleep=sleep)
    if isinstance(station, ControllerStation):
        return open_controller(station, audit_path=audit_path, dry_run=dry_run, sleep=sleep)
    raise TypeError(f"unsupported station {type(station).__name__}")


def open_instruments(
    station: StationConfig,
    audit_path: str | Path | None = None,
    dry_run: bool = False,
    sleep: Callable[[float], None] = time.sleep,
) -> ConnectedMicroscope:
    """Connect the station's instruments: sources -> OffsetEnvelope -> PiezoPositioner, DMM / gain -> readout.

    Each instrument is opened by its registered driver, on a VISA transport (or a dry run's); an amplifier
    with a driver is set by it, on a serial link (or a dry run's), before the DMM is configured.
    """
    if audit_path is None and not dry_run:
        log.warning("no audit log: the commands sent to %s are not recorded", station.path)
    audit = AuditLog(audit_path)
    opened: list[Callable[[], None]] = []
    released_last: list[Callable[[], None]] = [audit.close]
    settings: dict[str, Any] = {"station": station.path, "dry_run": dry_run,
                                "audit_log": None if audit_path is None else str(audit_path), "identities": {}}
    manager = None

    def connect(inst: InstrumentConfig, replies: dict[str, str] | None = None):
        nonlocal manager
        if dry_run:
            transport = DryRunTransport(inst.name, audit, {"*IDN?": f"{inst.expected_idn} (dry run)", **(replies or {})})
        else:
            if manager is None:
                manager = resource_manager(station.visa_backend)
                released_last.insert(0, manager.close)
            transport = VisaTransport(manager, inst.name, inst.address, audit, inst.timeout_ms,
                                      inst.read_termination, inst.write_termination)
        opened.append(transport.close)
        identity = check_identity(transport, inst.expected_idn)
        settings["identities"][inst.name] = identity
        log.info("%s: %s at %s", inst.name, identity, inst.address)
        return transport, identity

    try:
        routes = {}
        limits = {}
        for name in station.source_instruments():
            inst = station.instruments[name]
            axes = [a for a in station.axes.values() if a.instrument == name]
            transport, identity = connect(inst)  # a dry run finds every output off
            source = registry.source(inst.driver).open(transport, inst, axes, identity)
            for a in axes:
                routes[a.channel_id] = (source, a.channel)
                limits[a.channel_id] = a.limits
        composite = CompositeSource(routes)
        envelope = OffsetEnvelope(composite, limits, sleep=sleep)
        positioner = PiezoPositioner(
            envelope, {a.axis: Axis(a.channel_id, a.angstrom_per_unit) for a in station.axes.values()}
        )

        readout_config = station.readout
        amplifier = readout_config.amplifier
        if isinstance(amplifier, FixedGain):
            gain = amplifier.gain_volts_per_amp
            amplifier_text = f"fixed gain {gain:.3g} V/A"
            settings["amplifier"] = {"driver": None}
        else:
            amplifier_driver = registry.amplifier_of(amplifier)
            if amplifier_driver is None:
                raise TypeError(f"no amplifier driver is registered for a {type(amplifier).__name__}")
            if dry_run:
                link = DryRunTransport("amplifier", audit)
            else:  # a serial device, or a pyserial URL (the virtual lab serves its SR570 at socket://)
                link = SerialTransport("amplifier", amplifier.port, audit, **amplifier_driver.link)
            opened.append(link.close)
            setting = amplifier_driver.open(link, amplifier, sleep)
            gain = setting.gain_volts_per_amp
            amplifier_text = setting.describe()
            settings["amplifier"] = {"driver": amplifier_driver.name, **amplifier_driver.record(setting)}
        settings["amplifier"]["gain_volts_per_amp"] = gain

        dmm_config = station.instruments[readout_config.dmm]
        dmm_driver = registry.dmm(dmm_config.driver)
        read_query = dmm_driver.read_query(dmm_config)
        transport, identity = connect(dmm_config, {read_query: f"{1e-9 * gain:+.8E}"})  # dry run: 1 nA
        dmm = dmm_driver.open(transport, dmm_config, readout_config, identity)
        readout = CurrentReadout(dmm, gain)
    except BaseException:
        for release in reversed(opened):
            try:
                release()
            except Exception as exc:
                log.warning("closing after a failed connect: %s", exc)
        for release in released_last:
            release()
        raise

    where = ", ".join(f"{a.axis} on {a.instrument} ch {a.channel}" for a in station.axes.values())
    return ConnectedMicroscope(
        positioner=positioner,
        readout=readout,
        description=f"{'dry run of ' if dry_run else ''}station {station.path}: offsets {where}; current via "
                    f"{readout_config.dmm} and {amplifier_text}",
        simulated=False,
        sources=[composite],
        closers=opened + released_last,  # closing a transport twice is harmless
        settings=settings,
    )


def open_controller(
    station: ControllerStation,
    audit_path: str | Path | None = None,
    dry_run: bool = False,
    sleep: Callable[[float], None] = time.sleep,
) -> ConnectedMicroscope:
    """Connect the station's SPM controller: controller -> OffsetEnvelope -> PiezoPositioner, and its readout.

    The controller driver checks the controller and reads the origin before anything moves (a dry run's link
    connects to nothing); the envelope's channels are the controller's own.
    """
    if audit_path is None and not dry_run:
        log.warning("no audit log: the commands sent to %s are not recorded", station.path)
    audit = AuditLog(audit_path)
    driver = registry.controller(station.controller.driver)
    limits = {a.channel: a.limits for a in station.axes.values()}
    controller = None
    try:
        controller = driver.open(station.controller.config, audit, dry_run, limits)
        envelope = OffsetEnvelope(controller, limits, sleep=sleep)
        positioner = PiezoPositioner(envelope, {a.axis: Axis(a.channel, a.angstrom_per_unit) for a in station.axes.values()})
    except BaseException:
        if controller is not None:
            controller.close()
        audit.close()
        raise
    settings = {"station": station.path, "dry_run": dry_run, "audit_log": None if audit_path is None else str(audit_path),
                "controller": dict(controller.record())}
    return ConnectedMicroscope(
        positioner=positioner,
        readout=controller.readout,
        description=f"{'dry run of ' if dry_run else ''}station {station.path}: {controller.describe()}",
        simulated=False,
        sources=[controller],
        closers=[audit.close],
        settings=settings,
        ask_where_left=controller.where_left,
    )
