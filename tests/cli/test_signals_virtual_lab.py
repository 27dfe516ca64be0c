"""Every stop signal during `nanofab lift --station` on the virtual lab: offsets at zero, one line, exit 3, resumable.

Each signal is sent while the second episode is under way, with the tip away from the origin; the
final voltages are read back from the lab itself. Ctrl-C twice is sent as at a terminal: the lift runs
on a pseudo-terminal, the first Ctrl-C pauses it at the prompt, the second stops it there.
"""

from __future__ import annotations

import os
import pty
import signal
import subprocess
import sys
import threading
import time

import pytest

from drivers.signals import describe
from tests.cli.helpers import RUN_TIMEOUT_S
from tests.cli.lab import assert_within_envelope, output_history, outputs, running_lab, write_station
from tests.cli.test_lift_virtual_lab import TIP, assert_profile_whole, lift, lift_args, steps_logged

PROMPT = "resume, discard or quit?"


def stopped_line(signum):
    return (f"nanofab: stopped: {describe(signum)}; the tip is at the origin and tip {TIP}'s profile is saved; "
            "run the same command to resume")


def default_stop_signals():
    """In the child: every stop signal at its default, as at a terminal (a background test run inherits SIGINT ignored)."""
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
        signal.signal(signum, signal.SIG_DFL)


class Terminal:
    """A pseudo-terminal for the lift's stdin and stdout; what the lift writes on it is collected."""

    def __init__(self):
        self.master, self.slave = pty.openpty()
        self.text = ""
        self._reader = threading.Thread(target=self._read, daemon=True)

    def _read(self):
        while True:
            try:
                chunk = os.read(self.master, 4096)
            except OSError:  # the lift has exited and closed its side
                return
            if not chunk:
                return
            self.text += chunk.decode(errors="replace")

    def started(self):
        os.close(self.slave)  # the lift holds its own copy
        self._reader.start()

    def wait_for(self, text, process, timeout_s=RUN_TIMEOUT_S):
        deadline = time.monotonic() + timeout_s
        while text not in self.text:
            assert process.poll() is None, f"the lift ended (exit {process.returncode}) before showing {text!r}"
            assert time.monotonic() < deadline, f"no {text!r} on the terminal:\n{self.text[-2000:]}"
            time.sleep(0.01)

    def close(self):
        self._reader.join(timeout=5)
        os.close(self.master)


def start_lift(station, profiles, terminal=None):
    """A fresh lift of tip D with a step log; on `terminal` (stdin and stdout), or without one."""
    log_path = profiles / "steps.jsonl"
    command = [sys.executable, "-m", "nanofab_cli", *lift_args(station, profiles, "--agent", "fresh", "--log", str(log_path))]
    if terminal is None:
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                   stdin=subprocess.DEVNULL, preexec_fn=default_stop_signals)
    else:
        process = subprocess.Popen(command, stdin=terminal.slave, stdout=terminal.slave, stderr=subprocess.PIPE,
                                   text=True, preexec_fn=default_stop_signals, env={**os.environ, "COLUMNS": "100"})
        terminal.started()
    return process, log_path


def wait_mid_episode_two(process, log_path):
    """Until the step log shows episode 2 under way: one episode saved, one in progress, the tip off the origin."""
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while True:
        steps = steps_logged(log_path)
        if steps and steps[-1]["episode"] >= 2 and steps[-1]["state"] == "continue":
            return
        if process.poll() is not None:
            pytest.fail(f"the lift ended (exit {process.returncode}) before episode 2: {process.stderr.read()}")
        assert time.monotonic() < deadline, "the lift did not get to episode 2"
        time.sleep(0.005)


def finish(process):
    try:
        out, err = process.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    return out, err


def assert_resumes(station, profiles, lab):
    """The profile is whole, and the same command resumes the experiment at the next episode, ending at zero."""
    saved = assert_profile_whole(profiles)
    done = len(saved.episodes)
    again = lift(station, profiles, "--max-episodes", str(done + 1))
    assert again.returncode in (0, 1), (again.stdout, again.stderr)
    assert f"resuming experiment 1 at episode {done + 1}" in again.stdout, again.stdout
    assert all(volts == 0.0 for volts in outputs(lab).values()), outputs(lab)
    after = assert_profile_whole(profiles, at_least=done + 1)
    assert after.episodes[:done] == saved.episodes


