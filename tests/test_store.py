import errno
import os

import pytest
import torch
import yaml

from nanofab_cli.agent import Agent, AgentConfig
from nanofab_cli.store import ProfileError, TipInUseError, TipMemory, TipStore, check_tip_name


def memory_with_experience(tip="D", seed=0):
    agent = Agent(AgentConfig(), 1, seed=seed)
    for k in range(5):
        agent.observe(torch.tensor([[0, 0, k]]), torch.tensor([0]), torch.tensor([0.01 if k < 4 else -1.0]),
                      torch.tensor([[0, 0, k + 1]]), torch.tensor([k == 4]), torch.tensor([True]))
    agent.end_episode()
    agent.train()
    memory = TipMemory(tip=tip, agent_state=agent.state_dict())
    memory.experiments.append({"number": 1, "state": "running"})
    memory.episodes.append({"experiment": 1, "episode": 1, "outcome": "rupture", "steps": 5})
    return memory


def assert_same_agent(a: dict, b: dict):
    for key in ("params", "target_params", "episodes", "train_steps", "generator"):
        assert torch.equal(a[key], b[key]), key
    for key in a["adam"]:
        assert torch.equal(a["adam"][key], b["adam"][key]), key
    n = int(a["experience"]["size"].max())
    assert torch.equal(a["experience"]["data"][:, :n], b["experience"]["data"][:, :n])
    assert torch.equal(a["experience"]["priority"][:, :n], b["experience"]["priority"][:, :n])
    assert torch.equal(a["experience"]["inherited"], b["experience"]["inherited"])


