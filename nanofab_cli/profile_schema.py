"""What each file of a tip's profile may hold, checked once as it is read (store.load_generation).

store.py reads the bytes; the checks here say whether what they hold is a profile this nanofab can
use, and if not, which field is wrong. A file that passes gives an agent that its kind rebuilds
(`kinds.get(kind).from_state`) and that can act and train, and records that `lift`, `deposit-check`
and `report` can read.

What every profile holds is checked here: the metadata, the experiments and the episode log, and
the names, dtypes and shapes of the agent's arrays. Which arrays those are, and what else they
must satisfy, is the agent kind's (interface.ProfileArrays; the Q-agent's are in agent/q_profile.py):
each array is checked against the same array of a fresh agent of its kind (`reference_arrays`),
with the free lengths the kind names (the number of transitions) the only ones that may differ.
A profile holds one agent (runs = 1): a tip is one microscope.

Schema 1 is the Q-agent's profile, and names no kind; schema 2 names its agent's kind
(`agent_kind`), whose files follow. Every profile is written in schema 2, so that it says which
kind of agent it holds (profile_format.schema_version_for); schema 1 profiles, the shipped pretrained
agent's among them, are read as the Q-agent's, and an older nanofab refuses a schema 2 profile by
its version instead of misreading its files.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, Callable

import numpy as np
import torch

from nanofab_cli.agent import kinds
from nanofab_cli.agent.interface import ArrayFile
from nanofab_cli.field_checks import SchemaError, choice, integer, is_number, mapping, number, sequence, text
from nanofab_cli.field_checks import found as _found

RUNS = 1
"""Agents in a tip's memory: one microscope is a batch of one run."""

SCHEMA_VERSIONS = (1, 2)
"""The schema versions this nanofab reads (and writes: profile_format.schema_version_for)."""
KIND_OF_SCHEMA_1 = kinds.Q_NETWORK.name
"""Schema 1 names no kind: its profiles are the Q-agent's."""

EXPERIMENT_STATES = ("running", "success", "limit", "abandoned")
EPISODE_OUTCOMES = ("rupture", "success")
ORIGINS = ("fresh", "pretrained")
META_FIELDS = ("schema_version", "tip", "created", "saved", "origin", "agent_config", "experiments",
               "episodes_in_memory")
"""Every field nanofab has written into meta.yaml since schema 1; any other is refused."""
META_FIELDS_2 = META_FIELDS + ("agent_kind",)
"""Schema 2's fields: schema 1's and the agent's kind (required)."""

SNAPSHOT_FIELD = "value_snapshot_params"
"""The episode record's snapshot of the agent (LiftingAgent.snapshot), from which the report draws its
kind's figure; so named when the Q-agent's value function was the only such figure."""

MAX_POSITION_ANGSTROM = 1.0e4
"""|x|, |y|, |z| of a recorded position: 1 µm, far beyond any offset of a lift (a few tens of Å)."""


class SchemaVersionError(SchemaError):
    """A profile that is not damaged but that this nanofab cannot read: another schema version, or a kind
    of agent it does not know. Written by another nanofab: the remedy is that nanofab, not a fresh start."""


# -- scalars -----------------------------------------------------------------------------------------


def position(field: str, value: Any) -> None:
    """[x, y, z] in Å, finite and within MAX_POSITION_ANGSTROM."""
    if not isinstance(value, list) or len(value) != 3:
        raise SchemaError(field, f"must be a position [x, y, z] in Å, found {_found(value)}")
    for axis, v in zip("xyz", value):
        if not is_number(v) or not math.isfinite(v) or abs(v) > MAX_POSITION_ANGSTROM:
            raise SchemaError(f"{field}.{axis}", f"must be a finite number of Å within ±{MAX_POSITION_ANGSTROM:g}, "
                                                 f"found {_found(v)}")


# -- meta.yaml ---------------------------------------------------------------------------------------


def check_meta(meta: dict[str, Any], version: int = 1) -> dict[str, Any]:
    """meta.yaml's document, whose schema_version (`version`) the store has checked: its fields, the
    agent's kind and configuration, and the experiments. A kind this nanofab does not know is a
    SchemaVersionError (not damage)."""
    fields = META_FIELDS if version == 1 else META_FIELDS_2
    unknown = sorted(str(k) for k in meta if k not in fields)
    if unknown:
        raise SchemaError(unknown[0], "not a field of a profile's metadata")
    for key in ("tip", "agent_config", "experiments") + (("agent_kind",) if version >= 2 else ()):
        if key not in meta:
            raise SchemaError(key, "missing")
    kind = agent_kind(meta)
    text("tip", meta["tip"], optional=False)
    for key in ("created", "saved"):
        text(key, meta.get(key))
    if "origin" in meta:
        choice("origin", meta["origin"], ORIGINS)
    if "episodes_in_memory" in meta:
        integer("episodes_in_memory", meta["episodes_in_memory"], low=0)
    check_agent_config(meta["agent_config"], kind)
    check_experiments(meta["experiments"])
    return meta


