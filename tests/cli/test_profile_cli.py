"""The commands on damaged profiles, bad tip names, links in a profile and a full disk: one line, exit 2.

Every case here gave a traceback with exit code 1 before (issue 10, items 7, 8, 10 and the damaged profiles).
"""

from __future__ import annotations

import os
import shutil
import textwrap

import pytest
import torch
import yaml

from nanofab_cli.store import TipStore, pretrained_path
from tests.cli.helpers import nanofab, one_error_line
from tests.test_store import memory_with_experience

FSYNCS_PER_SAVE = 7
"""A generation's save: its four files, its folder, CURRENT and the tip's folder."""


def saved_tip(root, tip="D"):
    store = TipStore.for_tip(root, tip)
    store.save(memory_with_experience(tip))
    return store


def files_of(folder):
    """Every file of a profile and its bytes, but the lock (which a command rewrites with its own pid)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != "lock"}


def edit_meta(store, key, value):
    path = store.current_generation() / "meta.yaml"
    meta = yaml.safe_load(path.read_text())
    meta[key] = value
    path.write_text(yaml.safe_dump(meta))


def full_disk(tmp_path, fsyncs_that_succeed):
    """The environment of a nanofab process whose disk fills up after `fsyncs_that_succeed` fsyncs.

    A sitecustomize module on PYTHONPATH replaces os.fsync in the child before nanofab starts."""
    folder = tmp_path / "full_disk"
    folder.mkdir()
    (folder / "sitecustomize.py").write_text(textwrap.dedent(f"""\
        import errno, os
        _left = [{fsyncs_that_succeed}]
        _fsync = os.fsync
        def fsync(fd):
            if _left[0] <= 0:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            _left[0] -= 1
            return _fsync(fd)
        os.fsync = fsync
        """))
    path = os.pathsep.join(p for p in (str(folder), os.environ.get("PYTHONPATH", "")) if p)
    return {"PYTHONPATH": path}


# -- damaged profiles ----------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [["deposit-check", "--list"], ["lift"], ["report"]], ids=lambda c: c[0])
def test_experiments_that_are_not_a_list_are_one_line_for_every_command(tmp_path, command):
    store = saved_tip(tmp_path)
    edit_meta(store, "experiments", "oops")
    before = files_of(store.folder)
    result = nanofab(*command, "--tip", "D", "--profiles", str(tmp_path))
    one_error_line(result, "meta.yaml: experiments: must be a list", "start the tip afresh")
    assert files_of(store.folder) == before


def test_an_episode_log_that_is_not_a_list_of_records_is_one_line(tmp_path):
    store = saved_tip(tmp_path)
    (store.current_generation() / "episodes.json").write_text('{"a": 1}')
    one_error_line(nanofab("deposit-check", "--tip", "D", "--list", "--profiles", str(tmp_path)),
                   "episodes.json: must be a list of episode records")


def test_a_pretrained_agent_of_the_wrong_shapes_is_one_line(tmp_path):
    copy = tmp_path / "pretrained"
    shutil.copytree(pretrained_path(), copy)
    weights_path = copy / "gen-000001" / "weights.pt"
    weights = torch.load(weights_path, weights_only=True)
    weights["live.W2"] = torch.zeros(1, 30, 31)
    torch.save(weights, weights_path)
    result = nanofab("lift", "--tip", "P", "--agent", "pretrained", "--profiles", str(tmp_path / "root"),
                     env={"NANOFAB_PRETRAINED": str(copy)})
    one_error_line(result, "weights.pt: live.W2: must be float32 of shape (1, 30, 30)", "git checkout")


def test_a_calibration_with_a_bad_rupture_factor_is_one_line_for_lift(tmp_path):
    store = saved_tip(tmp_path)
    (store.folder / "calibration.yaml").write_text("schema_version: 1\ncalibration: {rupture_factor: abc}\n")
    result = nanofab("lift", "--tip", "D", "--profiles", str(tmp_path))
    one_error_line(result, "calibration.yaml: calibration.rupture_factor: must be a finite number")


# -- tip names -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [["lift"], ["calibrate"], ["deposit-check", "--list"], ["report"]],
                         ids=lambda c: c[0])
def test_a_tip_name_with_a_trailing_newline_is_refused_by_every_command(tmp_path, command):
    result = nanofab(*command, "--tip", "a\n", "--profiles", str(tmp_path))
    one_error_line(result, "invalid tip name 'a\\n'")
    assert not (tmp_path / "tips").exists() or list((tmp_path / "tips").iterdir()) == []


# -- links ---------------------------------------------------------------------------------------------


def test_lift_refuses_a_lock_that_is_a_link_and_leaves_its_target(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious data\n")
    (tmp_path / "tips" / "D").mkdir(parents=True)
    (tmp_path / "tips" / "D" / "lock").symlink_to(victim)
    result = nanofab("lift", "--tip", "D", "--profiles", str(tmp_path))
    one_error_line(result, "lock: is a symbolic link", "remove the link")
    assert victim.read_text() == "precious data\n"


# -- a full disk ---------------------------------------------------------------------------------------


def test_calibrate_on_a_full_disk_is_one_line_and_keeps_the_previous_calibration(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    path = store.save_calibration({"rupture_factor": 12.0})
    before = path.read_bytes()
    result = nanofab("calibrate", "--tip", "D", "--profiles", str(tmp_path), env=full_disk(tmp_path, 0))
    one_error_line(result, "calibration.yaml: not saved", "No space left on device", "the previous calibration is kept")
    assert path.read_bytes() == before
    assert [p.name for p in store.folder.iterdir() if p.name.startswith(".")] == []  # no temporary file left


def test_deposit_check_on_a_full_disk_is_one_line_and_keeps_the_profile(tmp_path):
    from tests.cli.test_deposit_check_cli import tip_with_successes

    tip_with_successes(tmp_path)
    store = TipStore.for_tip(tmp_path, "D")
    before = files_of(store.folder)
    result = nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--vacancy",
                     env=full_disk(tmp_path, 0))
    one_error_line(result, "gen-000002: not saved", "No space left on device", "gen-000001 is still the tip's memory")
    assert files_of(store.folder) == before
    assert store.load().experiments[1]["confirmation"] is None


def test_lift_on_a_full_disk_at_the_start_is_one_line(tmp_path):
    result = nanofab("lift", "--tip", "D", "--profiles", str(tmp_path), env=full_disk(tmp_path, 0))
    one_error_line(result, "gen-000001: not saved", "No space left on device", "free some space")
    store = TipStore.for_tip(tmp_path, "D")
    assert not store.exists() and store.generations() == []
    assert [p.name for p in store.folder.iterdir()] == ["lock"]


def test_lift_on_a_disk_that_fills_up_after_an_episode_is_one_line_and_the_profile_loads(tmp_path):
    result = nanofab("lift", "--tip", "D", "--profiles", str(tmp_path), env=full_disk(tmp_path, FSYNCS_PER_SAVE))
    one_error_line(result, "gen-000002: not saved", "No space left on device", "gen-000001 is still the tip's memory")
    store = TipStore.for_tip(tmp_path, "D")
    assert store.current_generation().name == "gen-000001"
    assert store.load().experiment_in_progress is not None
