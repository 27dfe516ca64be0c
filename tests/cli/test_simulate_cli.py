"""`nanofab simulate` through the console entry point."""

import glob
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from nanofab_cli.benchmark.results import read_results
from tests.cli.helpers import nanofab, one_error_line, run_in_process

QUICK = ["--tip-strength", "2.5", "--max-episodes", "30"]


def without_times(document):
    document = json.loads(json.dumps(document))
    document.pop("wall_time_s")
    for variant in document["variants"]:
        variant.pop("wall_time_s")
    return document


def test_a_short_seeded_run_of_a_few_agents_succeeds_and_writes_the_results(tmp_path):
    out = tmp_path / "r.json"
    result = nanofab("simulate", "--runs", "3", "--seed", "1", *QUICK, "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "Fig. 2D" in result.stdout
    document = read_results(out)
    (variant,) = document["variants"]
    assert variant["variant"] == "both"
    runs = variant["runs"]
    solved = [r for r in runs if r["n"] is not None]
    assert len(runs) == 3 and len(solved) >= 2
    for r in solved:
        assert len(r["episode_lengths"]) == r["n"]
        assert len(r["ruptures"]) == r["n"] - 1  # every episode before the success ruptured
        assert r["success_trajectory"][-1][2] >= 14.0
    for r in runs:
        if r["n"] is None:
            assert len(r["episode_lengths"]) == len(r["ruptures"]) == 30
    assert document["settings"]["seed"] == 1 and document["versions"]["torch"]
    assert variant["statistics"]["successes"] == len(solved)


def test_the_same_seed_gives_the_same_results(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for out in (a, b):
        assert nanofab("simulate", "--runs", "2", "--seed", "7", *QUICK, "--out", str(out)).returncode == 0
    assert without_times(read_results(a)) == without_times(read_results(b))


@pytest.mark.parametrize(
    "content, fragment",
    [("", "at least two points"), ("0 0 0\n1 2 x\n", "not a number"), ("0 0 0\n1 2\n", "expected 3 columns")],
)
def test_a_malformed_trajectory_is_one_line(tmp_path, content, fragment):
    path = tmp_path / "t.txt"
    path.write_text(content)
    one_error_line(nanofab("simulate", "--trajectory", str(path)), str(path), fragment)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--trajectory", "/no/such/file.txt"], "no such trajectory file"),
        (["--runs", "0"], "--runs"),
        (["--agent", "greedy"], "--agent"),
        (["--tip-strength", "-1"], "--tip-strength"),
        (["--save-agent", "x", "--agent", "all"], "--save-agent"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, fragment):
    one_error_line(nanofab("simulate", *args), fragment)


@pytest.mark.parametrize("text, fragment", [
    ("bend_degrees: [90, 10]\n", "bend_degrees: low 90 is above high 10"),
    ("strength: [0.01, 0.02]\n", "run 0: no tip the lattice can lift in 200 draws"),
    ("turn: 5\n", "turn: unknown field"),
])
def test_a_bad_tip_ranges_file_is_one_line_naming_the_file_and_field(tmp_path, text, fragment):
    path = tmp_path / "ranges.yaml"
    path.write_text(text)
    one_error_line(nanofab("simulate", "--runs", "2", "--tips", str(path)), fragment)


def test_the_single_tips_transforms_are_recorded_and_make_it_another_tip(tmp_path):
    plain, turned = tmp_path / "plain.json", tmp_path / "turned.json"
    common = ["--runs", "2", "--agent", "both", "--max-episodes", "3", "--seed", "2"]
    assert nanofab("simulate", *common, "--out", str(plain)).returncode == 0
    result = nanofab("simulate", *common, "--turn", "90", "--mirror", "--bend", "-30", "--steepness", "1.2",
                     "--out", str(turned))
    assert result.returncode == 0, result.stderr
    assert "steepness 1.2, bent -30°, mirrored, turned 90°" in result.stdout + result.stderr
    settings = read_results(turned)["settings"]
    assert (settings["turn_degrees"], settings["mirror"], settings["bend_degrees"], settings["steepness"],
            settings["tips"]) == (90.0, True, -30.0, 1.2, "single")
    assert read_results(plain)["variants"][0]["runs"] != read_results(turned)["variants"][0]["runs"]


def test_a_population_from_a_ranges_file_records_each_runs_tip(tmp_path):
    ranges, out = tmp_path / "ranges.yaml", tmp_path / "r.json"
    ranges.write_text("turn_degrees: [10, 20]\nmirror_probability: 1\nstrength: [2, 3]\n")
    result = nanofab("simulate", "--runs", "3", "--agent", "both", "--max-episodes", "3", "--tips", str(ranges),
                     "--out", str(out))
    assert result.returncode == 0, result.stderr
    document = read_results(out)
    assert document["settings"]["tips"] == "population" and document["settings"]["tip_ranges"] == str(ranges)
    tips = document["population"]["tips"]
    assert [t["run"] for t in tips] == [0, 1, 2]
    assert all(10 <= t["turn_degrees"] <= 20 and t["mirror"] and 2 <= t["strength"] <= 3 for t in tips)
    assert nanofab("report", str(out)).returncode == 0


def test_an_unwritable_results_path_is_refused_before_running(tmp_path):
    (tmp_path / "file").write_text("x")
    one_error_line(nanofab("simulate", "--out", str(tmp_path / "file" / "r.json")), "cannot be written")


def test_all_variants_run_side_by_side_and_each_matches_its_own_run(tmp_path):
    together, alone = tmp_path / "all.json", tmp_path / "both.json"
    quick = ["--runs", "2", "--seed", "3", "--tip-strength", "2.5", "--max-episodes", "6"]
    result = nanofab("simulate", "--agent", "all", *quick, "--out", str(together))
    assert result.returncode == 0, result.stderr
    assert nanofab("simulate", "--agent", "both", *quick, "--out", str(alone)).returncode == 0
    variants = read_results(together)["variants"]
    assert [v["variant"] for v in variants] == ["both", "model-based", "rupture-avoidance", "baseline"]
    assert variants[0]["runs"] == read_results(alone)["variants"][0]["runs"]
    for line in ("both", "model-based", "rupture-avoidance", "baseline"):
        assert line in result.stdout


def test_ctrl_c_stops_every_shard_at_once_with_one_line_and_writes_nothing(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "r.json"
    process = subprocess.Popen(
        [sys.executable, "-m", "nanofab_cli", "simulate", "--runs", "8", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL,
        start_new_session=True,  # its own process group, as a terminal's Ctrl-C reaches it
        # a test run in the background inherits an ignored SIGINT; a terminal's command does not
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(8)  # the shard workers have started and are computing
    os.killpg(process.pid, signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, (process.returncode, stderr)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert lines == ["nanofab: error: aborted: interrupted (Ctrl-C); nothing was written"], stderr
    assert "Traceback" not in stdout + stderr
    assert not out.exists()
    deadline = time.monotonic() + 20  # no worker is left running in the group (orphans are reaped late)
    while time.monotonic() < deadline:
        try:
            os.killpg(process.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.5)
    else:
        pytest.fail("a process of the interrupted simulate is still alive")


@pytest.mark.parametrize("flag, recorded", [("--paper-target", False), ("--bounded-target", True), (None, None)])
def test_the_target_given_or_not_is_recorded_in_the_results(tmp_path, flag, recorded):
    out = tmp_path / "r.json"
    result = nanofab("simulate", "--runs", "1", "--tip-strength", "2.5", "--max-episodes", "2",
                     *([flag] if flag else []), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert read_results(out)["settings"]["bounded_target"] is recorded


def test_agent_options_reach_the_agents_and_are_recorded_in_the_results(tmp_path):
    runs = {}
    for particles in ("64", "65"):
        out = tmp_path / f"r{particles}.json"
        result = nanofab("simulate", "--agent", "plan", "--runs", "2", "--max-episodes", "3", "--seed", "4",
                         "--agent-option", f"particles={particles}", "--agent-option", "band_radius=1.8",
                         "--out", str(out))
        assert result.returncode == 0, result.stderr
        assert "agent options particles=" in result.stdout
        document = read_results(out)
        assert document["settings"]["agent_options"] == {"particles": int(particles), "band_radius": 1.8}
        runs[particles] = [(r["episode_lengths"], r["ruptures"]) for r in document["variants"][0]["runs"]]
    assert runs["64"] != runs["65"]  # the agents were made with them: another particle count, other paths


# --- the shard workers end with their parent, however it ends


def _children(pid):
    """The processes `pid` started (every thread's children: the pool's are started by more than one)."""
    kids = []
    for path in glob.glob(f"/proc/{pid}/task/*/children"):
        try:
            kids += [int(child) for child in open(path).read().split()]
        except OSError:  # the thread or the process has just ended
            pass
    return kids


def _stat(pid):
    """(state, CPU seconds) of a process, or None once it is gone or a zombie."""
    try:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    if fields[0] in ("Z", "X"):
        return None
    return fields[0], (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _is_worker(pid):
    try:
        return b"spawn_main" in open(f"/proc/{pid}/cmdline", "rb").read()
    except OSError:
        return False


@pytest.mark.skipif(not os.path.exists("/proc/self/task") or (os.cpu_count() or 1) < 2,
                    reason="finds the workers in /proc; needs two cores for two workers")
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM], ids=lambda s: s.name)
def test_the_shard_workers_stop_within_seconds_when_their_parent_is_killed_or_terminated(tmp_path, signum):
    out = tmp_path / "r.json"
    process = subprocess.Popen(
        [sys.executable, "-m", "nanofab_cli", "simulate", "--runs", "4", "--shards", "2", "--tip-strength", "0.5",
         "--out", str(out)],  # a weak tip: minutes of work for each worker
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while True:  # both workers started, and into their runs (past importing torch)
            workers = [pid for pid in _children(process.pid) if _is_worker(pid)]
            stats = [_stat(pid) for pid in workers]
            if len(workers) == 2 and all(stat and stat[1] >= 3.0 for stat in stats):
                break
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "the workers did not get to computing"
            time.sleep(0.1)
        everything = _children(process.pid)  # the resource tracker too
        process.send_signal(signum)
        deadline = time.monotonic() + 5  # timed from the signal: reading the pipes would wait for the workers
        while any(_stat(pid) for pid in everything) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = {pid: _stat(pid) for pid in everything if _stat(pid)}
        for pid in left:  # do not leave them computing after a failed test (they hold the pipes open)
            os.kill(pid, signal.SIGKILL)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert not left, f"still running 5 s after the parent was sent {signum.name}: {left}"
    assert not out.exists()
    if signum == signal.SIGTERM:
        assert process.returncode == 130, (process.returncode, stderr)
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert lines == ["nanofab: error: aborted: terminated (SIGTERM); nothing was written"], stderr
        assert "Traceback" not in stdout + stderr
TINY = ["simulate", "--runs", "2", "--max-episodes", "3", "--shards", "1", "--tip-strength", "2.5"]


@pytest.fixture
def full_disk_at(monkeypatch):
    """Writing the results file to the given path fails as on a full disk (root ignores chmod, so no folder will do)."""
    import errno

    from nanofab_cli.benchmark import results

    real = results.write_atomically
    targets = []

    def write(path, data):
        if path in targets:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, data)

    monkeypatch.setattr(results, "write_atomically", write)
    return targets


def test_a_full_disk_at_the_end_keeps_the_results_in_a_temporary_file(tmp_path, monkeypatch, capsys, full_disk_at):
    import tempfile

    fallback_dir = tmp_path / "tmp"
    fallback_dir.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(fallback_dir))
    out = tmp_path / "r.json"
    full_disk_at.append(out)
    code, stdout, err = run_in_process(capsys, *TINY, "--out", str(out))
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    (kept,) = fallback_dir.iterdir()
    assert lines[0] == f"nanofab: error: {out}: the results could not be written (No space left on device); " \
                       f"they were written to {kept} instead"
    assert not out.exists()
    document = read_results(kept)
    assert len(document["variants"][0]["runs"]) == 2 and document["settings"]["max_episodes"] == 3


def test_when_nothing_can_be_written_the_results_are_printed(tmp_path, monkeypatch, capsys, full_disk_at):
    import json
    import tempfile

    from nanofab_cli.benchmark import results

    def no_space(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(results.tempfile, "mkstemp", no_space)  # $TMPDIR and the current folder are full too
    out = tmp_path / "r.json"
    full_disk_at.append(out)
    code, stdout, err = run_in_process(capsys, *TINY, "--out", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "printed on stdout" in err, err
    printed = next(line for line in stdout.splitlines() if line.startswith("{"))
    assert len(json.loads(printed)["variants"][0]["runs"]) == 2
    assert tempfile.gettempdir() and not out.exists()


def test_a_folder_that_cannot_be_written_is_refused_before_any_run(tmp_path, monkeypatch, capsys):
    from nanofab_cli import files
    from nanofab_cli.benchmark import campaign

    def no_space(*args, **kwargs):
        raise OSError(28, "No space left on device")

    def must_not_run(*args, **kwargs):
        raise AssertionError("the simulation started although its results could not be written")

    monkeypatch.setattr(files.tempfile, "NamedTemporaryFile", no_space)
    monkeypatch.setattr(campaign, "run", must_not_run)
    code, stdout, err = run_in_process(capsys, *TINY, "--out", str(tmp_path / "r.json"))
    assert code == 2 and err.strip().splitlines() == [
        f"nanofab: error: {tmp_path / 'r.json'}: cannot be written: a test file could not be written in {tmp_path} "
        "(No space left on device)"]
    assert list(tmp_path.iterdir()) == []  # the write test left nothing behind


def test_the_write_test_leaves_nothing_behind(tmp_path, capsys):
    out = tmp_path / "new" / "r.json"
    code, stdout, err = run_in_process(capsys, *TINY, "--out", str(out))
    assert code == 0, err
    assert sorted(p.name for p in out.parent.iterdir()) == ["r.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new"]


def test_a_trajectory_path_that_looks_like_markup_is_printed_as_text(tmp_path):
    folder = tmp_path / "[red]x"  # as markup, the brackets would vanish
    folder.mkdir()
    trajectory = folder / "t.txt"
    trajectory.write_text("0 0 0\n-2 -2 2\n-7 -7 10\n-11 -11 16\n")
    result = nanofab("simulate", "--runs", "1", "--max-episodes", "1", "--shards", "1", "--trajectory", str(trajectory))
    assert result.returncode == 0, result.stderr
    assert f"corridor around the {trajectory}" in result.stdout


def test_the_seed_bound_is_the_one_simulate_checks():
    import math

    from nanofab_cli.cli import params
    from nanofab_cli.benchmark.campaign import SimulateSettings

    SimulateSettings(runs=1, seed=params.SEED_MAX)
    with pytest.raises(ValueError, match="--seed"):
        SimulateSettings(runs=1, seed=params.SEED_MAX + 1)
    with pytest.raises(ValueError, match="finite"):
        SimulateSettings(runs=1, tip_strength=math.inf)


def test_ctrl_c_while_the_population_is_drawn_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "r.json"
    process = subprocess.Popen([sys.executable, "-m", "nanofab_cli", "simulate", "--runs", "400", "--agent", "both",
                                "--tips", "population", "--out", str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               # a test run in the background inherits an ignored SIGINT; a terminal's command does not
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while "drawing the tips" not in process.stdout.readline() and time.monotonic() < deadline:
        pass
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    # A guard against a hang, not a measure of speed (it takes about 5 s).
    _, err = process.communicate(timeout=300)
    assert process.returncode == 130
    assert err.strip() == "nanofab: error: aborted: interrupted (Ctrl-C); nothing was written"
    assert not out.exists()
