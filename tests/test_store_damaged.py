"""Damaged profiles: every file of a generation and the calibration is checked once, as it is read.

A damaged file is refused with a ProfileError naming the file, the field and what to do, and is left
as it was; a profile that loads gives an agent that can act and records the commands can read. The
named cases are the issue's (each gave a traceback before); the properties generate many more.
"""

from __future__ import annotations

import io
import json
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from nanofab_cli.agent import Agent
from nanofab_cli.deposit import experiment_state, success_episode
from nanofab_cli.episode.detection import Calibration
from nanofab_cli.store import ProfileError, TipMemory, TipStore, load_pretrained, pretrained_path
from tests.test_store import memory_with_experience

GENERATION = "gen-000001"
FILES = ("meta.yaml", "weights.pt", "experience.npz", "episodes.json")
PROPERTY = settings(max_examples=40, deadline=None, database=None)


def rich_memory() -> TipMemory:
    """A memory with every kind of record a lift and deposit-check write."""
    memory = memory_with_experience()
    memory.experiments = [
        {"number": 1, "state": "success", "started": "2026-12-12T10:00:00+00:00", "ended": "2026-12-12T10:05:00+00:00",
         "n": 2, "confirmation": {"vacancy": True, "tip_changed": False,
                                  "image": {"path": "/data/layer.png", "sha256": "ab" * 32}, "note": "1e5",
                                  "recorded": "2026-12-12T11:00:00+00:00"}},
        {"number": 2, "state": "running", "started": "2026-12-12T12:00:00+00:00", "ended": None, "n": None,
         "confirmation": None},
    ]
    memory.episodes = [
        {"experiment": 1, "episode": 1, "tip_episode": 1, "outcome": "rupture", "steps": 2,
         "final_position": [0.3, 0.0, 0.2], "started": "t", "ended": "t", "duration_s": 0.5,
         "trajectory": [[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.3, 0.0, 0.2]]},
        {"experiment": 1, "episode": 2, "tip_episode": 2, "outcome": "success", "steps": 140,
         "final_position": [-7.2, -7.5, 14.0], "trajectory": [[0.0, 0.0, 0.0], [-7.2, -7.5, 14.0]],
         "value_snapshot_params": [0.01] * 1236},
    ]
    return memory


@lru_cache(maxsize=1)
def saved_files() -> tuple[tuple[str, bytes], ...]:
    """The files of a real saved tip (one generation and a calibration), as bytes."""
    with tempfile.TemporaryDirectory() as root:
        store = TipStore.for_tip(Path(root), "D")
        store.save(rich_memory())
        store.save_calibration({"rupture_factor": 12.0, "baseline_current_amps": 1e-9, "noise_fraction": 0.1,
                                "measured_at": "2026-12-12T09:00:00+00:00"})
        return tuple(sorted(on_disk(store).items()))


@pytest.fixture
def template() -> dict[str, bytes]:
    return dict(saved_files())


def write_tip(root: Path, files: dict[str, bytes]) -> TipStore:
    store = TipStore.for_tip(root, "D")
    (store.folder / GENERATION).mkdir(parents=True)
    for name, data in files.items():
        (store.folder / name).write_bytes(data)
    return store


def on_disk(store: TipStore) -> dict[str, bytes]:
    return {str(p.relative_to(store.folder)): p.read_bytes() for p in store.folder.rglob("*") if p.is_file()}


def assert_usable(memory: TipMemory) -> None:
    """What lift, deposit-check and report do with a loaded memory works."""
    agent = Agent.from_state_dict(memory.agent_state)
    agent.act(torch.zeros(1, 3, dtype=torch.long))
    agent.experience.known_positions()
    if int(agent.experience.size.max()) > 0:
        agent.experience.sample(4, agent.generator)
    memory.experiment_in_progress
    for experiment in memory.experiments:
        experiment_state(experiment)
        success_episode(memory, experiment)
    for episode in memory.episodes:
        [episode["experiment"], episode["episode"], episode["outcome"]]