def agent_kind(meta: dict[str, Any]) -> kinds.AgentKind:
    """The kind of the profile's agent: named by schema 2, the Q-agent's in schema 1."""
    if "agent_kind" not in meta:
        return kinds.get(KIND_OF_SCHEMA_1)
    name = text("agent_kind", meta["agent_kind"], optional=False)
    try:
        return kinds.get(name)
    except kinds.UnknownKindError as exc:
        raise SchemaVersionError("agent_kind", f"{exc}; read this profile with the nanofab that wrote it, "
                                               "or with one that has that kind (nanofab_cli/agent/kinds.py)") from None


def check_agent_config(config: Any, kind: kinds.AgentKind | None = None) -> None:
    """agent_config: the configuration of the agent's kind (the Q-agent's: AgentConfig's fields), checked by it."""
    try:
        (kind or kinds.get(KIND_OF_SCHEMA_1)).arrays().check_config(config)
    except SchemaError as exc:
        raise SchemaError("agent_config" + (f".{exc.field}" if exc.field else ""), exc.problem) from None


# -- experiments (meta.yaml) and episodes (episodes.json) ------------------------------------------------


def check_experiments(experiments: Any) -> list[dict[str, Any]]:
    """One record per experiment, numbered in increasing order; null is an empty list."""
    if experiments is None:
        return []
    sequence("experiments", experiments)
    previous = None
    for i, e in enumerate(experiments):
        field = f"experiments[{i}]"
        mapping(field, e)
        for key in ("number", "state"):
            if key not in e:
                raise SchemaError(f"{field}.{key}", "missing")
        number_ = integer(f"{field}.number", e["number"], low=0)
        if previous is not None and number_ <= previous:
            raise SchemaError(f"{field}.number", f"{number_} does not follow experiment {previous}")
        previous = number_
        choice(f"{field}.state", e["state"], EXPERIMENT_STATES)
        if e.get("n") is not None:
            integer(f"{field}.n", e["n"], low=1)
        for key in ("started", "ended", "source"):
            text(f"{field}.{key}", e.get(key))
        if e.get("settings") is not None:
            mapping(f"{field}.settings", e["settings"])
        if e.get("confirmation") is not None:
            _check_confirmation(f"{field}.confirmation", e["confirmation"])
    return experiments


def _check_confirmation(field: str, c: Any) -> None:
    mapping(field, c)
    for key in ("vacancy", "tip_changed"):
        if not isinstance(c.get(key), bool):
            raise SchemaError(f"{field}.{key}", f"must be true or false, found {_found(c.get(key))}")
    for key in ("note", "recorded"):
        text(f"{field}.{key}", c.get(key))
    image = c.get("image")
    if image is not None:
        mapping(f"{field}.image", image)
        text(f"{field}.image.path", image.get("path"), optional=False)
        sha = text(f"{field}.image.sha256", image.get("sha256"), optional=False)
        if len(sha) != 64 or any(ch not in "0123456789abcdef" for ch in sha):
            raise SchemaError(f"{field}.image.sha256", f"must be 64 hexadecimal digits, found {_found(sha)}")


