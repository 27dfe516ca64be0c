"""The bytes of a generation's four files: written from a tip's memory, and read back and checked.

No I/O here (store.py reads and writes the files): each `decode_*` takes a file's bytes and returns
what it holds, or raises SchemaError naming the field and the problem. Reading never runs code from
a profile: tensors load with `weights_only=True`, arrays with `allow_pickle=False`, metadata with
`drivers.yamlfile.load` (safe_load's rules, numbers as a person writes them), the episode log with `json`.
"""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np
import torch
import yaml

from drivers import yamlfile
from nanofab_cli import profile_schema
from nanofab_cli.profile_schema import SchemaError

EXPERIENCE_ARRAYS = ("data", "priority", "size", "max_priority", "inherited")
"""The arrays of experience.npz the agent reads; the rupture and success positions beside them are for people."""


class SchemaVersionError(SchemaError):
    """A profile of another schema version: not damaged, written by another nanofab."""


class _ProfileDumper(yaml.SafeDumper):
    """safe_dump, quoting every string that drivers.yamlfile.load would read back as a number.

    PyYAML quotes a string only where its own (YAML 1.1) resolver would read another type: a note
    "1e5" would be written bare and read back by yamlfile.load as the number 100000.0."""


_ProfileDumper.yaml_implicit_resolvers = yamlfile.NumberLoader.yaml_implicit_resolvers


def dump_yaml(document: dict[str, Any]) -> bytes:
    """YAML that drivers.yamlfile.load reads back as the same document."""
    return yaml.dump(document, Dumper=_ProfileDumper, sort_keys=False).encode()


# -- the agent's state as tensors and arrays ------------------------------------------------------------


def weights_tensors(state: dict[str, Any]) -> dict[str, torch.Tensor]:
    """The tensors of weights.pt for an agent's state: each network layer, Adam's state, the counts, the generator."""
    from nanofab_cli.agent import network

    out: dict[str, torch.Tensor] = {}
    for prefix, flat in (("live", state["params"]), ("target", state["target_params"])):
        for name, tensor in network.views(flat).items():
            out[f"{prefix}.{name}"] = tensor.clone()
    for name, tensor in state["adam"].items():
        out[f"adam.{name}"] = tensor.clone()
    out["episodes"] = state["episodes"].clone()
    out["train_steps"] = state["train_steps"].clone()
    out["generator"] = state["generator"].clone()
    return out


def agent_state(weights: dict[str, torch.Tensor], experience: dict[str, np.ndarray], config: dict) -> dict:
    """The agent's state_dict (Agent.from_state_dict) from checked weights, experience and configuration."""
    from nanofab_cli.agent import network

    def flat(prefix: str) -> torch.Tensor:
        return torch.cat([weights[f"{prefix}.{name}"].reshape(weights[f"{prefix}.{name}"].shape[0], -1)
                          for name, _ in network.LAYOUT], dim=1)

    return {
        "config": config,
        "params": flat("live"),
        "target_params": flat("target"),
        "adam": {k.split(".", 1)[1]: v for k, v in weights.items() if k.startswith("adam.")},
        "experience": {k: torch.from_numpy(np.array(v)) for k, v in experience.items()},
        "episodes": weights["episodes"],
        "train_steps": weights["train_steps"],
        "generator": weights["generator"],
    }


def terminal_positions(experience: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """This tip's rupture and success positions (Å) of run 0, for a reader of the profile (the agent derives
    its own); those inherited from a pretrained memory are not this tip's and are left out."""
    from nanofab_cli.agent import lattice

    data, size = experience["data"], experience["size"]
    if data.shape[0] == 0 or data.shape[1] == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    inherited = int(experience["inherited"][0]) if "inherited" in experience else 0
    rows = data[0, inherited : int(size[0])]
    terminal = rows[:, 8] > 0
    s2 = rows[:, 5:8] * np.asarray(lattice.STEP_ANGSTROM)
    return s2[terminal & (rows[:, 4] < 0)], s2[terminal & (rows[:, 4] > 0)]


# -- writing ------------------------------------------------------------------------------------------


def encode_generation(memory, schema_version: int, saved: str) -> dict[str, bytes]:
    """The four files of one generation of `memory` (a store.TipMemory), saved at `saved`, as bytes."""
    state = memory.agent_state
    experience = {k: v.numpy() for k, v in state["experience"].items()}
    meta = {
        "schema_version": schema_version,
        "tip": memory.tip,
        "created": memory.created,
        "saved": saved,
        "origin": memory.origin,
        "agent_config": dict(state["config"]),
        "experiments": memory.experiments,
        "episodes_in_memory": int(state["episodes"].max()) if state["episodes"].numel() else 0,
    }
    weights = io.BytesIO()
    torch.save(weights_tensors(state), weights)
    arrays = io.BytesIO()
    ruptures, successes = terminal_positions(experience)
    np.savez(arrays, **experience, rupture_positions_angstrom=ruptures, success_positions_angstrom=successes)
    return {
        "meta.yaml": dump_yaml(meta),
        "weights.pt": weights.getvalue(),
        "experience.npz": arrays.getvalue(),
        "episodes.json": json.dumps(memory.episodes).encode(),
    }


# -- reading ------------------------------------------------------------------------------------------


def decode_meta(raw: bytes, schema_version: int) -> dict[str, Any]:
    """meta.yaml: the fields, the agent's configuration and the experiments, checked."""
    try:
        meta = yamlfile.load(raw.decode("utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError, RecursionError) as exc:
        raise SchemaError("", f"not readable metadata ({exc.__class__.__name__})") from None
    if not isinstance(meta, dict) or "schema_version" not in meta:
        raise SchemaError("", "no schema_version; not a nanofab profile")
    version = meta["schema_version"]
    if not profile_schema.is_int(version) or version != schema_version:
        raise SchemaVersionError("", f"schema_version {version!r:.20} is not the one this nanofab reads "
                                     f"({schema_version}); use a matching nanofab version")
    return profile_schema.check_meta(meta)


def decode_weights(raw: bytes) -> dict[str, torch.Tensor]:
    """weights.pt: the networks, Adam's state, the counts and the random generator, checked."""
    try:
        weights = torch.load(io.BytesIO(raw), weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged file
        raise SchemaError("", f"damaged ({exc.__class__.__name__}: {str(exc)[:80]})") from None
    return profile_schema.check_weights(weights)


def decode_experience(raw: bytes) -> dict[str, np.ndarray]:
    """experience.npz: the transitions, their priorities and the counts, checked."""
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            experience = {k: npz[k] for k in EXPERIENCE_ARRAYS if k in npz}
    except Exception as exc:  # zipfile, numpy's format reader and its refusal of pickles raise many types
        raise SchemaError("", f"damaged ({exc.__class__.__name__})") from None
    profile_schema.check_experience(experience)
    return experience


def decode_episodes(raw: bytes) -> list[dict[str, Any]]:
    """episodes.json: the episode records, checked."""
    try:
        episodes = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise SchemaError("", f"damaged ({exc.__class__.__name__})") from None
    return profile_schema.check_episodes(episodes)
