"""`nanofab lift --station` end to end on the virtual lab: the console entry point, pyvisa-py sockets, faults.

Each test starts its own lab on free ports of 127.0.0.1 and writes the shipped virtual-lab station,
rewritten to those ports, into tmp_path. Faults are armed while the lift runs, once its step log
shows the second episode under way, so that one episode is saved and one is in progress.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import pytest

from nanofab_cli.episode.session import starting_memory
from nanofab_cli.store import TipStore
from tests.cli.helpers import RUN_TIMEOUT_S, nanofab
from tests.cli.lab import (
    WIDE_TIP,
    assert_within_envelope,
    audit_logs,
    output_history,
    outputs,
    running_lab,
    voltage_writes_in_audit,
    voltage_writes_seen_by_lab,
    write_station,
)

TIP = "D"


def lift_args(station, profiles, *extra):
    """`nanofab lift` of tip D on a station file, seeded."""
    return ["lift", "--station", str(station), "--tip", TIP, "--profiles", str(profiles), "--seed", "0", *extra]


def lift(station, profiles, *extra):
    return nanofab(*lift_args(station, profiles, *extra), timeout=RUN_TIMEOUT_S)


def steps_logged(log_path):
    """The complete lines of a lift's --log file."""
    if not log_path.exists():
        return []
    return [json.loads(line) for line in log_path.read_text().splitlines(keepends=True) if line.endswith("\n")]


def lift_with_fault(lab, station, profiles, kind, instrument, count=1, after_commands=4):
    """Run a fresh lift; when its second episode is under way, arm a fault on `instrument`."""
    log_path = profiles / "steps.jsonl"
    command = [sys.executable, "-m", "nanofab_cli", *lift_args(station, profiles, "--agent", "fresh", "--log", str(log_path))]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               stdin=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + RUN_TIMEOUT_S
        while not any(step["episode"] >= 2 for step in steps_logged(log_path)):
            if process.poll() is not None:
                out, err = process.communicate()
                pytest.fail(f"the lift ended (exit {process.returncode}) before episode 2:\n{out}\n{err}")
            assert time.monotonic() < deadline, "the lift did not get to episode 2"
            time.sleep(0.01)
        fault = lab.inject(kind, instrument, after_commands=after_commands, count=count)
        out, err = process.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    return subprocess.CompletedProcess(command, process.returncode, out, err), fault


def the_error_line(result, code=3):
    """The run failed with exit `code` (3: an instrument problem) and one 'nanofab: error:' line, no traceback."""
    assert result.returncode == code, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr + result.stdout, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("nanofab: error:"), lines[0]
    return lines[0]


LEFT_BEHIND = re.compile(r"(\S+:\d+) at ([-+][0-9.e+-]+) V")


def assert_offsets_safe(lab, line):
    """Every channel is at 0 V on the lab, except channels the error line names as left behind, at the voltage named."""
    named = {}
    if "left behind:" in line:
        named = {channel: float(volts) for channel, volts in LEFT_BEHIND.findall(line.split("left behind:", 1)[1])}
        assert named, line
    steps = {a.channel_id: a.limits.max_step for a in lab.base_station.axes.values()}
    for channel, volts in outputs(lab).items():
        if channel in named:  # the lost instrument took the last write, or not: within one step of what is said
            assert abs(volts - named[channel]) <= steps[channel] + 1e-6, (channel, volts, line)
        else:
            assert volts == 0.0, (channel, volts, line)
    return named


def assert_profile_whole(profiles, at_least=1):
    """The tip's profile loads, its episodes are all complete, and the agent's memory is exactly theirs."""
    store = TipStore.for_tip(profiles, TIP)
    memory = store.load()
    episodes = memory.episodes
    assert len(episodes) >= at_least
    assert [e["episode"] for e in episodes] == list(range(1, len(episodes) + 1))
    for e in episodes:
        assert e["outcome"] in ("rupture", "success") and e["ended"], e
        assert len(e["trajectory"]) == e["steps"] + 1
    assert int(memory.agent_state["episodes"][0]) == len(episodes)
    assert int(memory.agent_state["experience"]["size"][0]) == sum(e["steps"] for e in episodes)
    store.lock()  # the lift let go of the tip
    store.unlock()
    return memory


# --- a whole lift