def stop_by(signum, station, profiles):
    """A lift sent `signum` mid-episode, without a terminal; (exit code, stderr)."""
    process, log_path = start_lift(station, profiles)
    wait_mid_episode_two(process, log_path)
    process.send_signal(signum)
    _, err = finish(process)
    return process.returncode, err


def ctrl_c_twice(station, profiles):
    """A lift on a terminal: Ctrl-C mid-episode pauses it at the prompt, Ctrl-C at the prompt stops it."""
    terminal = Terminal()
    try:
        process, log_path = start_lift(station, profiles, terminal)
        try:
            wait_mid_episode_two(process, log_path)
            process.send_signal(signal.SIGINT)
            terminal.wait_for(PROMPT, process)
            process.send_signal(signal.SIGINT)
        finally:
            _, err = finish(process)
    finally:
        terminal.close()
    return process.returncode, err


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT],
                         ids=["SIGINT-twice", "SIGTERM", "SIGHUP", "SIGQUIT"])
def test_a_stop_signal_mid_episode_ends_at_zero_with_one_line_and_exit_3_and_the_lift_resumes(tmp_path, signum):
    profiles = tmp_path / "profiles"
    with running_lab() as lab:
        station = write_station(lab, tmp_path / "station.yaml")
        history = output_history(lab)
        if signum == signal.SIGINT:
            code, err = ctrl_c_twice(station, profiles)
        else:
            code, err = stop_by(signum, station, profiles)
        assert code == 3, (code, err)
        assert "Traceback" not in err
        assert [line for line in err.splitlines() if line.strip()] == [stopped_line(signum)], err
        assert outputs(lab) == {channel: 0.0 for channel in outputs(lab)}
        assert_within_envelope(history, station)  # and on the way there, never a step too large
        assert_resumes(station, profiles, lab)


def test_a_hangup_with_the_terminal_gone_still_ends_at_zero_with_the_profile_saved(tmp_path):
    """SIGHUP as a dropped connection sends it: stdout and stderr lead nowhere, every write to them fails."""
    profiles = tmp_path / "profiles"
    with running_lab() as lab:
        station = write_station(lab, tmp_path / "station.yaml")
        process, log_path = start_lift(station, profiles)
        try:
            wait_mid_episode_two(process, log_path)
            process.stdout.close()
            process.stderr.close()
            process.send_signal(signal.SIGHUP)
            code = process.wait(timeout=RUN_TIMEOUT_S)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
        assert code == 3
        assert outputs(lab) == {channel: 0.0 for channel in outputs(lab)}
        assert_resumes(station, profiles, lab)


def test_more_signals_while_it_stops_do_not_cut_the_return_to_the_origin_short(tmp_path):
    profiles = tmp_path / "profiles"
    with running_lab() as lab:
        station = write_station(lab, tmp_path / "station.yaml")
        history = output_history(lab)
        process, log_path = start_lift(station, profiles)
        wait_mid_episode_two(process, log_path)
        burst = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT, signal.SIGQUIT, signal.SIGTERM)
        for signum in burst:
            if process.poll() is None:
                process.send_signal(signum)
            time.sleep(0.002)
        _, err = finish(process)
        assert process.returncode == 3, err
        # One line, naming the signal it stopped for. Which one that is depends on the machine's load: signals
        # that arrive before the interpreter runs its handlers are handled in order of their numbers, so on a
        # busy machine SIGHUP (1) comes before the SIGTERM (15) sent 2 ms earlier.
        assert [line for line in err.splitlines() if line.strip()] in [[stopped_line(s)] for s in burst], err
        assert outputs(lab) == {channel: 0.0 for channel in outputs(lab)}
        assert_within_envelope(history, station)
        assert_profile_whole(profiles)
