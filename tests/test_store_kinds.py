"""Profiles of every agent kind: each kind's arrays round-trip through the store, schema 2 names the kind of every
profile, schema 1 is read as the Q-agent's, and a profile of a kind this nanofab does not know is refused in one line."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from nanofab_cli import profile_schema
from nanofab_cli.agent import kinds
from nanofab_cli.store import ProfileError, TipMemory, TipStore, load_pretrained
from tests.agent import toy_kind


def trained(kind: kinds.AgentKind, seed: int = 0):
    """An agent of one run of `kind` after two episodes (a climb that ends in a rupture), trained."""
    agent = kind.create(runs=1, seed=seed)
    for _ in range(2):
        for k in range(4):
            agent.observe(torch.tensor([[0, 0, k]]), torch.tensor([1]), torch.tensor([-1.0 if k == 3 else 0.01]),
                          torch.tensor([[1, 0, k + 1]]), torch.tensor([k == 3]), torch.tensor([True]))
        agent.end_episode()
        agent.train()
    return agent


def same_state(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_state(a[k], b[k]) for k in a)
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    return a == b


@pytest.fixture(params=[*kinds.KINDS, toy_kind.TALLY.name])
def kind(request, monkeypatch):
    toy_kind.register(monkeypatch)
    return kinds.get(request.param)


def test_every_kinds_arrays_round_trip_through_the_store(tmp_path, kind):
    agent = trained(kind)
    store = TipStore.for_tip(tmp_path, "D")
    store.save(TipMemory(tip="D", agent_state=agent.state_dict(), agent_kind=kind.name))
    loaded = store.load()
    assert loaded.agent_kind == kind.name
    again = kind.from_state(loaded.agent_state)
    where = torch.tensor([[0, 0, 2]])
    assert [int(agent.act(where)) for _ in range(8)] == [int(again.act(where)) for _ in range(8)]
    names = sorted(p.name for p in store.current_generation().iterdir())
    assert names == sorted(["meta.yaml", "episodes.json", *(f.name for f in kind.arrays().files)])


def test_a_kinds_state_survives_the_store_exactly(tmp_path, kind):
    state = trained(kind, seed=3).state_dict()
    store = TipStore.for_tip(tmp_path, "D")
    store.save(TipMemory(tip="D", agent_state=state, agent_kind=kind.name))
    loaded = store.load().agent_state
    if kind is kinds.Q_NETWORK:  # the replay is saved up to its size, its capacity is the agent's own
        n = int(state["experience"]["size"].max())
        state = {**state, "experience": {**state["experience"], "data": state["experience"]["data"][:, :n],
                                         "priority": state["experience"]["priority"][:, :n]}}
    assert same_state(state, loaded)


def test_every_profile_is_written_in_schema_2_and_names_its_kind_the_q_agents_included(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    folder = store.save(TipMemory(tip="D", agent_state=trained(kinds.Q_NETWORK).state_dict()))
    meta = yaml.safe_load((folder / "meta.yaml").read_text())
    assert meta["schema_version"] == 2 and meta["agent_kind"] == "q-network"


def test_a_schema_1_profile_which_names_no_kind_is_read_as_the_q_agents(tmp_path, monkeypatch):
    # The P-agent shipped until issue 12, written in schema 1 (tests/fixtures/pretrained-schema-1/).
    monkeypatch.setenv("NANOFAB_PRETRAINED", str(Path(__file__).parent / "fixtures" / "pretrained-schema-1"))
    shipped = load_pretrained()
    assert shipped.agent_kind == "q-network"
    store = TipStore.for_tip(tmp_path, "D")
    state = trained(kinds.Q_NETWORK).state_dict()
    folder = store.save(TipMemory(tip="D", agent_state=state))
    meta_path = folder / "meta.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    del meta["agent_kind"]
    meta_path.write_text(yaml.safe_dump({**meta, "schema_version": 1}))
    loaded = store.load()
    assert loaded.agent_kind == "q-network"
    assert torch.equal(loaded.agent_state["params"], state["params"])


def test_another_kinds_profile_is_schema_2_and_names_its_kind(tmp_path, monkeypatch):
    tally = toy_kind.register(monkeypatch)
    folder = TipStore.for_tip(tmp_path, "D").save(TipMemory(tip="D", agent_state=trained(tally).state_dict(),
                                                            agent_kind="tally"))
    meta = yaml.safe_load((folder / "meta.yaml").read_text())
    assert meta["schema_version"] == 2 and meta["agent_kind"] == "tally"
    assert meta["agent_config"] == {} and meta["episodes_in_memory"] == 2


def test_a_profile_of_a_kind_this_nanofab_does_not_know_is_refused_in_one_line(tmp_path, monkeypatch):
    store = TipStore.for_tip(tmp_path, "D")
    with monkeypatch.context() as patch:
        tally = toy_kind.register(patch)
        folder = store.save(TipMemory(tip="D", agent_state=trained(tally).state_dict(), agent_kind="tally"))
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(ProfileError) as refused:
        store.load()
    message = str(refused.value)
    assert "\n" not in message
    assert message.startswith(f"{folder / 'meta.yaml'}: agent_kind: 'tally' is not a kind of agent this nanofab "
                              f"knows (it knows q-network, corridor-planner); read this profile with the nanofab that wrote it")
    assert "afresh" not in message  # the profile is not damaged: nothing to start over
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before


def test_schema_2_needs_the_kind_and_schema_1_has_none(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    folder = store.save(TipMemory(tip="D", agent_state=trained(kinds.Q_NETWORK).state_dict()))
    meta_path = folder / "meta.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    meta_path.write_text(yaml.safe_dump({**meta, "schema_version": 1}))
    with pytest.raises(ProfileError, match="meta.yaml: agent_kind: not a field of a profile's metadata"):
        store.load()
    without_kind = {k: v for k, v in meta.items() if k != "agent_kind"}
    meta_path.write_text(yaml.safe_dump(without_kind))
    with pytest.raises(ProfileError, match="meta.yaml: agent_kind: missing"):
        store.load()
    meta_path.write_text(yaml.safe_dump({**meta, "agent_kind": 7}))
    with pytest.raises(ProfileError, match="meta.yaml: agent_kind: must be text, found 7"):
        store.load()
    meta_path.write_text(yaml.safe_dump(meta))
    assert store.load().agent_kind == "q-network"


def test_a_kinds_damaged_or_missing_array_file_is_named(tmp_path, monkeypatch):
    tally = toy_kind.register(monkeypatch)
    store = TipStore.for_tip(tmp_path, "D")
    folder = store.save(TipMemory(tip="D", agent_state=trained(tally).state_dict(), agent_kind="tally"))
    arrays = dict(np.load(folder / "tally.npz"))
    buffer = io.BytesIO()
    np.savez(buffer, **{**arrays, "ruptures": np.zeros((1, 3, 5), dtype=np.float32)})
    (folder / "tally.npz").write_bytes(buffer.getvalue())
    with pytest.raises(ProfileError, match=r"tally.npz: ruptures: must be float32 of shape \(1, 160, 5\), "
                                           r"found float32 of shape \(1, 3, 5\); .*start the tip afresh"):
        store.load()
    buffer = io.BytesIO()
    np.savez(buffer, **{**arrays, "ruptures": -np.ones((1, 160, 5), dtype=np.float32)})
    (folder / "tally.npz").write_bytes(buffer.getvalue())
    with pytest.raises(ProfileError, match="tally.npz: ruptures: must not be negative"):  # the kind's own check
        store.load()
    (folder / "tally.npz").unlink()
    with pytest.raises(ProfileError, match="tally.npz: missing; the profile is incomplete"):
        store.load()


def test_the_reference_arrays_are_a_fresh_agents_without_those_for_people():
    reference = profile_schema.reference_arrays("q-network")
    assert list(reference) == ["weights.pt", "experience.npz"]
    assert list(reference["experience.npz"]) == ["data", "priority", "size", "max_priority", "inherited"]
    assert reference["experience.npz"]["data"] == (np.dtype("float32"), (1, 0, 9))
    assert reference["weights.pt"]["live.W1"] == (torch.float32, (1, 3, 30))


def test_the_shipped_pretrained_agent_is_the_q_agents(monkeypatch):
    monkeypatch.delenv("NANOFAB_PRETRAINED", raising=False)
    memory = load_pretrained()
    assert memory.agent_kind == "q-network"
    assert isinstance(kinds.get(memory.agent_kind).from_state(memory.agent_state), kinds.Q_NETWORK.agent_type())


def test_a_pretrained_start_keeps_its_kind_and_marks_what_it_knew(monkeypatch, tmp_path):
    from nanofab_cli.episode.session import starting_memory
    from nanofab_cli.store import save_pretrained

    tally = toy_kind.register(monkeypatch)
    agent = trained(tally)
    save_pretrained(tmp_path / "pretrained", TipMemory(tip="pretrained", agent_state=agent.state_dict(),
                                                       agent_kind="tally", origin="pretrained"))
    monkeypatch.setenv("NANOFAB_PRETRAINED", str(tmp_path / "pretrained"))
    memory = starting_memory("E", "pretrained", seed=5)
    assert memory.agent_kind == "tally" and memory.origin == "pretrained"
    assert torch.equal(memory.agent_state["ruptures"], agent.ruptures * 0.5)  # the tally agent's mark_inherited