def load_or_refuse(files: dict[str, bytes]) -> str | None:
    """Load the tip: None if it loaded (and is usable), else the ProfileError's message; the files are unchanged."""
    with tempfile.TemporaryDirectory() as root:
        store = write_tip(Path(root), files)
        before = on_disk(store)
        try:
            memory = store.load()
            calibration = store.load_calibration()
        except ProfileError as exc:
            message = str(exc)
        else:
            assert_usable(memory)
            if calibration is not None:
                Calibration.from_dict(calibration)
            message = None
        assert on_disk(store) == before
        return message


# -- the cases ---------------------------------------------------------------------------------


def edit_yaml(name, change):
    def edit(files):
        document = yaml.safe_load(files[name])
        change(document)
        files[name] = yaml.safe_dump(document).encode()
    return edit


def edit_json(name, change):
    def edit(files):
        document = json.loads(files[name])
        change(document)
        files[name] = json.dumps(document).encode()
    return edit


def edit_npz(change):
    def edit(files):
        arrays = dict(np.load(io.BytesIO(files[f"{GENERATION}/experience.npz"])))
        change(arrays)
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        files[f"{GENERATION}/experience.npz"] = buffer.getvalue()
    return edit


def edit_weights(change):
    def edit(files):
        weights = torch.load(io.BytesIO(files[f"{GENERATION}/weights.pt"]), weights_only=True)
        buffer = io.BytesIO()
        torch.save(change(weights), buffer)
        files[f"{GENERATION}/weights.pt"] = buffer.getvalue()
    return edit


def replace(name, data):
    def edit(files):
        files[name] = data
    return edit


META = f"{GENERATION}/meta.yaml"
CASES = {
    "episodes-a-mapping": (replace(f"{GENERATION}/episodes.json", b'{"a":1}'), "episodes.json: must be a list"),
    "episodes-of-numbers": (replace(f"{GENERATION}/episodes.json", b"[1,2,3]"), "episodes.json: [0]: must be an episode"),
    "episodes-bad-outcome": (edit_json(f"{GENERATION}/episodes.json", lambda d: d[1].update(outcome="boom")),
                             "episodes.json: [1].outcome: must be one of rupture, success"),
    "episodes-deep": (replace(f"{GENERATION}/episodes.json", b"[" * 100_000 + b"]" * 100_000), "episodes.json: damaged"),
    "experiments-oops": (edit_yaml(META, lambda d: d.update(experiments="oops")), "meta.yaml: experiments: must be a list"),
    "experiment-state": (edit_yaml(META, lambda d: d["experiments"][0].update(state="done")),
                         "meta.yaml: experiments[0].state: must be one of"),
    "confirmation-vacancy": (edit_yaml(META, lambda d: d["experiments"][0]["confirmation"].update(vacancy="yes")),
                             "meta.yaml: experiments[0].confirmation.vacancy: must be true or false"),
    "config-unknown-key": (edit_yaml(META, lambda d: d["agent_config"].update(T_foo=1.0)),
                           "meta.yaml: agent_config.T_foo: not a setting of the agent"),
    "config-wrong-type": (edit_yaml(META, lambda d: d["agent_config"].update(batch_size=30.5)),
                          "meta.yaml: agent_config.batch_size: must be a whole number"),
    "meta-python-tag": (replace(META, b"!!python/object/apply:os.system ['true']\n"), "meta.yaml: not readable metadata"),
    "npz-missing-array": (edit_npz(lambda a: a.pop("priority")), "experience.npz: priority: missing"),
    "npz-string-dtype": (edit_npz(lambda a: a.update(data=np.array([["x"] * 9]))),
                         "experience.npz: data: must be float32 of shape (1, n, 9), found <U1"),
    "npz-nan-priorities": (edit_npz(lambda a: a["priority"].__setitem__((0, 0), np.nan)),
                           "experience.npz: priority: holds values that are not finite"),
    "npz-action-out-of-range": (edit_npz(lambda a: a["data"].__setitem__((0, 0, 3), 7.0)),
                                "experience.npz: data: actions must be whole numbers from 0 to 4"),
    "npz-size-beyond-data": (edit_npz(lambda a: a.update(size=np.array([99]))), "experience.npz: size: [99]"),
    "weights-a-list": (edit_weights(lambda w: list(w.values())), "weights.pt: must hold a mapping of tensors"),
    "weights-wrong-shape": (edit_weights(lambda w: {**w, "live.W2": torch.zeros(1, 30, 31)}),
                            "weights.pt: live.W2: must be float32 of shape (1, 30, 30)"),
    "weights-nan": (edit_weights(lambda w: {**w, "target.b3": torch.full((1, 6), float("nan"))}),
                    "weights.pt: target.b3: holds values that are not finite"),
    "weights-adam-step": (edit_weights(lambda w: {**w, "adam.step": w["adam.step"] + 1}),
                          "weights.pt: adam.step: "),
    "weights-generator": (edit_weights(lambda w: {**w, "generator": torch.zeros(3, dtype=torch.uint8)}),
                          "weights.pt: generator: must be uint8 of shape (5056,)"),
    "current-binary": (replace("CURRENT", b"\xff\xfe\x00\x01"), "CURRENT: does not hold the name of a generation"),
    "current-elsewhere": (replace("CURRENT", b"gen-000007\n"), "CURRENT: points to 'gen-000007'"),
}


