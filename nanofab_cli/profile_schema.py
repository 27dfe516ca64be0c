"""What each file of a tip's profile may hold, checked once as it is read (store.load_generation).

store.py reads the bytes; the checks here say whether what they hold is a profile this nanofab can
use, and if not, which field is wrong. A file that passes gives an agent that `Agent.from_state_dict`
takes and that can act and train, and records that `lift`, `deposit-check` and `report` can read.

The agent's arrays are checked against a fresh agent's own state (`reference_weights`,
`reference_experience`): the same names, dtypes and shapes, the network's layout (network.LAYOUT)
included, with the replay capacity (the number of transitions) the only free dimension. A profile
holds one agent (runs = 1): a tip is one microscope.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from functools import lru_cache
from typing import Any

import numpy as np
import torch

RUNS = 1
"""Agents in a tip's memory: one microscope is a batch of one run."""

EXPERIMENT_STATES = ("running", "success", "limit", "abandoned")
EPISODE_OUTCOMES = ("rupture", "success")
ORIGINS = ("fresh", "pretrained")
META_FIELDS = ("schema_version", "tip", "created", "saved", "origin", "agent_config", "experiments",
               "episodes_in_memory")
"""Every field nanofab has written into meta.yaml since schema 1; any other is refused."""

MAX_POSITION_ANGSTROM = 1.0e4
"""|x|, |y|, |z| of a recorded position: 1 µm, far beyond any offset of a lift (a few tens of Å)."""
MAX_LATTICE_INDEX = (1 << 15) - 1
"""A lattice index must fit the 16 bits per axis of `lattice.key`."""


