"""End to end through the virtual lab: pyvisa + pyvisa-py sockets and pyserial socket:// on 127.0.0.1."""

import math
import os
import selectors
import subprocess
import sys
import time

import numpy as np
import pytest

from drivers.errors import InstrumentError, LimitError
from drivers.factory import open_microscope
from drivers.safety import LeftBehindError
from drivers.simulated.corridor import builtin_trajectory
from drivers.transport import VisaTransport, resource_manager
from drivers.audit import AuditLog
from drivers.virtual_lab import VirtualLab
from drivers.virtual_lab.instruments import B2900, Truevolt
from labtools import ROOT, TIMEOUT_MS, fast_station, voltage_writes


def open_lab(lab, tmp_path):
    return open_microscope(lab.station, audit_path=tmp_path / "audit.log")


def assert_audit_within_envelope(station, audit_path):
    """Every voltage written is inside its channel's limits and no write steps more than the maximum."""
    writes = voltage_writes(audit_path)
    assert writes, "no voltage was written"
    for axis in station.axes.values():
        last = 0.0
        for _, volts in writes.get(axis.channel_id, []):
            assert axis.limits.minimum - 1e-9 <= volts <= axis.limits.maximum + 1e-9
            assert abs(volts - last) <= axis.limits.max_step + 1e-6  # 1 µV: the 7 digits written
            last = volts
    return writes


def assert_outputs_at_zero(lab):
    for axis in lab.station.axes.values():
        assert lab.output_volts(axis.instrument, axis.channel) == 0.0, axis.channel_id


def along_trajectory(z_angstrom):
    """The built-in reference trajectory at height z (the path that lifts the molecule)."""
    points = builtin_trajectory()
    x = np.interp(z_angstrom, points[:, 2], points[:, 0])
    return (float(x), float(x), float(z_angstrom))


def episode(microscope, top_angstrom=3.0, step_angstrom=0.1):
    """A lift along the reference trajectory, one action and one current reading per step."""
    for i in range(1, int(round(top_angstrom / step_angstrom)) + 1):
        microscope.positioner.move_to(along_trajectory(i * step_angstrom))
        microscope.readout.read_current()


# --- the lab's instruments


def test_emulated_b2900_accepts_short_and_long_forms_and_queues_undefined_headers():
    changes = []
    source = B2900("Keysight Technologies,B2962A,VLAB,1.0", 2, lambda: changes.append(1))
    source.handle(":SOURce2:VOLTage:LEVel:IMMediate:AMPLitude 0.5")
    source.handle(":OUTPut2:STATe ON")
    assert source.channels[2].output_volts == 0.5
    assert source.handle(":SOUR2:VOLT?") == "+5.000000E-01"
    assert source.handle(":outp2?") == "1"
    source.handle(":SOUR3:VOLT 0.1")
    source.handle(":NONSENSE 1")
    assert source.handle(":SYST:ERR?;:SYST:ERR?;:SYST:ERR?") == (
        '-114,"Header suffix out of range";-113,"Undefined header";+0,"No error"'
    )
    assert len(changes) == 2


def test_emulated_dmm_reads_overload_beyond_120_percent_of_its_range():
    volts = [0.5]
    dmm = Truevolt("Keysight Technologies,34465A,VLAB,1.0", lambda: volts[0])
    dmm.handle("CONF:VOLT:DC 1")
    assert float(dmm.handle("READ?")) == 0.5
    volts[0] = -1.3
    assert dmm.handle("READ?") == "-9.90000000E+37"


def test_lab_refuses_to_emulate_a_generic_driver():
    station = fast_station()
    import dataclasses

    generic = dataclasses.replace(station.instruments["piezo_z"], driver="generic_scpi_source")
    station = dataclasses.replace(station, instruments={**station.instruments, "piezo_z": generic})
    with pytest.raises(ValueError, match="emulates B2900 sources only; piezo_z is a generic_scpi_source"):
        VirtualLab(station)


def test_lab_serves_each_instrument_on_its_own_loopback_port(lab):
    assert set(lab.addresses) == {"piezo_xy", "piezo_z", "dmm", "amplifier"}
    assert all("127.0.0.1" in address for address in lab.addresses.values())
    assert len(set(lab.ports.values())) == 4
    transport = VisaTransport(resource_manager("@py"), "dmm", lab.addresses["dmm"], AuditLog(None), TIMEOUT_MS)
    try:
        assert transport.query("*IDN?").startswith("Keysight Technologies,34465A,")
    finally:
        transport.close()