def test_a_full_lift_on_the_virtual_lab_succeeds_within_the_envelope_and_ends_at_zero(tmp_path):
    profiles = tmp_path / "profiles"
    with running_lab(tip_strength=WIDE_TIP) as lab:
        station = write_station(lab, tmp_path / "station.yaml")
        history = output_history(lab)
        result = lift(station, profiles, "--agent", "fresh", "--max-episodes", "40")
        assert result.returncode == 0, (result.stdout, result.stderr)
        assert "simulated" not in result.stdout.splitlines()[0]
        assert "success" in result.stdout
        assert all(volts == 0.0 for volts in outputs(lab).values()), outputs(lab)
        assert lab.tip_position == (0.0, 0.0, 0.0) and lab.junction.bonded
        seen = voltage_writes_seen_by_lab(lab)
    memory = TipStore.for_tip(profiles, TIP).load()
    assert memory.experiments[-1]["state"] == "success"
    assert memory.episodes[-1]["outcome"] == "success"
    [audit] = audit_logs(profiles, TIP)
    writes = voltage_writes_in_audit(audit)
    assert_within_envelope(writes, station)
    assert max(writes["piezo_z:1"]) >= 14.0 / 5.0 - 1e-6  # z reached the success height through the lab
    assert writes == seen  # every level the lab took is in the audit log, in order
    assert_within_envelope(history, station)  # and the outputs themselves never stepped further


# --- injected faults: each ends with one clear line, the offsets at zero (or named), the profile whole


FAULT_CASES = [
    # id, kind, instrument, count (None: for ever), what the error line must say
    ("timeout", "timeout", "piezo_z", 1, r"piezo_z: no reply to ':SYST:ERR\?' within 300 ms"),
    ("hung-source", "timeout", "piezo_z", None, r"piezo_z: no reply to '.*left behind: piezo_z:1 at"),
    ("garbage", "garbage", "dmm", 1, r"dmm: garbled reply to 'READ\?'"),
    ("dropped-connection", "drop", "piezo_z", 1,
     r"piezo_z: (no reply to|lost the connection at) ':(SOUR1:VOLT|SYST:ERR).*left behind: piezo_z:1 at"),
    ("dropped-xy-connection", "drop", "piezo_xy", 1,
     r"piezo_xy: (no reply to|lost the connection at) ':(SOUR[12]:VOLT|SYST:ERR).*left behind: piezo_xy:[12] at"),
    ("error-queue", "error", "piezo_z", 1, r"""piezo_z reported -222,"Data out of range" after ':SOUR1:VOLT [-+.0-9E]+'"""),
    ("overload", "overload", "dmm", 1, r"dmm: amplifier overload \(READ\? returned \+9\.9e\+37\)"),
]


@pytest.mark.parametrize("kind, instrument, count, message", [c[1:] for c in FAULT_CASES],
                         ids=[c[0] for c in FAULT_CASES])
def test_an_injected_fault_ends_safely_with_one_line_and_the_profile_whole(tmp_path, kind, instrument, count, message):
    profiles = tmp_path / "profiles"
    with running_lab() as lab:
        station = write_station(lab, tmp_path / "station.yaml")
        history = output_history(lab)
        result, fault = lift_with_fault(lab, station, profiles, kind, instrument, count)
        assert fault.seen > fault.after_commands, "the fault never struck"
        line = the_error_line(result)
        assert re.search(message, line), line
        assert f"the profile of tip {TIP} is intact" in line
        named = assert_offsets_safe(lab, line)
    if kind == "drop" or count is None:  # the lost instrument's channels, and only those, are named
        assert named and all(channel.startswith(f"{instrument}:") for channel in named), line
    else:
        assert not named, line
    assert_profile_whole(profiles)
    [audit] = audit_logs(profiles, TIP)
    if named:  # the drivers' warnings on the way are kept in the run's folder, not printed before the one line
        assert "could not return to zero" in (audit.parent / "lift.log").read_text()
    # A write the instrument refused is in the audit log, so steps are judged on the outputs themselves.
    assert_within_envelope(voltage_writes_in_audit(audit), station, steps=False, left_behind=named)
    assert_within_envelope(history, station, left_behind=named)


@pytest.mark.parametrize(
    "axis, field, volts",
    [("z", "max_volts", 0.4), ("x", "min_volts", -0.02)],
    ids=["z-limit", "lateral-limit"],
)
def test_a_move_across_a_channel_limit_is_refused_and_ends_at_zero(tmp_path, axis, field, volts):
    profiles = tmp_path / "profiles"

    def small_limit(data):
        data["axes"][axis][field] = volts

    with running_lab() as lab:
        station = write_station(lab, tmp_path / "station.yaml", small_limit)
        history = output_history(lab)
        result = lift(station, profiles, "--agent", "fresh")
        line = the_error_line(result)
        channel = lab.base_station.axes[axis].channel_id
        assert re.search(rf"refused: channel {channel} to [-+][0-9.]+ V is outside its limits", line), line
        assert "nothing was written" in line
        assert all(v == 0.0 for v in outputs(lab).values()), outputs(lab)
        seen = voltage_writes_seen_by_lab(lab)[channel]
    limit = {"max_volts": max, "min_volts": min}[field](seen)  # the lab never saw the limit crossed
    assert (limit <= volts + 1e-9) if field == "max_volts" else (limit >= volts - 1e-9)
    assert_profile_whole(profiles, at_least=0)
    [audit] = audit_logs(profiles, TIP)
    assert_within_envelope(voltage_writes_in_audit(audit), station)
    assert_within_envelope(history, station)


