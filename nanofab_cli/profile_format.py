"""The bytes of a generation's files: written from a tip's memory, and read back and checked.

A generation holds meta.yaml (the tip's records, the agent's kind and configuration), episodes.json
(the episode log) and the files of its agent's kind (interface.ProfileArrays.files; the Q-agent's
are weights.pt and experience.npz). No I/O here (store.py reads and writes the files): each
`decode_*` takes a file's bytes and returns what it holds, or raises SchemaError naming the field and
the problem. Reading never runs code from a profile: tensors load with `weights_only=True`, arrays
with `allow_pickle=False`, metadata with `drivers.yamlfile.load` (safe_load's rules, numbers as a
person writes them), the episode log with `json`.
"""

from __future__ import annotations

import io
import json
import zipfile
from typing import Any

import numpy as np
import torch
import yaml

from drivers import yamlfile
from nanofab_cli import field_checks, profile_schema
from nanofab_cli.agent import kinds
from nanofab_cli.agent.interface import ArrayFile
from nanofab_cli.profile_schema import SchemaError, SchemaVersionError


class _ProfileDumper(yaml.SafeDumper):
    """safe_dump, quoting every string that drivers.yamlfile.load would read back as a number.

    PyYAML quotes a string only where its own (YAML 1.1) resolver would read another type: a note
    "1e5" would be written bare and read back by yamlfile.load as the number 100000.0."""


_ProfileDumper.yaml_implicit_resolvers = yamlfile.NumberLoader.yaml_implicit_resolvers


def dump_yaml(document: dict[str, Any]) -> bytes:
    """YAML that drivers.yamlfile.load reads back as the same document."""
    return yaml.dump(document, Dumper=_ProfileDumper, sort_keys=False).encode()


# -- writing ------------------------------------------------------------------------------------------


def schema_version_for(kind: str) -> int:
    """The schema a profile of `kind` is written in: always the newest, 2, which records the agent's kind.

    Schema 1 profiles (the Q-agent's, the shipped pretrained agent among them) are still read, as the
    Q-agent's; an older nanofab refuses a schema 2 profile by its version, in one line, instead of
    misreading its files."""
    return 2


def encode_generation(memory, saved: str | None) -> dict[str, bytes]:
    """The files of one generation of `memory` (a store.TipMemory), saved at `saved`, as bytes."""
    kind = kinds.get(memory.agent_kind)
    profile = kind.arrays()
    state = memory.agent_state
    version = schema_version_for(kind.name)
    meta = {
        "schema_version": version,
        "tip": memory.tip,
        "created": memory.created,
        "saved": saved,
        "origin": memory.origin,
        **({"agent_kind": kind.name} if version >= 2 else {}),
        "agent_config": profile.config(state),
        "experiments": memory.experiments,
        "episodes_in_memory": profile.episodes_in_memory(state),
    }
    arrays = profile.arrays(state)
    files = {"meta.yaml": dump_yaml(meta)}
    for spec in profile.files:
        files[spec.name] = encode_arrays(spec, arrays[spec.name])
    files["episodes.json"] = json.dumps(memory.episodes).encode()
    return files


NPZ_ENTRY_TIME = (1980, 1, 1, 0, 0, 0)
"""The time stamped on every entry of an .npz a profile holds: zip's earliest, the same on every save, so that
the same arrays give the same bytes (np.savez stamps the time of writing)."""


def encode_arrays(spec: ArrayFile, arrays: dict[str, Any]) -> bytes:
    """A file of tensors (torch.save of a mapping) or of arrays (an .npz, as np.savez writes it but for its
    entries' times): the same arrays give the same bytes."""
    buffer = io.BytesIO()
    if profile_schema.is_tensor_file(spec):
        torch.save(arrays, buffer)
        return buffer.getvalue()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, array in arrays.items():
            entry = zipfile.ZipInfo(f"{name}.npy", date_time=NPZ_ENTRY_TIME)
            with archive.open(entry, "w", force_zip64=True) as out:
                np.lib.format.write_array(out, np.asanyarray(array), allow_pickle=False)
    return buffer.getvalue()


# -- reading ------------------------------------------------------------------------------------------


def decode_meta(raw: bytes) -> dict[str, Any]:
    """meta.yaml: the fields, the agent's kind and configuration and the experiments, checked."""
    try:
        meta = yamlfile.load(raw.decode("utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError, RecursionError) as exc:
        raise SchemaError("", f"not readable metadata ({exc.__class__.__name__})") from None
    if not isinstance(meta, dict) or "schema_version" not in meta:
        raise SchemaError("", "no schema_version; not a nanofab profile")
    version = meta["schema_version"]
    if not field_checks.is_int(version) or version not in profile_schema.SCHEMA_VERSIONS:
        readable = ", ".join(str(v) for v in profile_schema.SCHEMA_VERSIONS)
        raise SchemaVersionError("", f"schema_version {version!r:.20} is not one this nanofab reads "
                                     f"({readable}); use a matching nanofab version")
    return profile_schema.check_meta(meta, version)


def decode_arrays(spec: ArrayFile, raw: bytes, kind: kinds.AgentKind) -> dict[str, Any]:
    """One of the kind's files: its arrays, checked against a fresh agent's and then by the kind."""
    reference = profile_schema.reference_arrays(kind.name)[spec.name]
    if profile_schema.is_tensor_file(spec):
        try:
            arrays = torch.load(io.BytesIO(raw), weights_only=True)
        except Exception as exc:  # torch raises many types for a damaged file
            raise SchemaError("", f"damaged ({exc.__class__.__name__}: {str(exc)[:80]})") from None
    else:
        try:
            with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
                names = [k for k in npz.files if k not in spec.for_people]
                if not spec.others_refused:
                    names = [k for k in names if k in reference]
                arrays = {k: npz[k] for k in names}
        except Exception as exc:  # zipfile, numpy's format reader and its refusal of pickles raise many types
            raise SchemaError("", f"damaged ({exc.__class__.__name__})") from None
    profile_schema.check_arrays(spec, arrays, reference)
    kind.arrays().check(spec.name, arrays)
    return arrays


def decode_episodes(raw: bytes, kind: kinds.AgentKind | None = None) -> list[dict[str, Any]]:
    """episodes.json: the episode records, checked (their snapshots of the agent by its kind)."""
    try:
        episodes = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise SchemaError("", f"damaged ({exc.__class__.__name__})") from None
    return profile_schema.check_episodes(episodes, None if kind is None else kind.arrays().check_snapshot)
