import json
import os
import signal
import subprocess
import sys
import time

RUN_TIMEOUT_S = 180
"""How long a test waits for a lift on an emulated instrument: a guard against a hang, not a timing (on 2 loaded
cores a lift has taken over 60 s)."""


def nanofab(*args, cwd=None, env=None, timeout=300):
    """Run the real console entry point in a subprocess; returns the CompletedProcess."""
    full_env = {k: v for k, v in os.environ.items() if k != "NANOFAB_PROFILES"}  # no leak from the caller
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "nanofab_cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=full_env, timeout=timeout, stdin=subprocess.DEVNULL)


def one_error_line(result, *fragments):
    """The command failed with exit code 2 and one 'nanofab: error:' line naming the problem, no traceback."""
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("nanofab: error:"), lines[0]
    assert "Traceback" not in result.stderr + result.stdout
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def run_in_process(capsys, *argv):
    """Run the console entry point in this process (so a test can monkeypatch it): (exit code, stdout, stderr)."""
    from nanofab_cli.cli import main

    try:
        main(list(argv))
        code = 0
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def kill_mid_episode(command, log, episode, timeout=120):
    """Start a `lift` (command, logging steps to `log`), and SIGKILL it in the middle of episode `episode` or later."""
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if log.exists():
                lines = log.read_text().splitlines()
                episodes = [json.loads(line)["episode"] for line in lines[:-1]]
                if episodes and max(episodes) >= episode and json.loads(lines[-2])["state"] == "continue":
                    break
            time.sleep(0.05)
        else:
            raise AssertionError(f"the lift did not get to episode {episode}")
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
