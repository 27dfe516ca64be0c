"""`nanofab calibrate --station` end to end on the virtual lab, through the console entry point."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import pytest

from drivers.signals import STOP_SIGNALS, describe
from drivers.station import load_station
from nanofab_cli.calibration import rupture_factor_for
from nanofab_cli.store import TipStore
from tests.cli.helpers import nanofab, one_error_line
from tests.cli.lab import (
    assert_within_envelope,
    output_history,
    outputs,
    running_lab,
    voltage_writes_in_audit,
    write_station,
)

TIP = "D"
TIMEOUT_S = 60


@pytest.fixture
def lab():
    """A virtual lab on free ports of 127.0.0.1, stopped after the test."""
    with running_lab() as running:
        yield running


def calibrate(station, profiles, *extra):
    return nanofab("calibrate", "--tip", TIP, "--station", str(station), "--profiles", str(profiles), *extra,
                   timeout=TIMEOUT_S)


def test_calibrate_on_the_virtual_lab_stores_the_bonded_current_and_noise_and_prints_them(lab, tmp_path):
    profiles = tmp_path / "profiles"
    station = write_station(lab, tmp_path / "station.yaml")
    history = output_history(lab)
    result = calibrate(station, profiles)
    assert result.returncode == 0, (result.stdout, result.stderr)
    assert result.stderr == ""

    store = TipStore.for_tip(profiles, TIP)
    stored = store.load_calibration()
    gain_set = load_station(station).readout.amplifier.gain_volts_per_amp  # what the tool divides by
    # The DMM reads current x the gain the lab's SR570 was set to; the tool divides by the gain it set.
    expected_amps = lab.junction.model.current_at_origin_amps * lab.amplifier.gain_volts_per_amp / gain_set
    assert lab.amplifier.gain_volts_per_amp == pytest.approx(gain_set)  # the sensitivity went over the serial link
    assert stored["baseline_current_amps"] == pytest.approx(expected_amps, rel=0.05)
    assert stored["noise_fraction"] == pytest.approx(lab.junction.model.noise_fraction, rel=0.3)
    assert stored["rupture_factor"] == pytest.approx(rupture_factor_for(stored["noise_fraction"]))
    assert stored["measured_at"]

    assert "calibration of tip D" in result.stdout
    assert f"{stored['baseline_current_amps']:.4g} A" in result.stdout
    assert f"{stored['noise_fraction']:.1%}" in result.stdout
    assert "stored in" in result.stdout and "calibration.yaml" in result.stdout

    assert all(v == 0.0 for v in outputs(lab).values()), outputs(lab)
    readbacks = [line for _, line in lab.received if re.fullmatch(r":SOUR\d:VOLT\?", line)]
    assert readbacks, "the setpoints were not read back"
    writes = voltage_writes_in_audit(store.folder / "audit.log")
    assert_within_envelope(writes, station)
    assert_within_envelope(history, station)
    assert not store.exists()  # a calibration only: the agent's memory is not started


def test_calibrate_dry_run_sends_nothing_and_stores_nothing(lab, tmp_path):
    profiles = tmp_path / "profiles"
    station = write_station(lab, tmp_path / "station.yaml")
    store = TipStore.for_tip(profiles, TIP)
    earlier = store.save_calibration({"rupture_factor": 12.0, "baseline_current_amps": 2e-9, "noise_fraction": 0.2})
    before = earlier.read_bytes()

    result = calibrate(station, profiles, "--dry-run")
    assert result.returncode == 0, (result.stdout, result.stderr)
    assert "dry run: nothing was sent and nothing is stored" in result.stdout
    assert lab.received == []  # not a command reached any instrument, the SR570 included
    assert lab.amplifier.received == []
    assert earlier.read_bytes() == before
    assert sorted(p.name for p in store.folder.iterdir() if p.name != "lock") == ["audit.log", "calibration.yaml"]
    audited = [line.split("\t") for line in (store.folder / "audit.log").read_text().splitlines()]
    assert audited and all(instrument.endswith("(dry run)") for _, instrument, _ in audited)
    assert any(command.startswith(":SOUR1:VOLT ") for _, _, command in audited)  # what it would have sent


@pytest.mark.parametrize(
    "kind, instrument, count, after, message",
    [("overload", "dmm", 1, 20, r"dmm: amplifier overload \(READ\? returned \+9\.9e\+37\)"),
     ("timeout", "piezo_z", 1, 14, r"piezo_z: no reply to '.*'"),
     ("timeout", "piezo_z", None, 14, r"piezo_z: no reply to '.*left behind: piezo_z:1 at")],
    ids=["overload", "timeout", "hung-source"],
)
def test_a_fault_during_calibrate_is_one_line_stores_nothing_and_ends_at_zero(lab, tmp_path, kind, instrument,
                                                                            count, after, message):
    profiles = tmp_path / "profiles"
    station = write_station(lab, tmp_path / "station.yaml")
    fault = lab.inject(kind, instrument, after_commands=after, count=count)
    result = calibrate(station, profiles)
    assert fault.seen > after, "the fault never struck"
    one_error_line(result)
    assert re.search(message, result.stderr), result.stderr
    assert TipStore.for_tip(profiles, TIP).load_calibration() is None
    left = dict(re.findall(r"(\S+:\d+) at ([-+][0-9.e+-]+) V", result.stderr.partition("left behind:")[2]))
    assert set(left) == ({"piezo_z:1"} if count is None else set()), result.stderr
    for channel, volts in outputs(lab).items():  # at zero, or named at (within a step of) the voltage it is at
        assert volts == pytest.approx(float(left.get(channel, 0.0)), abs=0.01 + 1e-6), (channel, volts, result.stderr)


def _no_dmm(data):
    del data["current_readout"]["dmm"]


def _bad_range(data):
    data["current_readout"]["range_volts"] = 3


@pytest.mark.parametrize(
    "edit, field",
    [(_no_dmm, "current_readout.dmm: missing"), (_bad_range, "current_readout.range_volts: no 3 V range")],
    ids=["missing-field", "bad-value"],
)
def test_a_bad_station_file_is_one_line_naming_file_and_field_and_nothing_is_sent(lab, tmp_path, edit, field):
    profiles = tmp_path / "profiles"
    station = write_station(lab, tmp_path / "station.yaml", edit)
    result = calibrate(station, profiles)
    one_error_line(result, f"{station}: {field}")
    assert lab.received == [] and lab.open_connections() == {name: 0 for name in lab.ports}
    assert not (profiles / "tips" / TIP).exists()


def _slow_z(data):
    """z ramps at 0.05 V/s: each 10 mV step of the read-back moves takes 0.2 s, time to send a signal mid-move."""
    data["axes"]["z"]["max_slew_volts_per_s"] = 0.05


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT],
                         ids=lambda s: s.name)
def test_a_stop_signal_during_calibrate_ends_at_zero_stores_nothing_and_says_so(lab, tmp_path, signum):
    profiles = tmp_path / "profiles"
    station = write_station(lab, tmp_path / "station.yaml", _slow_z)
    history = output_history(lab)
    process = subprocess.Popen(
        [sys.executable, "-m", "nanofab_cli", "calibrate", "--tip", TIP, "--station", str(station),
         "--profiles", str(profiles), "--readings", "10"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL,
        preexec_fn=lambda: [signal.signal(s, signal.SIG_DFL) for s in STOP_SIGNALS])
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while not any(outputs(lab).values()):  # the offsets are off zero: a read-back move is under way
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "calibrate never moved the offsets"
            time.sleep(0.005)
        process.send_signal(signum)
        _, err = process.communicate(timeout=TIMEOUT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 3, (process.returncode, err)
    assert [line for line in err.splitlines() if line.strip()] == [
        f"nanofab: stopped: {describe(signum)}; the offsets are at zero and no calibration is stored; "
        "run the same command to calibrate"], err
    assert outputs(lab) == {channel: 0.0 for channel in outputs(lab)}
    assert_within_envelope(history, station)
    assert TipStore.for_tip(profiles, TIP).load_calibration() is None