def check_episodes(episodes: Any, check_snapshot: Callable[[str, list], None] | None = None) -> list[dict[str, Any]]:
    """The episode log: a list of records, each with its experiment, number and outcome.

    `final_position` and `trajectory` are optional here (the report says so when it needs them), but
    what a record holds must be of its type: it is read by lift (resume), deposit-check and report.
    A record's snapshot of the agent is a list that its kind checks (`check_snapshot`, the Q-agent's
    by default)."""
    if check_snapshot is None:
        check_snapshot = kinds.get(KIND_OF_SCHEMA_1).arrays().check_snapshot
    if not isinstance(episodes, list):
        raise SchemaError("", f"must be a list of episode records, found {_found(episodes)}")
    for i, r in enumerate(episodes):
        field = f"[{i}]"
        if not isinstance(r, dict):
            raise SchemaError(field, f"must be an episode record (a mapping), found {_found(r)}")
        for key in ("experiment", "episode", "outcome"):
            if key not in r:
                raise SchemaError(f"{field}.{key}", "missing")
        integer(f"{field}.experiment", r["experiment"], low=0)
        integer(f"{field}.episode", r["episode"], low=1)
        choice(f"{field}.outcome", r["outcome"], EPISODE_OUTCOMES)
        if "tip_episode" in r:
            integer(f"{field}.tip_episode", r["tip_episode"], low=1)
        if "steps" in r:
            integer(f"{field}.steps", r["steps"], low=0)
        for key in ("started", "ended"):
            text(f"{field}.{key}", r.get(key))
        if r.get("duration_s") is not None and number(f"{field}.duration_s", r["duration_s"]) < 0:
            raise SchemaError(f"{field}.duration_s", f"must not be negative, found {r['duration_s']}")
        if r.get("final_position") is not None:
            position(f"{field}.final_position", r["final_position"])
        if r.get("trajectory") is not None:
            for k, point in enumerate(sequence(f"{field}.trajectory", r["trajectory"])):
                position(f"{field}.trajectory[{k}]", point)
        if r.get(SNAPSHOT_FIELD) is not None:
            check_snapshot(f"{field}.{SNAPSHOT_FIELD}", sequence(f"{field}.{SNAPSHOT_FIELD}", r[SNAPSHOT_FIELD]))
    return episodes


# -- the agent's arrays (weights.pt and experience.npz for the Q-agent) --------------------------------


@lru_cache(maxsize=None)
def reference_arrays(kind_name: str) -> dict[str, dict[str, tuple[Any, tuple[int, ...]]]]:
    """File -> array name -> (dtype, shape) of a fresh agent of one run of the kind; the arrays for people
    are left out, and a free length is that of a fresh agent (0 transitions)."""
    kind = kinds.get(kind_name)
    profile = kind.arrays()
    written = profile.arrays(kind.create(runs=RUNS).state_dict())
    return {
        spec.name: {k: (v.dtype, tuple(v.shape)) for k, v in written[spec.name].items() if k not in spec.for_people}
        for spec in profile.files
    }


def is_tensor_file(spec: ArrayFile) -> bool:
    """A .pt file holds torch tensors; any other (.npz) numpy arrays."""
    return spec.name.endswith(".pt")


def check_arrays(spec: ArrayFile, arrays: Any, reference: dict[str, tuple[Any, tuple[int, ...]]]) -> None:
    """One file's arrays: a mapping holding every array of the reference (the optional ones may be missing),
    each of the reference's dtype and shape (the free lengths aside) and finite if it holds floats; and,
    if the file refuses others, nothing else."""
    tensors = is_tensor_file(spec)
    if not isinstance(arrays, dict):
        raise SchemaError("", f"must hold a mapping of {'tensors' if tensors else 'arrays'}, "
                              f"found a {type(arrays).__name__}")
    if spec.others_refused:
        for key in arrays:
            if key not in reference and key not in spec.for_people:
                raise SchemaError(str(key)[:40], f"not {'a tensor' if tensors else 'an array'} of an agent's state")
    for key, (dtype, shape) in reference.items():
        if key not in arrays:
            if key in spec.optional:
                continue
            raise SchemaError(key, "missing")
        array = arrays[key]
        if tensors and not isinstance(array, torch.Tensor):
            raise SchemaError(key, f"must be a tensor, found a {type(array).__name__}")
        axis = spec.free_axes.get(key)
        if axis is not None and array.ndim > axis:
            shape = shape[:axis] + (array.shape[axis],) + shape[axis + 1:]
        if array.dtype != dtype or tuple(array.shape) != shape:
            wanted = _describe(dtype, shape if axis is None else shape[:axis] + ("n",) + shape[axis + 1:])
            raise SchemaError(key, f"must be {wanted}, found {_describe(array.dtype, tuple(array.shape))}")
        if not _finite(array):
            raise SchemaError(key, "holds values that are not finite (NaN or infinity)")


def _finite(array: Any) -> bool:
    if isinstance(array, torch.Tensor):
        return not array.dtype.is_floating_point or bool(torch.isfinite(array).all())
    return array.dtype.kind != "f" or bool(np.isfinite(array).all())


def _describe(dtype: Any, shape: tuple) -> str:
    name = str(dtype).replace("torch.", "")
    return f"{name} of shape ({', '.join(str(d) for d in shape)}{',' if len(shape) == 1 else ''})"
