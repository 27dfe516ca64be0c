"""`nanofab lift` end to end through the console entry point, on the simulated microscope."""

import json
import signal
import subprocess
import sys
import time

import pytest

from nanofab_cli.store import TipStore, load_pretrained
from tests.cli.helpers import kill_mid_episode, nanofab, one_error_line


def test_a_seeded_lift_succeeds_through_the_cli_and_says_it_is_simulated(tmp_path):
    log = tmp_path / "steps.jsonl"
    result = nanofab("lift", "--tip", "D", "--agent", "fresh", "--profiles", str(tmp_path), "--seed", "0",
                     "--tip-strength", "2.5", "--log", str(log))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0].startswith("lift: on the simulated microscope")
    assert "success" in result.stdout
    steps = [json.loads(line) for line in log.read_text().splitlines()]
    assert steps[-1]["state"] == "success" and steps[-1]["position"][2] >= 14.0
    assert {"time", "position", "action", "current", "reward", "state"} <= set(steps[0])
    memory = TipStore.for_tip(tmp_path, "D").load()
    assert memory.experiments[-1]["state"] == "success"
    assert len(memory.episodes) == len({(s["experiment"], s["episode"]) for s in steps})


def test_killed_mid_episode_the_profile_is_intact_and_the_lift_resumes(tmp_path):
    log = tmp_path / "steps.jsonl"
    command = [sys.executable, "-m", "nanofab_cli", "lift", "--tip", "K", "--agent", "fresh", "--profiles",
               str(tmp_path), "--seed", "1", "--log", str(log)]
    kill_mid_episode(command, log, 4)
    store = TipStore.for_tip(tmp_path, "K")
    saved = store.load()  # intact
    done = len(saved.episodes)
    assert done >= 3
    assert [e["episode"] for e in saved.episodes] == list(range(1, done + 1))
    assert int(saved.agent_state["episodes"][0]) == done
    result = nanofab("lift", "--tip", "K", "--profiles", str(tmp_path), "--seed", "1", "--max-episodes", str(done + 2))
    assert f"resuming experiment 1 at episode {done + 1}" in result.stdout, result.stdout
    after = store.load()
    assert [e["episode"] for e in after.episodes] == list(range(1, len(after.episodes) + 1))
    assert after.episodes[:done] == saved.episodes
    assert int(after.agent_state["episodes"][0]) == len(after.episodes)
    assert int(after.agent_state["experience"]["size"][0]) == sum(e["steps"] for e in after.episodes)


def test_a_tip_in_use_is_refused(tmp_path):
    holder = TipStore.for_tip(tmp_path, "L")
    holder.lock()
    try:
        result = nanofab("lift", "--tip", "L", "--profiles", str(tmp_path))
    finally:
        holder.unlock()
    one_error_line(result, "tip L is in use")


def test_a_damaged_profile_is_reported_by_file_and_not_overwritten(tmp_path):
    result = nanofab("lift", "--tip", "M", "--agent", "fresh", "--profiles", str(tmp_path), "--max-episodes", "1")
    assert result.returncode in (0, 1), result.stderr
    folder = TipStore.for_tip(tmp_path, "M").current_generation()
    (folder / "experience.npz").write_bytes(b"garbage")
    before = sorted(p.name for p in folder.parent.iterdir())
    result = nanofab("lift", "--tip", "M", "--profiles", str(tmp_path))
    one_error_line(result, "experience.npz", "damaged")
    assert sorted(p.name for p in folder.parent.iterdir()) == before
    assert (folder / "experience.npz").read_bytes() == b"garbage"


def test_existing_memory_is_not_replaced_without_the_flag(tmp_path):
    assert nanofab("lift", "--tip", "R", "--agent", "fresh", "--profiles", str(tmp_path),
                   "--max-episodes", "1").returncode in (0, 1)
    result = nanofab("lift", "--tip", "R", "--agent", "pretrained", "--profiles", str(tmp_path))
    one_error_line(result, "--replace-memory")