def test_after_a_fault_the_same_command_resumes_the_experiment(tmp_path):
    profiles = tmp_path / "profiles"
    with running_lab() as lab:
        station = write_station(lab, tmp_path / "station.yaml")
        result, _ = lift_with_fault(lab, station, profiles, "overload", "dmm")
        the_error_line(result)
        saved = assert_profile_whole(profiles)
        done = len(saved.episodes)
        again = lift(station, profiles, "--max-episodes", str(done + 1))
        assert again.returncode in (0, 1), again.stderr
        assert f"resuming experiment 1 at episode {done + 1}" in again.stdout, again.stdout
        assert all(v == 0.0 for v in outputs(lab).values())
    after = assert_profile_whole(profiles, at_least=done + 1)
    assert after.episodes[:done] == saved.episodes


def test_a_dry_run_sends_nothing_and_leaves_the_tip_memory_as_it_was(tmp_path):
    profiles = tmp_path / "profiles"
    store = TipStore.for_tip(profiles, TIP)
    store.save(starting_memory(TIP, "fresh", seed=0))
    before = {p.relative_to(store.folder): p.read_bytes() for p in store.folder.rglob("*") if p.is_file()}
    with running_lab() as lab:
        station = write_station(lab, tmp_path / "station.yaml")
        result = lift(station, profiles, "--dry-run", "--max-episodes", "2")
        assert result.returncode in (0, 1), (result.stdout, result.stderr)
        assert lab.received == [] and lab.amplifier.received == []
    assert "dry run: nothing is sent" in result.stdout
    after = {p.relative_to(store.folder): p.read_bytes() for p in store.folder.rglob("*")
             if p.is_file() and p.parts[-3:-2] != ("runs",) and p.name != "lock"}
    assert after == {name: data for name, data in before.items() if name.name != "lock"}
    [audit] = audit_logs(profiles, TIP)  # what it would have sent is logged
    audited = [line.split("\t") for line in audit.read_text().splitlines()]
    assert audited and all(instrument.endswith("(dry run)") for _, instrument, _ in audited)
    assert any(command.startswith(":SOUR1:VOLT ") for _, _, command in audited)


# --- a bad station file: nothing is sent


def _missing_step(data):
    del data["axes"]["z"]["max_step_volts"]


def _positive_minimum(data):
    data["axes"]["x"]["min_volts"] = 0.5


def _unknown_driver(data):
    data["instruments"]["dmm"]["driver"] = "keithley_2000"


@pytest.mark.parametrize(
    "edit, field",
    [(_missing_step, "axes.z.max_step_volts: missing"),
     (_positive_minimum, "axes.x.min_volts: must be <= 0 V"),
     (_unknown_driver, "instruments.dmm.driver: unknown driver 'keithley_2000'")],
    ids=["missing-field", "bad-limit", "unknown-driver"],
)
def test_a_bad_station_file_is_one_line_naming_file_and_field_and_nothing_is_sent(tmp_path, edit, field):
    profiles = tmp_path / "profiles"
    with running_lab() as lab:
        station = write_station(lab, tmp_path / "station.yaml", edit)
        result = lift(station, profiles, "--agent", "fresh")
        line = the_error_line(result, code=2)
        assert f"{station}: {field}" in line, line
        assert lab.received == [] and lab.open_connections() == {name: 0 for name in lab.ports}
    assert not (profiles / "tips" / TIP).exists()


def test_a_station_file_that_is_not_yaml_is_one_line_naming_file_and_line(tmp_path):
    profiles = tmp_path / "profiles"
    station = tmp_path / "station.yaml"
    station.write_text("instruments:\n  dmm: {driver: keysight_dmm\naxes: [\n")
    result = lift(station, profiles)
    line = the_error_line(result, code=2)
    assert re.search(rf"{re.escape(str(station))}: line \d+: not valid YAML", line), line
    assert not (profiles / "tips" / TIP).exists()