@pytest.mark.parametrize("edit, message", CASES.values(), ids=CASES.keys())
def test_a_damaged_profile_is_refused_naming_file_and_field_and_left_as_it_was(template, edit, message):
    files = dict(template)
    edit(files)
    refused = load_or_refuse(files)
    assert refused is not None and message in refused, refused
    if not refused.split(": ")[0].endswith("CURRENT"):
        assert "move" in refused and "start the tip afresh" in refused


CALIBRATIONS = {
    "python-tag": (b"!!python/object/apply:os.system ['true']\n", "not readable YAML"),
    "abc": (b"schema_version: 1\ncalibration: {rupture_factor: abc}\n", "calibration.rupture_factor: must be a finite"),
    "half": (b"schema_version: 1\ncalibration: {rupture_factor: 0.5}\n", "calibration.rupture_factor: must lie in [2, 1000]"),
    "nan": (b"schema_version: 1\ncalibration: {rupture_factor: .nan}\n", "calibration.rupture_factor: must be a finite"),
    "misspelt": (b"schema_version: 1\ncalibration: {rupture_facto: 30}\n", "calibration.rupture_facto: not a field"),
    "schema": (b"schema_version: true\ncalibration: {}\n", "not a calibration of schema_version 1"),
}


@pytest.mark.parametrize("text, message", CALIBRATIONS.values(), ids=CALIBRATIONS.keys())
def test_a_damaged_calibration_is_refused_naming_the_field(template, text, message):
    files = {**template, "calibration.yaml": text}
    refused = load_or_refuse(files)
    assert refused is not None and "calibration.yaml: " in refused and message in refused, refused
    assert "nanofab calibrate --tip D" in refused


def test_numbers_a_person_writes_are_read_as_numbers_in_a_calibration(template):
    with tempfile.TemporaryDirectory() as root:
        store = write_tip(Path(root), {**template, "calibration.yaml": b"schema_version: 1\ncalibration:\n"
                                                                       b"  rupture_factor: 3e1\n"
                                                                       b"  baseline_current_amps: 1.0e-9\n"})
        assert store.load_calibration() == {"rupture_factor": 30.0, "baseline_current_amps": 1e-9}