def test_save_and_load_round_trip_is_exact(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    memory = memory_with_experience()
    memory.agent_state["experience"]["inherited"] = torch.tensor([3])  # as a pretrained start marks it
    store.save(memory)
    loaded = store.load()
    assert_same_agent(memory.agent_state, loaded.agent_state)
    assert loaded.episodes == memory.episodes and loaded.experiments == memory.experiments
    again = Agent.from_state_dict(loaded.agent_state)
    assert torch.equal(again.act(torch.zeros(1, 3, dtype=torch.long)),
                       Agent.from_state_dict(memory.agent_state).act(torch.zeros(1, 3, dtype=torch.long)))


def test_profile_files_are_data_not_pickles(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    folder = store.save(memory_with_experience())
    meta = yaml.safe_load((folder / "meta.yaml").read_text())
    assert meta["schema_version"] == 2 and meta["tip"] == "D" and meta["agent_kind"] == "q-network"
    assert sorted(p.name for p in folder.iterdir()) == ["episodes.json", "experience.npz", "meta.yaml", "weights.pt"]
    torch.load(folder / "weights.pt", weights_only=True)


def test_only_a_few_generations_are_kept_and_step_back_restores_the_previous(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    first = memory_with_experience(seed=1)
    second = memory_with_experience(seed=2)
    store.save(first)
    store.save(second)
    for seed in (3, 4, 5):
        store.save(memory_with_experience(seed=seed))
    assert len(store.generations()) == 3
    store2 = TipStore.for_tip(tmp_path, "E")
    store2.save(first)
    store2.save(second)
    back = store2.step_back()
    assert_same_agent(back.agent_state, first.agent_state)
    assert_same_agent(store2.load().agent_state, first.agent_state)


def test_a_damaged_weights_file_is_named_and_left_alone(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    folder = store.save(memory_with_experience())
    (folder / "weights.pt").write_bytes(b"not a torch file")
    with pytest.raises(ProfileError, match="weights.pt: damaged"):
        store.load()
    assert (folder / "weights.pt").read_bytes() == b"not a torch file"


def test_an_unknown_schema_version_is_refused(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    folder = store.save(memory_with_experience())
    meta = yaml.safe_load((folder / "meta.yaml").read_text())
    meta["schema_version"] = 99
    (folder / "meta.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(ProfileError, match="schema_version 99"):
        store.load()


def test_a_pickle_in_the_weights_is_not_executed(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    folder = store.save(memory_with_experience())
    marker = tmp_path / "ran"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    torch.save({"live.W1": Evil()}, folder / "weights.pt")
    with pytest.raises(ProfileError):
        store.load()
    assert not marker.exists()


def test_a_second_lock_on_the_same_tip_is_refused(tmp_path):
    first = TipStore.for_tip(tmp_path, "D")
    first.lock()
    try:
        with pytest.raises(TipInUseError, match="tip D is in use"):
            TipStore.for_tip(tmp_path, "D").lock()
    finally:
        first.unlock()
    TipStore.for_tip(tmp_path, "D").lock()


@pytest.mark.parametrize("name", ["", "../x", "a/b", "-x", "x" * 80, "a b"])
def test_invalid_tip_names(name):
    with pytest.raises(ValueError, match="invalid tip name"):
        check_tip_name(name)


def test_the_profile_lists_only_this_tips_own_ruptures(tmp_path):
    import numpy as np

    store = TipStore.for_tip(tmp_path, "D")
    memory = memory_with_experience()  # 5 transitions, the last a rupture at z = 0.5 Å
    store.save(memory)
    with np.load(store.current_generation() / "experience.npz") as npz:
        assert npz["rupture_positions_angstrom"].tolist() == [[0.0, 0.0, 0.5]]
    memory.agent_state["experience"]["inherited"] = torch.tensor([5])  # all of it from another tip
    store.save(memory)
    with np.load(store.current_generation() / "experience.npz") as npz:
        assert npz["rupture_positions_angstrom"].shape == (0, 3)


# -- links: nothing in a profile is written through a symbolic link (issue 10, item 7) -----------------


def test_a_link_at_the_lock_is_refused_and_what_it_points_to_is_untouched(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    store.folder.mkdir(parents=True)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious data\n")
    (store.folder / "lock").symlink_to(victim)
    with pytest.raises(ProfileError, match=r"tips/D/lock: is a symbolic link.*remove the link"):
        store.lock()
    assert victim.read_text() == "precious data\n"


def test_a_lock_that_is_a_hard_link_or_a_fifo_is_refused(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    store.folder.mkdir(parents=True)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious data\n")
    os.link(victim, store.folder / "lock")
    with pytest.raises(ProfileError, match="lock: is not a plain file"):
        store.lock()
    assert victim.read_text() == "precious data\n"
    (store.folder / "lock").unlink()
    os.mkfifo(store.folder / "lock")
    with pytest.raises(ProfileError, match="lock: is not a plain file"):
        store.lock()


def test_a_tip_folder_that_is_a_link_is_refused_and_nothing_is_written_where_it_points(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "root" / "tips").mkdir(parents=True)
    (tmp_path / "root" / "tips" / "D").symlink_to(elsewhere)
    store = TipStore.for_tip(tmp_path / "root", "D")
    for action in (store.lock, lambda: store.save(memory_with_experience()), store.load,
                   lambda: store.save_calibration({"rupture_factor": 12.0})):
        with pytest.raises(ProfileError, match=r"tips/D: is a symbolic link"):
            action()
    assert list(elsewhere.iterdir()) == []


def test_the_profiles_root_and_tips_folder_may_be_links(tmp_path):
    real = tmp_path / "disk2"
    (real / "tips").mkdir(parents=True)
    (tmp_path / "root").symlink_to(real)
    store = TipStore.for_tip(tmp_path / "root", "D")
    with store:
        store.save(memory_with_experience())
    assert (real / "tips" / "D" / "CURRENT").is_file()
    assert store.load().episodes == memory_with_experience().episodes


def test_current_calibration_and_generation_links_are_refused(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    folder = store.save(memory_with_experience())
    outside = tmp_path / "outside"
    outside.mkdir()
    # CURRENT as a link (to a file naming the right generation): refused, not followed.
    (outside / "CURRENT").write_text(folder.name + "\n")
    (store.folder / "CURRENT").unlink()
    (store.folder / "CURRENT").symlink_to(outside / "CURRENT")
    with pytest.raises(ProfileError, match=r"tips/D/CURRENT: is a symbolic link"):
        store.load()
    with pytest.raises(ProfileError, match=r"tips/D/CURRENT: is a symbolic link"):
        store.lock()
    (store.folder / "CURRENT").unlink()
    (store.folder / "CURRENT").write_text(folder.name + "\n")
    # A generation folder as a link to a copy elsewhere.
    folder.rename(outside / folder.name)
    folder.symlink_to(outside / folder.name)
    with pytest.raises(ProfileError, match=r"gen-000001: is a symbolic link"):
        store.load()
    folder.unlink()
    (outside / folder.name).rename(folder)
    # calibration.yaml as a link to a valid calibration elsewhere: neither read nor replaced.
    (outside / "calibration.yaml").write_text("schema_version: 1\ncalibration: {rupture_factor: 12.0}\n")
    (store.folder / "calibration.yaml").symlink_to(outside / "calibration.yaml")
    with pytest.raises(ProfileError, match=r"calibration.yaml: is a symbolic link"):
        store.load_calibration()
    with pytest.raises(ProfileError, match=r"calibration.yaml: is a symbolic link"):
        store.save_calibration({"rupture_factor": 30.0})
    assert "12.0" in (outside / "calibration.yaml").read_text()
    assert (store.folder / "calibration.yaml").is_symlink()


@pytest.mark.parametrize("name", ["audit.log", "calibrate.log", "runs"])
def test_run_logs_that_are_links_are_refused_when_the_lock_is_taken(tmp_path, name):
    store = TipStore.for_tip(tmp_path, "D")
    store.folder.mkdir(parents=True)
    victim = tmp_path / "victim"
    victim.write_text("precious data\n")
    (store.folder / name).symlink_to(victim)
    with pytest.raises(ProfileError, match=rf"tips/D/{name}: is a symbolic link"):
        store.lock()
    assert victim.read_text() == "precious data\n"


def test_a_staging_folder_that_is_a_link_is_refused_and_left_alone(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    store.save(memory_with_experience())
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep.txt").write_text("keep")
    (store.folder / f".staging-000002-{os.getpid()}").symlink_to(outside)
    with pytest.raises(ProfileError, match=r"\.staging-000002-\d+: is a symbolic link"):
        store.save(memory_with_experience(seed=3))
    assert [p.name for p in outside.iterdir()] == ["keep.txt"]
    assert store.current_generation().name == "gen-000001"


def test_write_durably_never_opens_an_existing_file_or_link(tmp_path):
    from nanofab_cli.files import write_durably

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "link").symlink_to(victim)
    with pytest.raises(FileExistsError):
        write_durably(tmp_path / "link", b"overwritten")
    assert victim.read_text() == "precious"


# -- tip names (item 8) ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["a\n", "a\r", "\na", "a\x00", "a\tb", "é", "a/", ".", "..", "x" * 65, None])
def test_tip_names_are_matched_whole(name):
    with pytest.raises(ValueError, match="invalid tip name"):
        check_tip_name(name)
    with pytest.raises(ValueError, match="invalid tip name"):
        TipStore.for_tip("profiles", name)


@pytest.mark.parametrize("name", ["D", "tip-7", "W_2024.03", "x" * 64, "0"])
def test_valid_tip_names(name):
    assert check_tip_name(name) == name


# -- a failed save (a full disk, a read-only disk, an I/O error) keeps the previous generation (item 10) ----


def snapshot(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def fail_at(monkeypatch, name, n, code=errno.ENOSPC):
    """os.<name> raises OSError(code) from its n-th call on (0-based), as a disk that has just filled up."""
    real = getattr(os, name)
    calls = {"n": 0}

    def failing(*args):
        calls["n"] += 1
        if calls["n"] > n:
            raise OSError(code, os.strerror(code))
        return real(*args)

    monkeypatch.setattr(os, name, failing)
    return calls


def count_calls(monkeypatch, name, action):
    calls = fail_at(monkeypatch, name, 10**9)
    action()
    monkeypatch.undo()
    return calls["n"]


@pytest.mark.parametrize("call", ["fsync", "write"])
def test_a_save_that_fails_at_any_write_keeps_the_previous_generation_current(tmp_path, monkeypatch, call):
    store = TipStore.for_tip(tmp_path, "D")
    first = memory_with_experience(seed=1)
    store.save(first)
    n_calls = count_calls(monkeypatch, call, lambda: TipStore.for_tip(tmp_path, "X").save(first))
    assert n_calls >= 4
    before = snapshot(store.folder)
    # The last fsync is the folder's, after CURRENT names the new generation: the save has happened by then.
    for n in range(n_calls - 1 if call == "fsync" else n_calls):
        fail_at(monkeypatch, call, n)
        with pytest.raises(ProfileError, match=r"gen-000002: not saved \(.*No space left on device\); "
                                               r"gen-000001 is still the tip's memory: free some space"):
            store.save(memory_with_experience(seed=2))
        monkeypatch.undo()
        assert snapshot(store.folder) == before, n  # no staging folder, no new generation, CURRENT unchanged
        assert_same_agent(store.load().agent_state, first.agent_state)
    store.save(memory_with_experience(seed=2))  # space again: the next save works
    assert store.current_generation().name == "gen-000002"


@pytest.mark.parametrize("code, advice", [(errno.EDQUOT, "free some space"), (errno.EROFS, "read-only"),
                                          (errno.EIO, "I/O error"), (errno.EACCES, "permissions")])
def test_a_failed_save_says_why_and_what_to_do(tmp_path, monkeypatch, code, advice):
    store = TipStore.for_tip(tmp_path, "D")
    fail_at(monkeypatch, "fsync", 0, code)
    with pytest.raises(ProfileError, match=rf"gen-000001: not saved \(meta.yaml: {os.strerror(code)}\); "
                                           rf"the tip has no saved memory yet: .*{advice}"):
        store.save(memory_with_experience())
    monkeypatch.undo()
    assert not store.exists() and store.generations() == []


def test_a_failed_calibration_save_keeps_the_previous_calibration(tmp_path, monkeypatch):
    store = TipStore.for_tip(tmp_path, "D")
    path = store.save_calibration({"rupture_factor": 12.0})
    before = snapshot(store.folder)
    fail_at(monkeypatch, "fsync", 0)
    with pytest.raises(ProfileError, match=r"calibration.yaml: not saved \(.*No space left on device\); "
                                           r"the previous calibration is kept"):
        store.save_calibration({"rupture_factor": 30.0})
    monkeypatch.undo()
    assert snapshot(store.folder) == before
    assert store.load_calibration() == {"rupture_factor": 12.0} and path.exists()


def test_a_failed_step_back_leaves_the_current_generation(tmp_path, monkeypatch):
    store = TipStore.for_tip(tmp_path, "D")
    store.save(memory_with_experience(seed=1))
    second = memory_with_experience(seed=2)
    store.save(second)
    fail_at(monkeypatch, "fsync", 0)
    with pytest.raises(ProfileError, match=r"CURRENT: not switched back .*gen-000002 is still the tip's memory"):
        store.step_back()
    monkeypatch.undo()
    assert_same_agent(store.load().agent_state, second.agent_state)


def test_a_failed_save_of_a_pretrained_agent_keeps_the_one_there(tmp_path, monkeypatch):
    from nanofab_cli.store import load_generation, save_pretrained

    folder = tmp_path / "pretrained"
    first = memory_with_experience(tip="pretrained", seed=1)
    save_pretrained(folder, first)
    fail_at(monkeypatch, "fsync", 2)
    with pytest.raises(ProfileError, match="not saved"):
        save_pretrained(folder, memory_with_experience(tip="pretrained", seed=2))
    monkeypatch.undo()
    store = TipStore(folder, "pretrained")
    assert_same_agent(load_generation(store.current_generation()).agent_state, first.agent_state)
    second = memory_with_experience(tip="pretrained", seed=2)
    save_pretrained(folder, second)
    assert len(store.generations()) == 1
    assert_same_agent(load_generation(store.current_generation()).agent_state, second.agent_state)