class SchemaError(ValueError):
    """One field of a profile's file holds what a profile may not: the field's path and the problem."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field, self.problem = field, problem


# -- scalars -----------------------------------------------------------------------------------------


def _found(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def is_int(value: Any) -> bool:
    """An integer, and not a bool (YAML and JSON `true` are not counts)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def integer(field: str, value: Any, low: int | None = None, high: int | None = None) -> int:
    if not is_int(value):
        raise SchemaError(field, f"must be a whole number, found {_found(value)}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise SchemaError(field, f"must lie in [{low}, {high if high is not None else '...'}], found {value}")
    return value


def number(field: str, value: Any) -> float:
    """A finite number (ints included)."""
    if not is_number(value) or not math.isfinite(value):
        raise SchemaError(field, f"must be a finite number, found {_found(value)}")
    return float(value)


def text(field: str, value: Any, optional: bool = True) -> str | None:
    if value is None and optional:
        return None
    if not isinstance(value, str):
        raise SchemaError(field, f"must be text{' or null' if optional else ''}, found {_found(value)}")
    return value


def choice(field: str, value: Any, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise SchemaError(field, f"must be one of {', '.join(allowed)}, found {_found(value)}")
    return value


def mapping(field: str, value: Any) -> dict:
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise SchemaError(field, f"must be a mapping (name: value), found {_found(value)}")
    return value


def sequence(field: str, value: Any) -> list:
    if not isinstance(value, list):
        raise SchemaError(field, f"must be a list, found {_found(value)}")
    return value


def position(field: str, value: Any) -> None:
    """[x, y, z] in Å, finite and within MAX_POSITION_ANGSTROM."""
    if not isinstance(value, list) or len(value) != 3:
        raise SchemaError(field, f"must be a position [x, y, z] in Å, found {_found(value)}")
    for axis, v in zip("xyz", value):
        if not is_number(v) or not math.isfinite(v) or abs(v) > MAX_POSITION_ANGSTROM:
            raise SchemaError(f"{field}.{axis}", f"must be a finite number of Å within ±{MAX_POSITION_ANGSTROM:g}, "
                                                 f"found {_found(v)}")


# -- meta.yaml ---------------------------------------------------------------------------------------


def check_meta(meta: dict[str, Any]) -> dict[str, Any]:
    """meta.yaml's document, whose schema_version the store has checked: its fields, the agent's
    configuration and the experiments."""
    unknown = sorted(str(k) for k in meta if k not in META_FIELDS)
    if unknown:
        raise SchemaError(unknown[0], "not a field of a profile's metadata")
    for key in ("tip", "agent_config", "experiments"):
        if key not in meta:
            raise SchemaError(key, "missing")
    text("tip", meta["tip"], optional=False)
    for key in ("created", "saved"):
        text(key, meta.get(key))
    if "origin" in meta:
        choice("origin", meta["origin"], ORIGINS)
    if "episodes_in_memory" in meta:
        integer("episodes_in_memory", meta["episodes_in_memory"], low=0)
    check_agent_config(meta["agent_config"])
    check_experiments(meta["experiments"])
    return meta


# Ranges beyond AgentConfig's own checks: what a training run can do in reasonable time and memory.
_CONFIG_RANGES: dict[str, tuple[float, float, str]] = {
    "T_act": (0.0, math.inf, "must be positive"),
    "gamma": (0.0, 1.0, "must lie in [0, 1)"),
    "learning_rate": (0.0, 1.0, "must lie in (0, 1]"),
    "batch_size": (1, 10_000, "must lie in [1, 10000]"),
    "model_fraction": (0.0, 1.0, "must lie in [0, 1)"),
    "target_update_period": (1, 1_000_000, "must lie in [1, 1000000]"),
    "steps_per_episode": (0, 100_000, "must lie in [0, 100000]"),
    "max_train_steps": (0, 100_000, "must lie in [0, 100000] (2000 steps take about 0.3 s)"),
    "dyna_max_walk": (0, 1_000, "must lie in [0, 1000]"),
    "priority_exponent": (0.0, 10.0, "must lie in [0, 10]"),
    "priority_epsilon": (0.0, 1.0, "must lie in (0, 1]"),
    "input_scale_per_angstrom": (0.0, 1000.0, "must lie in (0, 1000]"),
}
_OPEN_LOW = {"T_act", "learning_rate", "priority_epsilon", "input_scale_per_angstrom"}
_OPEN_HIGH = {"gamma", "model_fraction"}


def check_agent_config(config: Any) -> None:
    """agent_config: AgentConfig's fields only, each of its type and range.

    A missing field takes AgentConfig's default, as it does for the profiles written before that
    field existed (the shipped pretrained agent has no `bounded_target`)."""
    from nanofab_cli.agent import AgentConfig

    mapping("agent_config", config)
    hints = typing.get_type_hints(AgentConfig)
    names = [f.name for f in dataclasses.fields(AgentConfig)]
    for key, value in config.items():
        field = f"agent_config.{key}"
        if key not in names:
            raise SchemaError(field, f"not a setting of the agent (the settings are {', '.join(names)})")
        kind = hints[key]
        if kind is bool:
            if not isinstance(value, bool):
                raise SchemaError(field, f"must be true or false, found {_found(value)}")
            continue
        if kind is int:
            integer(field, value)
        else:
            number(field, value)
        if key in _CONFIG_RANGES:
            low, high, problem = _CONFIG_RANGES[key]
            below = value <= low if key in _OPEN_LOW else value < low
            above = value >= high if key in _OPEN_HIGH else value > high
            if below or above:
                raise SchemaError(field, f"{problem}, found {value}")
    try:
        AgentConfig(**config)
    except (TypeError, ValueError) as exc:
        raise SchemaError("agent_config", str(exc)) from None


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


def check_episodes(episodes: Any) -> list[dict[str, Any]]:
    """The episode log: a list of records, each with its experiment, number and outcome.

    `final_position` and `trajectory` are optional here (the report says so when it needs them), but
    what a record holds must be of its type: it is read by lift (resume), deposit-check and report."""
    from nanofab_cli.agent import network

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
        if r.get("value_snapshot_params") is not None:
            params = sequence(f"{field}.value_snapshot_params", r["value_snapshot_params"])
            if len(params) != network.N_PARAMS or not all(is_number(v) and math.isfinite(v) for v in params):
                raise SchemaError(f"{field}.value_snapshot_params",
                                  f"must be the network's {network.N_PARAMS} finite parameters")
    return episodes


# -- weights.pt and experience.npz --------------------------------------------------------------------


@lru_cache(maxsize=1)
def reference_weights() -> dict[str, tuple[torch.dtype, tuple[int, ...]]]:
    """Name -> (dtype, shape) of every tensor of weights.pt, from a fresh agent of one run."""
    from nanofab_cli.agent import Agent, AgentConfig
    from nanofab_cli.profile_format import weights_tensors

    state = Agent(AgentConfig(), RUNS).state_dict()
    return {k: (v.dtype, tuple(v.shape)) for k, v in weights_tensors(state).items()}


@lru_cache(maxsize=1)
def reference_experience() -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """Name -> (dtype, shape) of every array of experience.npz; dimension 1 of data and priority (the
    number of transitions) is free and given as 0."""
    from nanofab_cli.agent.replay import Experience

    return {k: (v.numpy().dtype, tuple(v.shape)) for k, v in Experience(RUNS).state_dict().items()}


OPTIONAL_EXPERIENCE = ("inherited",)
"""Arrays that profiles written before them lack (nothing inherited)."""


def check_weights(weights: Any) -> dict[str, torch.Tensor]:
    """weights.pt: the tensors of the live and target networks, Adam's moments and step, the episode and
    training-step counts and the random generator's state, each of the reference's dtype and shape."""
    if not isinstance(weights, dict):
        raise SchemaError("", f"must hold a mapping of tensors, found a {type(weights).__name__}")
    reference = reference_weights()
    for key in weights:
        if key not in reference:
            raise SchemaError(str(key)[:40], "not a tensor of an agent's state")
    for key, (dtype, shape) in reference.items():
        if key not in weights:
            raise SchemaError(key, "missing")
        tensor = weights[key]
        if not isinstance(tensor, torch.Tensor):
            raise SchemaError(key, f"must be a tensor, found a {type(tensor).__name__}")
        if tensor.dtype != dtype or tuple(tensor.shape) != shape:
            raise SchemaError(key, f"must be {_describe(dtype, shape)}, found {_describe(tensor.dtype, tuple(tensor.shape))}")
        if tensor.dtype.is_floating_point and not bool(torch.isfinite(tensor).all()):
            raise SchemaError(key, "holds values that are not finite (NaN or infinity)")
    if bool((weights["adam.exp_avg_sq"] < 0).any()):
        raise SchemaError("adam.exp_avg_sq", "holds negative second moments")
    for key in ("episodes", "train_steps"):
        if bool((weights[key] < 0).any()):
            raise SchemaError(key, "must not be negative")
    # The agent trains a batch only if every count of training steps agrees (learner._Training).
    if not torch.equal(weights["adam.step"].double(), weights["train_steps"].double()):
        raise SchemaError("adam.step", f"{weights['adam.step'].tolist()} differs from train_steps "
                                       f"{weights['train_steps'].tolist()}")
    try:
        torch.Generator().set_state(weights["generator"])
    except (RuntimeError, ValueError) as exc:
        raise SchemaError("generator", f"not the state of a random generator ({str(exc)[:60]})") from None
    return weights


def check_experience(experience: dict[str, np.ndarray]) -> None:
    """experience.npz: the transitions (lattice indices), their priorities, and the counts."""
    reference = reference_experience()
    for key, (dtype, shape) in reference.items():
        if key not in experience:
            if key in OPTIONAL_EXPERIENCE:
                continue
            raise SchemaError(key, "missing")
        array = experience[key]
        free = key in ("data", "priority")  # dimension 1: the number of transitions
        if free and array.ndim > 1:
            shape = shape[:1] + (array.shape[1],) + shape[2:]
        if array.dtype != dtype or tuple(array.shape) != shape:
            wanted = _describe(dtype, shape[:1] + ("n",) + shape[2:] if free else shape)
            raise SchemaError(key, f"must be {wanted}, found {_describe(array.dtype, array.shape)}")
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            raise SchemaError(key, "holds values that are not finite (NaN or infinity)")
    data, priority = experience["data"], experience["priority"]
    if priority.shape[1] != data.shape[1]:
        raise SchemaError("priority", f"has {priority.shape[1]} transitions, data has {data.shape[1]}")
    if (priority < 0).any():
        raise SchemaError("priority", "holds negative priorities")
    if not (experience["max_priority"] > 0).all():
        raise SchemaError("max_priority", "must be positive")
    size = experience["size"]
    if (size < 0).any() or (size > data.shape[1]).any():
        raise SchemaError("size", f"{size.tolist()} transitions, but data holds {data.shape[1]}")
    inherited = experience.get("inherited")
    if inherited is not None and ((inherited < 0).any() or (inherited > size).any()):
        raise SchemaError("inherited", f"{inherited.tolist()} must lie between 0 and size {size.tolist()}")
    _check_transitions(data)


def _check_transitions(data: np.ndarray) -> None:
    """Each row: s (3 lattice indices), a (an action), r (finite), s' (3 lattice indices), terminal (0 or 1)."""
    from nanofab_cli.agent import lattice

    indices = data[..., [0, 1, 2, 5, 6, 7]]
    if (indices != np.round(indices)).any() or (np.abs(indices) > MAX_LATTICE_INDEX).any():
        raise SchemaError("data", f"positions must be whole lattice indices within ±{MAX_LATTICE_INDEX}")
    actions = data[..., 3]
    if (actions != np.round(actions)).any() or (actions < 0).any() or (actions >= lattice.N_ACTIONS).any():
        raise SchemaError("data", f"actions must be whole numbers from 0 to {lattice.N_ACTIONS - 1}")
    if not np.isin(data[..., 8], (0.0, 1.0)).all():
        raise SchemaError("data", "terminal flags must be 0 or 1")


def _describe(dtype: Any, shape: tuple) -> str:
    name = str(dtype).replace("torch.", "")
    return f"{name} of shape ({', '.join(str(d) for d in shape)}{',' if len(shape) == 1 else ''})"