def test_the_remedy_names_the_earlier_generation_to_restore(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    store.save(memory_with_experience(seed=1))
    current = store.save(memory_with_experience(seed=2))
    (current / "episodes.json").write_text('{"a": 1}')
    with pytest.raises(ProfileError, match=r"restore the earlier generation by writing gen-000001 into .*CURRENT"):
        store.load()


def test_a_pretrained_agent_of_the_wrong_shapes_is_refused_naming_the_file(tmp_path, monkeypatch):
    copy = tmp_path / "pretrained"
    shutil.copytree(pretrained_path(), copy)
    weights_path = copy / GENERATION / "weights.pt"
    weights = torch.load(weights_path, weights_only=True)
    torch.save({**weights, "adam.exp_avg": torch.zeros(1, 1000)}, weights_path)
    monkeypatch.setenv("NANOFAB_PRETRAINED", str(copy))
    with pytest.raises(ProfileError, match=r"weights.pt: adam.exp_avg: must be float32 of shape \(1, 1236\).*"
                                           r"git checkout"):
        load_pretrained()


# -- schema 1 as it was written: still read exactly ----------------------------------------------------


SCHEMA_1_PRETRAINED = Path(__file__).parent / "fixtures" / "pretrained-schema-1"
"""The P-agent shipped until issue 12, written in schema 1 by an older nanofab (commit c53df63), kept as it was."""


def test_the_pretrained_agent_once_shipped_in_schema_1_loads_as_it_did(monkeypatch):
    monkeypatch.setenv("NANOFAB_PRETRAINED", str(SCHEMA_1_PRETRAINED))
    memory = load_pretrained()
    assert yaml.safe_load((SCHEMA_1_PRETRAINED / GENERATION / "meta.yaml").read_text())["schema_version"] == 1
    assert "bounded_target" not in memory.agent_state["config"]  # older than the field: takes the default
    assert memory.experiments[0]["source"].startswith("nanofab simulate")
    assert_usable(memory)


def test_a_profile_from_before_inherited_transitions_loads(template):
    files = dict(template)
    edit_npz(lambda a: a.pop("inherited"))(files)
    assert load_or_refuse(files) is None


def test_a_note_that_looks_like_a_number_stays_text(tmp_path):
    store = TipStore.for_tip(tmp_path, "D")
    store.save(rich_memory())
    assert store.load().experiments[0]["confirmation"]["note"] == "1e5"


# -- properties: whatever the damage, a memory or a ProfileError, and the files unchanged ---------------

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=6),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)


def meta_paths(meta: dict) -> list[tuple]:
    """Every field of the template's meta.yaml as a path of keys and indices, and a few that do not exist."""
    paths: list[tuple] = [("extra",), ("agent_config", "T_extra"), ("experiments", 0, "extra")]
    for key, value in meta.items():
        paths.append((key,))
        if isinstance(value, dict):
            paths += [(key, k) for k in value]
        if key == "experiments":
            for i, e in enumerate(value):
                paths.append((key, i))
                paths += [(key, i, k) for k in e]
                if e.get("confirmation"):
                    paths += [(key, i, "confirmation", k) for k in e["confirmation"]]
    return paths


def change_at(document, path, value, delete):
    *parents, last = path
    for key in parents:
        document = document[key]
    if delete:
        if isinstance(document, dict):
            document.pop(last, None)
        else:
            del document[last]
    else:
        document[last] = value


@PROPERTY
@given(data=st.data())
def test_any_change_to_the_metadata_gives_a_memory_or_a_profile_error(data):
    template = dict(saved_files())
    meta = yaml.safe_load(template[META])
    path = data.draw(st.sampled_from(meta_paths(meta)))
    change_at(meta, path, data.draw(json_values), delete=data.draw(st.booleans()))
    load_or_refuse({**template, META: yaml.safe_dump(meta).encode()})


@PROPERTY
@given(data=st.data())
def test_any_episode_log_gives_a_memory_or_a_profile_error(data):
    template = dict(saved_files())
    name = f"{GENERATION}/episodes.json"
    if data.draw(st.booleans()):
        episodes = data.draw(json_values)
    else:
        episodes = json.loads(template[name])
        record = data.draw(st.sampled_from(episodes))
        key = data.draw(st.sampled_from(sorted(record) + ["extra"]))
        change_at(record, (key,), data.draw(json_values), delete=data.draw(st.booleans()))
    load_or_refuse({**template, name: json.dumps(episodes).encode()})


DTYPES = st.sampled_from([np.float32, np.float64, np.int64, np.int32, np.uint8, np.bool_, np.dtype("<U3")])


