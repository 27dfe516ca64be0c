"""`nanofab lift --station` and `calibrate` end to end on the virtual Nanonis controller: success, faults, refusals.

Each test starts its own controller on a free port of 127.0.0.1 and writes the shipped virtual-Nanonis
station, at that port, into tmp_path. The commands run in this process (the controller serves from a thread),
but for the stop signal's, which a subprocess receives. Faults are armed to strike some requests into the run.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time

import pytest

from drivers.station import load_station
from nanofab_cli.store import TipStore
from tests.cli.helpers import RUN_TIMEOUT_S, run_in_process
from tests.cli.nanonis_lab import (
    assert_steps_within,
    assert_within_limits,
    offsets_in_audit,
    positions_taken,
    running_controller,
    write_station,
)

TIP = "D"
SET_COMMANDS = ("FolMe.XYPosSet", "FolMe.SpeedSet", "ZCtrl.ZPosSet", "ZCtrl.OnOffSet", "ZCtrl.Withdraw")


def lift_args(station, profiles, *extra):
    return ["lift", "--station", str(station), "--tip", TIP, "--profiles", str(profiles), "--seed", "0", *extra]


def audit_log(profiles):
    [audit] = sorted((profiles / "tips" / TIP / "runs").glob("*/audit.log"))
    return audit


def at_the_origin_line(controller):
    x0, y0, z0 = controller.origin_m
    return f"the tip is left at the origin (X {x0:+.6g} m, Y {y0:+.6g} m, Z {z0:+.6g} m), the Z controller is still off"


def in_process(capsys, *argv):
    """The console entry point run in this process (no interpreter to start): a CompletedProcess of it."""
    code, out, err = run_in_process(capsys, *argv)
    return subprocess.CompletedProcess(argv, code, out, err)


def test_a_full_lift_on_the_virtual_controller_succeeds_within_the_limits_and_ends_at_the_origin(tmp_path, capsys):
    profiles = tmp_path / "profiles"
    with running_controller() as controller:
        station = write_station(controller, tmp_path / "station.yaml")
        history = positions_taken(controller)
        result = in_process(capsys, *lift_args(station, profiles, "--agent", "fresh", "--max-episodes", "40"))
        assert result.returncode == 0, (result.stdout, result.stderr)
        assert "success" in result.stdout
        assert f"lift: {at_the_origin_line(controller)}" in result.stdout
        assert controller.at_origin and controller.junction.bonded and not controller.z_controller_on
        received = [(name, args) for name, args in controller.received if name in ("FolMe.XYPosSet", "ZCtrl.ZPosSet")]
    assert TipStore.for_tip(profiles, TIP).load().experiments[-1]["state"] == "success"
    audit = audit_log(profiles)
    moves = offsets_in_audit(audit, controller.origin_m)
    assert_within_limits(moves, station)
    assert_steps_within(history, station)
    assert max(moves["Z"]) >= 14e-10 - 1e-14  # z reached the success height through the controller
    assert len(moves["Z"]) + len(moves["X"]) == len(received)  # every move the controller took is in the audit log
    commands = {line.split("\t")[2].split()[0] for line in audit.read_text().splitlines()}
    assert commands <= {"ZCtrl.OnOffGet", "ZCtrl.StatusGet", "FolMe.XYPosGet", "ZCtrl.ZPosGet", "Bias.Get",
                        "FolMe.SpeedGet", "FolMe.SpeedSet", "FolMe.XYPosSet", "ZCtrl.ZPosSet", "Current.Get"}


def the_line(result, code=3):
    assert result.returncode == code, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr + result.stdout, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    return lines[0]


FAULT_AFTER_COMMANDS = 400
"""The fault strikes this many requests into the lift: some 100 steps, in its first episode or its second."""
FAULT_CASES = [
    # id, kind, the command it strikes (None: the next fitting one), what the error line must say
    ("error-status", "error", "ZCtrl.ZPosSet",
     r"nanofab: error: nanonis: the controller refused ZCtrl\.ZPosSet Z=\S+: error 1, 'Invalid value \(virtual Nanonis fault\)'"),
    ("dropped-connection", "drop", None, r"nanofab: error: nanonis: lost the connection at \S+"),
    ("reply-never-comes", "timeout", "ZCtrl.ZPosSet", r"nanofab: error: nanonis: no reply to ZCtrl\.ZPosSet within 300 ms"),
]


@pytest.mark.parametrize("kind, command, message", [c[1:] for c in FAULT_CASES], ids=[c[0] for c in FAULT_CASES])
def test_a_controller_fault_ends_at_the_origin_with_one_line_that_says_so(tmp_path, capsys, kind, command, message):
    profiles = tmp_path / "profiles"
    with running_controller() as controller:
        station = write_station(controller, tmp_path / "station.yaml")
        history = positions_taken(controller)
        fault = controller.inject(kind, command=command, after_commands=FAULT_AFTER_COMMANDS)
        result = in_process(capsys, *lift_args(station, profiles, "--agent", "fresh"))
        assert fault.seen > fault.after_commands, "the fault never struck"
        line = the_line(result)
        assert re.match(message, line), line
        assert line.endswith(f"; {at_the_origin_line(controller)} (the profile of tip {TIP} is intact)"), line
        assert controller.at_origin and not controller.z_controller_on
    TipStore.for_tip(profiles, TIP).load()  # whole
    assert_within_limits(offsets_in_audit(audit_log(profiles), controller.origin_m), station)
    assert_steps_within(history, station)


def test_the_z_controller_switched_on_behind_its_back_ends_the_run_and_names_what_is_left(tmp_path, capsys):
    profiles = tmp_path / "profiles"
    with running_controller() as controller:
        station = write_station(controller, tmp_path / "station.yaml")
        # At a current reading: the next Z move's check finds it (at a Z move itself, the controller refuses that one).
        fault = controller.inject("z_on", after_commands=FAULT_AFTER_COMMANDS, command="Current.Get")
        result = in_process(capsys, *lift_args(station, profiles, "--agent", "fresh"))
        assert fault.seen > fault.after_commands
        line = the_line(result)
        assert "the Z controller was switched on during the run (ZCtrl.OnOffGet answered 1), not by nanofab" in line
        assert re.search(r"left behind: Z at [-+][0-9.e+-]+ m", line) and "X at" not in line, line
        assert "the Z controller is on: it was switched on during the run, not by nanofab" in line
        assert controller.refused == []  # Z was never sent while the feedback was on
        x, y, _ = controller.offset_angstrom
        assert (x, y) == (0.0, 0.0) and controller.z_controller_on  # X and Y back; the feedback left as it is
    assert_within_limits(offsets_in_audit(audit_log(profiles), controller.origin_m), station)


def steps_logged(log_path):
    if not log_path.exists():
        return []
    return [json.loads(line) for line in log_path.read_text().splitlines(keepends=True) if line.endswith("\n")]


def test_a_stop_signal_ends_at_the_origin_and_says_the_z_controller_is_still_off(tmp_path):
    profiles = tmp_path / "profiles"
    log_path = profiles / "steps.jsonl"
    profiles.mkdir(parents=True)
    with running_controller() as controller:
        station = write_station(controller, tmp_path / "station.yaml")
        command = [sys.executable, "-m", "nanofab_cli",
                   *lift_args(station, profiles, "--agent", "fresh", "--log", str(log_path))]
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                   stdin=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + RUN_TIMEOUT_S
            while len(steps_logged(log_path)) < 30:  # under way
                assert process.poll() is None, process.communicate()
                assert time.monotonic() < deadline, "the lift did not get under way"
                time.sleep(0.01)
            process.send_signal(signal.SIGTERM)
            out, err = process.communicate(timeout=RUN_TIMEOUT_S)
        finally:
            if process.poll() is None:
                process.kill()
                process.communicate()
        result = subprocess.CompletedProcess(command, process.returncode, out, err)
        line = the_line(result)
        assert line == (f"nanofab: stopped: terminated (SIGTERM); {at_the_origin_line(controller)} and tip {TIP}'s "
                        "profile is saved; run the same command to resume"), line
        assert controller.at_origin


def test_a_z_controller_that_is_on_at_start_is_refused_and_nothing_is_set(tmp_path, capsys):
    profiles = tmp_path / "profiles"
    with running_controller() as controller:
        controller.switch_z_controller(True)
        station = write_station(controller, tmp_path / "station.yaml")
        result = in_process(capsys, *lift_args(station, profiles, "--agent", "fresh"))
        line = the_line(result)
        assert line.startswith("nanofab: error: nanonis: the Z controller is on (ZCtrl.OnOffGet answered 1); "
                               "nanofab works with the feedback off and never switches it"), line
        assert "nothing was moved" in line and "still off" not in line
        assert [name for name, _ in controller.received if name in SET_COMMANDS] == []


def test_a_dry_run_sends_nothing_to_the_controller(tmp_path, capsys):
    profiles = tmp_path / "profiles"
    with running_controller() as controller:
        station = write_station(controller, tmp_path / "station.yaml")
        result = in_process(capsys, *lift_args(station, profiles, "--agent", "fresh", "--dry-run", "--max-episodes", "2"))
        assert result.returncode in (0, 1), (result.stdout, result.stderr)
        assert controller.received == [] and controller.open_connections() == 0
    assert "dry run: nothing is sent" in result.stdout
    assert "lift: a dry run: nothing was sent to the controller, and the tip was not moved" in result.stdout
    audited = [line.split("\t") for line in audit_log(profiles).read_text().splitlines()]
    assert audited and all(instrument == "nanonis (dry run)" for _, instrument, _ in audited)
    assert any(command.startswith("ZCtrl.ZPosSet ") for _, _, command in audited)


def test_calibrate_on_the_virtual_controller_stores_the_tips_calibration_and_ends_at_the_origin(tmp_path, capsys):
    profiles = tmp_path / "profiles"
    with running_controller() as controller:
        station = write_station(controller, tmp_path / "station.yaml")
        result = in_process(capsys, "calibrate", "--station", str(station), "--tip", TIP, "--profiles", str(profiles),
                            "--readings", "50")
        assert result.returncode == 0, (result.stdout, result.stderr)
        assert f"calibrate: {at_the_origin_line(controller)}" in result.stdout
        assert controller.at_origin
        assert len(controller.commands_received("Current.Get")) == 50
    calibration = TipStore.for_tip(profiles, TIP).load_calibration()
    assert calibration["baseline_current_amps"] == pytest.approx(1e-9, rel=0.3)
    assert load_station(station).controller.driver == "nanonis"