def test_pretrained_starts_from_the_shipped_memory_from_any_directory(tmp_path):
    shipped = load_pretrained()
    elsewhere = tmp_path / "somewhere"
    elsewhere.mkdir()
    result = nanofab("lift", "--tip", "P", "--agent", "pretrained", "--max-episodes", "1", cwd=elsewhere,
                     env={"NANOFAB_PROFILES": str(tmp_path / "root")})
    assert result.returncode in (0, 1), result.stderr
    memory = TipStore.for_tip(tmp_path / "root", "P").load()
    assert memory.origin == "pretrained"
    shipped_size = int(shipped.agent_state["experience"]["size"][0])
    assert int(memory.agent_state["experience"]["size"][0]) == shipped_size + memory.episodes[0]["steps"]
    assert int(memory.agent_state["episodes"][0]) == int(shipped.agent_state["episodes"][0]) + 1
    assert int(memory.agent_state["experience"]["inherited"][0]) == shipped_size  # the shipped part is another tip's


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--tip", "a/b"], "invalid tip name"),
        (["--tip", "D", "--bogus"], "--bogus"),
        (["--tip", "D", "--max-episodes", "0"], "--max-episodes"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, fragment):
    one_error_line(nanofab("lift", *args, "--profiles", str(tmp_path)), fragment)


def test_an_unwritable_profiles_root_is_one_line(tmp_path):
    (tmp_path / "afile").write_text("not a folder")
    one_error_line(nanofab("lift", "--tip", "D", "--profiles", str(tmp_path / "afile" / "root")), "cannot be written")


def _start_lift(tmp_path, tip, *extra, preexec_fn=None):
    log = tmp_path / f"{tip}.jsonl"
    command = [sys.executable, "-m", "nanofab_cli", "lift", "--tip", tip, "--agent", "fresh", "--profiles",
               str(tmp_path), "--seed", "1", "--log", str(log), *extra]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               stdin=subprocess.DEVNULL, preexec_fn=preexec_fn)
    return process, log


def _wait_for_episode(process, log, episode):
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        lines = log.read_text().splitlines()[:-1] if log.exists() else []  # the last may be half written
        if lines and json.loads(lines[-1])["episode"] >= episode:
            return
        time.sleep(0.02)
    pytest.fail(f"the lift did not get to episode {episode}")


def test_after_sigterm_the_episodes_printed_are_the_episodes_saved(tmp_path):
    process, log = _start_lift(tmp_path, "S")
    try:
        _wait_for_episode(process, log, 4)
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 3, err
    assert err.strip().startswith("nanofab: stopped: terminated (SIGTERM)"), err
    saved = TipStore.for_tip(tmp_path, "S").load().episodes
    printed = [line for line in out.splitlines() if line.startswith("experiment 1 episode ")]
    assert [int(line.split()[3].rstrip(":")) for line in printed] == [e["episode"] for e in saved]
    assert f"│ stopped │ {len(saved)} " in out  # the summary's count of episodes


def test_a_lift_started_with_sighup_ignored_as_by_nohup_outlives_its_terminal(tmp_path):
    process, log = _start_lift(tmp_path, "N", "--max-episodes", "3",
                               preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    try:
        _wait_for_episode(process, log, 2)
        process.send_signal(signal.SIGHUP)
        out, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode in (0, 1), err  # the experiment ran to its end
    assert err == ""
    assert TipStore.for_tip(tmp_path, "N").load().experiments[-1]["state"] in ("success", "limit")


def test_the_simulated_microscopes_tip_takes_the_transforms_and_the_experiment_records_them(tmp_path):
    plain = nanofab("lift", "--tip", "P", "--agent", "fresh", "--profiles", str(tmp_path), "--seed", "3",
                    "--tip-strength", "2.5", "--max-episodes", "2")
    turned = nanofab("lift", "--tip", "T", "--agent", "fresh", "--profiles", str(tmp_path), "--seed", "3",
                     "--tip-strength", "2.5", "--max-episodes", "2", "--turn", "90", "--mirror", "--bend", "30",
                     "--steepness", "1.2")
    assert plain.returncode in (0, 1) and turned.returncode in (0, 1), turned.stderr  # 1: no success in 2 episodes
    assert "turned 90°" in turned.stdout and "mirrored" in turned.stdout
    recorded = TipStore.for_tip(tmp_path, "T").load().experiments[-1]["settings"]["simulated_tip"]
    assert (recorded["turn_degrees"], recorded["mirror"], recorded["bend_degrees"], recorded["steepness"]) == \
        (90.0, True, 30.0, 1.2)
    paths = [[e["trajectory"] for e in TipStore.for_tip(tmp_path, tip).load().episodes] for tip in ("P", "T")]
    assert paths[0] != paths[1]  # the same agent and seed, another corridor


def test_a_transform_of_the_simulated_tip_that_is_not_a_number_is_one_line(tmp_path):
    result = nanofab("lift", "--tip", "T", "--agent", "fresh", "--profiles", str(tmp_path), "--turn", "north")
    assert result.returncode == 2
    one_error_line(result, "--turn")
    assert not (tmp_path / "tips" / "T").exists()