def test_lab_starts_by_hand_and_prints_its_addresses():
    process = subprocess.Popen(
        [sys.executable, "-m", "drivers.virtual_lab", "--port", "0"], cwd=ROOT,
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    output = b""
    try:
        selector = selectors.DefaultSelector()
        selector.register(process.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + 10.0
        while b"virtual lab on 127.0.0.1" not in output:
            assert time.monotonic() < deadline, f"no start-up message; got {output!r}"
            if selector.select(timeout=0.5):
                chunk = os.read(process.stdout.fileno(), 4096)
                assert chunk, f"the lab exited early; got {output!r}"
                output += chunk
    finally:
        process.terminate()
        process.wait(timeout=5)
        process.stdout.close()
    lines = output.decode().splitlines()
    assert any(line.startswith("piezo_z: TCPIP::127.0.0.1::") for line in lines)
    assert any(line.startswith("amplifier: socket://127.0.0.1:") for line in lines)


# --- end to end


def test_connect_checks_identities_sets_the_sr570_and_switches_outputs_on_at_zero(lab, tmp_path):
    with open_lab(lab, tmp_path) as microscope:
        assert set(microscope.settings["identities"]) == {"piezo_xy", "piezo_z", "dmm"}
        assert lab.amplifier.sensitivity_index == 9  # 1 nA/V, set over the serial link
        for axis in lab.station.axes.values():
            state = lab.instruments[axis.instrument].channels[int(axis.channel)]
            assert state.output and state.volts == 0.0 and not state.auto_range
        assert microscope.readout.read_current() == pytest.approx(1e-9, rel=0.5)


def test_moving_the_positioner_moves_the_simulated_tip_through_the_calibration(lab, tmp_path):
    with open_lab(lab, tmp_path) as microscope:
        microscope.positioner.move_to((-0.4, 0.2, 1.5))
        assert lab.tip_position == pytest.approx((-0.4, 0.2, 1.5))
        assert lab.output_volts("piezo_z", 1) == pytest.approx(0.3)
        assert microscope.positioner.position() == pytest.approx((-0.4, 0.2, 1.5))
    assert lab.tip_position == (0.0, 0.0, 0.0)


def test_current_falls_with_height_as_the_junction_gives_it(lab, tmp_path):
    with open_lab(lab, tmp_path) as microscope:
        at_origin = np.mean([microscope.readout.read_current() for _ in range(20)])
        microscope.positioner.move_to(along_trajectory(3.0))
        raised = np.mean([microscope.readout.read_current() for _ in range(20)])
    assert at_origin == pytest.approx(1e-9, rel=0.1)
    assert raised / at_origin == pytest.approx(math.exp(-1.0), rel=0.15)


def test_lift_along_the_reference_trajectory_succeeds_within_the_envelope_and_ends_at_zero(lab, tmp_path):
    with open_lab(lab, tmp_path) as microscope:
        episode(microscope, top_angstrom=15.0)
        assert lab.junction.bonded and lab.junction.lifted
        lifted = np.mean([microscope.readout.read_current() for _ in range(5)])
        assert lifted > 0.5e-9 * math.exp(-15.0 / 3.0)  # still bonded: no hundredfold drop
    assert_outputs_at_zero(lab)
    writes = assert_audit_within_envelope(lab.station, tmp_path / "audit.log")
    assert writes["piezo_z:1"][-1][1] == 0.0


def test_straight_retraction_ruptures_the_bond_in_the_lab(lab, tmp_path):
    with open_lab(lab, tmp_path) as microscope:
        microscope.positioner.move_to((0.0, 0.0, 3.0))
        assert not lab.junction.bonded
    assert_outputs_at_zero(lab)


def test_ramp_keeps_to_the_slew_rate_in_the_audit_timestamps(tmp_path):
    with VirtualLab(fast_station(slew_volts_per_s=10.0)).start() as lab:
        with open_lab(lab, tmp_path) as microscope:
            microscope.positioner.move_to((0.0, 0.0, 0.5))  # 0.1 V in 10 steps, 1 ms apart at 10 V/s
    times = [t for t, _ in voltage_writes(tmp_path / "audit.log")["piezo_z:1"][:10]]
    assert min(np.diff(times)) >= 0.001 * 0.9


def test_move_beyond_a_limit_is_refused_and_nothing_is_written(lab, tmp_path):
    with open_lab(lab, tmp_path) as microscope:
        microscope.positioner.move_to((0.0, 0.0, 1.0))
        before = voltage_writes(tmp_path / "audit.log")
        with pytest.raises(LimitError, match=r"refused: channel piezo_z:1 to \+5 V is outside its limits"):
            microscope.positioner.move_to((0.0, 0.0, 25.0))
        assert voltage_writes(tmp_path / "audit.log") == before
        assert lab.tip_position == pytest.approx((0.0, 0.0, 1.0))
    assert_outputs_at_zero(lab)


def test_ctrl_c_in_the_middle_of_a_ramp_still_ends_at_zero(tmp_path):
    calls = []
    moving = False

    def sleep(seconds):  # the pacing's waits during the move: Ctrl-C arrives at the third
        if moving:
            calls.append(seconds)
            if len(calls) == 3:
                raise KeyboardInterrupt

    # At 1 V/s every 0.01 V step waits 10 ms for the slew, and this sleep returns at once: the pacing
    # sleeps before every write of the ramp, however fast or slow the machine (at 1000 V/s it might not).
    with VirtualLab(fast_station(slew_volts_per_s=1.0)).start() as lab:
        microscope = open_microscope(lab.station, audit_path=tmp_path / "audit.log", sleep=sleep)
        moving = True
        with pytest.raises(KeyboardInterrupt):
            try:
                microscope.positioner.move_to((0.0, 0.0, 1.0))
            finally:
                microscope.close()
        assert 0.0 < max(v for _, v in voltage_writes(tmp_path / "audit.log")["piezo_z:1"]) < 0.2
        assert_outputs_at_zero(lab)


# --- faults: each ends with a clear error, and the offsets at zero or the channel named


FAULT_CASES = [
    # kind, instrument, count, the error's message, how it ends
    ("timeout", "piezo_z", 1, r"piezo_z: no reply to ':SYST:ERR\?' within 300 ms", "zero"),
    ("timeout", "piezo_z", None, r"piezo_z: no reply to ':SYST:ERR\?' within 300 ms", "left behind"),
    ("garbage", "piezo_z", 1, r"piezo_z: garbled reply to ':SYST:ERR\?' \(not text\)", "zero"),
    ("drop", "piezo_z", 1, r"piezo_z: (no reply to|lost the connection at) ':(SOUR1:VOLT|SYST:ERR)", "left behind"),
    ("error", "piezo_z", 1, r"""piezo_z reported -222,"Data out of range" after ':SOUR1:VOLT [-+.0-9E]+'""", "zero"),
    ("timeout", "piezo_xy", None, r"piezo_xy: no reply to ':SYST:ERR\?'", "left behind"),
    ("overload", "dmm", 1, r"dmm: amplifier overload \(READ\? returned \+9\.9e\+37\)", "zero"),
    ("timeout", "dmm", 1, r"dmm: no reply to 'READ\?' within 300 ms", "zero"),
    ("garbage", "dmm", 1, r"dmm: garbled reply to 'READ\?'", "zero"),
    ("drop", "dmm", 1, r"dmm: (no reply to|lost the connection at) 'READ\?'", "zero"),
]


@pytest.mark.parametrize("kind, instrument, count, message, ending", FAULT_CASES,
                         ids=[f"{k}-{i}-{'forever' if c is None else 'once'}" for k, i, c, _, _ in FAULT_CASES])
def test_injected_fault_ends_in_the_safe_state_with_a_clear_error(lab, tmp_path, kind, instrument, count, message, ending):
    microscope = open_lab(lab, tmp_path)
    microscope.positioner.move_to(along_trajectory(0.5))
    lab.inject(kind, instrument, after_commands=6, count=count)
    with pytest.raises(InstrumentError, match=message):
        episode(microscope)
    if ending == "zero":
        microscope.close()
        assert_outputs_at_zero(lab)
        assert microscope.positioner.position() == (0.0, 0.0, 0.0)
    else:
        with pytest.raises(LeftBehindError) as info:
            microscope.close()
        assert info.value.left, "no channel named"
        for axis in lab.station.axes.values():
            actual = lab.output_volts(axis.instrument, axis.channel)
            if axis.instrument == instrument:  # the lost one: named, at (within a step of) the voltage it says
                assert f"{axis.channel_id} at" in str(info.value)
                assert abs(actual - info.value.left[axis.channel_id]) <= axis.limits.max_step + 1e-6
            else:  # the others still answer: ramped to zero
                assert axis.channel_id not in info.value.left and actual == 0.0
    assert_audit_within_envelope(lab.station, tmp_path / "audit.log")


def test_fault_after_n_commands_strikes_only_then(lab, tmp_path):
    with open_lab(lab, tmp_path) as microscope:
        fault = lab.inject("overload", after_commands=3)
        for _ in range(3):
            microscope.readout.read_current()
        with pytest.raises(InstrumentError, match="amplifier overload"):
            microscope.readout.read_current()
        assert fault not in lab.faults
        microscope.readout.read_current()  # once only


def test_unknown_fault_is_refused(lab):
    with pytest.raises(ValueError, match="unknown fault 'smoke'"):
        lab.inject("smoke")