@PROPERTY
@given(data=st.data())
def test_any_experience_arrays_give_a_memory_or_a_profile_error(data):
    template = dict(saved_files())
    arrays = dict(np.load(io.BytesIO(template[f"{GENERATION}/experience.npz"])))
    key = data.draw(st.sampled_from(sorted(arrays)))
    how = data.draw(st.sampled_from(["drop", "replace", "poke"]))
    if how == "drop":
        del arrays[key]
    elif how == "replace":
        arrays[key] = data.draw(hnp.arrays(DTYPES, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)))
    elif arrays[key].size:  # one value out of place, the array's dtype and shape kept
        values = arrays[key].astype(np.float64).reshape(-1)
        values[data.draw(st.integers(0, values.size - 1))] = data.draw(st.sampled_from([-1.0, 0.5, 5.0, 1e9, -1e9]
                                                                                       + ([np.nan, np.inf] if arrays[key].dtype.kind == "f" else [])))
        arrays[key] = values.reshape(arrays[key].shape).astype(arrays[key].dtype)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    load_or_refuse({**template, f"{GENERATION}/experience.npz": buffer.getvalue()})


TORCH_DTYPES = st.sampled_from([torch.float32, torch.float64, torch.int64, torch.uint8, torch.bool])


@PROPERTY
@given(data=st.data())
def test_any_weights_give_a_memory_or_a_profile_error(data):
    template = dict(saved_files())
    name = f"{GENERATION}/weights.pt"
    weights = torch.load(io.BytesIO(template[name]), weights_only=True)
    key = data.draw(st.sampled_from(sorted(weights) + ["extra"]))
    how = data.draw(st.sampled_from(["drop", "tensor", "value", "poke", "whole"]))
    if how == "drop":
        weights.pop(key, None)
    elif how == "tensor":
        shape = data.draw(st.lists(st.integers(0, 4), max_size=3))
        weights[key] = torch.zeros(shape, dtype=data.draw(TORCH_DTYPES))
    elif how == "value":
        weights[key] = data.draw(json_values)
    elif how == "poke" and key in weights and weights[key].numel():
        flat = weights[key].reshape(-1).clone()
        value = data.draw(st.sampled_from([3.0, 200.0] + ([] if flat.dtype == torch.uint8 else [-1.0])
                                          + ([float("nan"), float("inf")] if flat.dtype.is_floating_point else [])))
        flat[data.draw(st.integers(0, flat.numel() - 1))] = value
        weights[key] = flat.reshape(weights[key].shape)
    elif how == "whole":
        weights = data.draw(json_values)
    buffer = io.BytesIO()
    torch.save(weights, buffer)
    load_or_refuse({**template, name: buffer.getvalue()})


@PROPERTY
@given(data=st.data())
def test_any_bytes_in_any_file_give_a_memory_or_a_profile_error(data):
    template = dict(saved_files())
    name = data.draw(st.sampled_from(sorted(template)))
    original = template[name]
    how = data.draw(st.sampled_from(["truncate", "random", "flip"]))
    if how == "truncate":
        damaged = original[: data.draw(st.integers(0, max(len(original) - 1, 0)))]
    elif how == "random":
        damaged = data.draw(st.binary(max_size=64))
    else:
        at = data.draw(st.integers(0, len(original) - 1))
        damaged = original[:at] + bytes([original[at] ^ data.draw(st.integers(1, 255))]) + original[at + 1:]
    load_or_refuse({**template, name: damaged})


@PROPERTY
@given(data=st.data())
def test_any_calibration_gives_a_calibration_or_a_profile_error(data):
    template = dict(saved_files())
    document = yaml.safe_load(template["calibration.yaml"])
    path = data.draw(st.sampled_from([("schema_version",), ("tip",), ("calibration",), ("extra",)]
                                      + [("calibration", k) for k in document["calibration"]]
                                      + [("calibration", "success_height_angstrom")]))
    change_at(document, path, data.draw(json_values), delete=data.draw(st.booleans()))
    load_or_refuse({**template, "calibration.yaml": yaml.safe_dump(document).encode()})
