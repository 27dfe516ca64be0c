"""nanofab calibrate: measure a tip's bonded current, noise and rupture threshold, and keep them."""

from __future__ import annotations

from pathlib import Path

import click

from nanofab_cli.cli import params
from nanofab_cli.cli.console import calibration_table, console, fail, say
from nanofab_cli.cli.stopping import end, quietly, stopped_line, with_where_left


@click.command()
@click.option("--tip", required=True, help="The tip whose calibration to measure.")
@click.option("--station", type=params.STATION,
              help="Station configuration of real instruments; without it, the simulated microscope.")
@click.option("--profiles", "profiles_root", type=click.Path(path_type=Path, file_okay=False),
              envvar="NANOFAB_PROFILES", default="profiles", show_default=True, help="Profiles root (or $NANOFAB_PROFILES).")
@click.option("--readings", type=params.Count(10, params.MAX_READINGS), default=200, show_default=True,
              help="Current readings at the origin.")
@click.option("--seed", type=params.SEED, default=0, show_default=True, help="Simulated microscope: its seed.")
@click.option("--dry-run", is_flag=True, help="Real instruments: log every command that would be sent, send none.")
def calibrate(tip, station, profiles_root, readings, seed, dry_run) -> None:
    """Connect, check identities and limits, zero the offsets, and calibrate the tip at the origin."""
    from drivers.errors import DriverError
    from drivers.factory import SimulatedStation, open_microscope
    from drivers.signals import Stopped, deferred, stop_signals
    from nanofab_cli.calibration import CalibrationError, measure
    from nanofab_cli.episode.session import run_log
    from nanofab_cli.store import ProfileError, TipStore

    # Every stop signal (Ctrl-C, SIGTERM, SIGHUP, SIGQUIT) is noted and taken at the next checkpoint, after
    # a reading or a move; the microscope's close then ramps the offsets to zero and nothing is stored.
    received: list[int] = []

    def checkpoint() -> None:
        if received:
            raise Stopped(received[0])

    with stop_signals(received.append):  # until the exit: a signal after the calibration is stored changes nothing
        m = None
        try:
            store = TipStore.for_tip(profiles_root, tip)
            target = SimulatedStation(seed=seed) if station is None else _load_station(station)
            if station is None:
                quietly(lambda: console.print(f"calibrate: on the simulated microscope (no --station given; seed {seed})"))
            with store:
                audit = store.folder / "audit.log"
                with run_log(None if station is None else store.folder / "calibrate.log"), \
                        open_microscope(target, **({} if station is None else {"audit_path": audit, "dry_run": dry_run})) as m:
                    checkpoint()
                    report = measure(m, readings, checkpoint)
                if dry_run:
                    quietly(lambda: console.print("dry run: nothing was sent and nothing is stored"))
                    return
                with deferred():  # a signal comes before the calibration is stored, and stops it, or after
                    checkpoint()
                    path = store.save_calibration(report.calibration.as_dict())
        except Stopped as stop:
            where = getattr(m, "where_left", None) or "the offsets are at zero"
            end(stopped_line(stop.signum, f"{where} and no calibration is stored; run the same command to calibrate"),
                code=3)
        except (ValueError, ProfileError, DriverError, CalibrationError) as exc:
            fail(with_where_left(exc))
        quietly(lambda: console.print(calibration_table(tip, report)))
        quietly(lambda: say(f"stored in {path}"))  # one line, as text: a path broken over lines cannot be copied
        if m.where_left:
            quietly(lambda: console.print(f"calibrate: {m.where_left}", markup=False, soft_wrap=True))


def _load_station(path):
    from drivers.station import load_station

    return load_station(path)
