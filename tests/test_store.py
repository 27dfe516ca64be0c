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
    assert meta["schema_version"] == 1 and meta["tip"] == "D"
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
