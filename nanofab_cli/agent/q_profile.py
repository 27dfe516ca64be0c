"""The Q-agent's state in a tip's profile: its two files of arrays, how its state_dict maps to them, what they may hold.

weights.pt holds the live and target networks layer by layer (network.LAYOUT), Adam's moments and
step, the episode and training-step counts and the random generator's state; experience.npz holds the
replay (transitions as lattice indices, their priorities, the counts and how many were inherited)
and, for a person reading the profile, this tip's rupture and success positions in Å.

The store has checked every array's name, dtype and shape against a fresh agent's before `check`
sees it (profile_schema.check_arrays); what is left here is what only this agent knows. No I/O:
the store reads and writes the bytes.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

import numpy as np
import torch

from nanofab_cli.agent import lattice, network
from nanofab_cli.agent.config import AgentConfig, range_problem
from nanofab_cli.agent.interface import ArrayFile
from nanofab_cli.agent.learner import snapshot_network
from nanofab_cli.agent.replay import COLUMNS
from nanofab_cli.field_checks import SchemaError, found, integer, is_number, mapping, number

WEIGHTS = ArrayFile("weights.pt")
EXPERIENCE = ArrayFile(
    "experience.npz",
    free_axes={"data": 1, "priority": 1},  # the number of transitions
    optional=("inherited",),  # profiles written before it inherited nothing
    for_people=("rupture_positions_angstrom", "success_positions_angstrom"),
    others_refused=False,
)

MAX_LATTICE_INDEX = (1 << 15) - 1
"""A lattice index must fit the 16 bits per axis of `lattice.key`."""


def weights_tensors(state: dict[str, Any]) -> dict[str, torch.Tensor]:
    """The tensors of weights.pt for an agent's state: each network layer, Adam's state, the counts, the generator."""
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


def terminal_positions(experience: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """This tip's rupture and success positions (Å) of run 0, for a reader of the profile (the agent derives
    its own); those inherited from a pretrained memory are not this tip's and are left out."""
    data, size = experience["data"], experience["size"]
    if data.shape[0] == 0 or data.shape[1] == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    inherited = int(experience["inherited"][0]) if "inherited" in experience else 0
    rows = data[0, inherited : int(size[0])]
    terminal, reward = rows[:, COLUMNS.terminal] > 0, rows[:, COLUMNS.r]
    s2 = rows[:, COLUMNS.s2] * np.asarray(lattice.STEP_ANGSTROM)
    return s2[terminal & (reward < 0)], s2[terminal & (reward > 0)]


class QNetworkArrays:
    """interface.ProfileArrays of the Q-agent (learner.Agent)."""

    files = (WEIGHTS, EXPERIENCE)

    def arrays(self, state: dict[str, Any]) -> dict[str, dict[str, Any]]:
        """weights.pt's tensors and experience.npz's arrays (the replay, then the positions for people)."""
        experience = {k: v.numpy() for k, v in state["experience"].items()}
        ruptures, successes = terminal_positions(experience)
        return {
            WEIGHTS.name: weights_tensors(state),
            EXPERIENCE.name: {**experience, "rupture_positions_angstrom": ruptures,
                              "success_positions_angstrom": successes},
        }

    def state(self, arrays: dict[str, dict[str, Any]], config: dict[str, Any]) -> dict[str, Any]:
        """The agent's state_dict (Agent.from_state_dict) from checked weights, experience and configuration."""
        weights, experience = arrays[WEIGHTS.name], arrays[EXPERIENCE.name]

        def flat(prefix: str) -> torch.Tensor:
            return torch.cat([weights[f"{prefix}.{name}"].reshape(weights[f"{prefix}.{name}"].shape[0], -1)
                              for name, _ in network.LAYOUT], dim=1)

        return {
            "config": config,
            "params": flat("live"),
            "target_params": flat("target"),
            "adam": {k.split(".", 1)[1]: v for k, v in weights.items() if k.startswith("adam.")},
            "experience": {k: torch.from_numpy(np.array(v)) for k, v in experience.items()
                           if k not in EXPERIENCE.for_people},
            "episodes": weights["episodes"],
            "train_steps": weights["train_steps"],
            "generator": weights["generator"],
        }

    def config(self, state: dict[str, Any]) -> dict[str, Any]:
        return dict(state["config"])

    def episodes_in_memory(self, state: dict[str, Any]) -> int:
        return int(state["episodes"].max()) if state["episodes"].numel() else 0

    def check_config(self, config: Any) -> None:
        """AgentConfig's fields only, each of its type and range.

        A missing field takes AgentConfig's default, as it does for the profiles written before that
        field existed (the shipped pretrained agent has no `bounded_target`)."""
        mapping("", config)
        hints = typing.get_type_hints(AgentConfig)
        names = [f.name for f in dataclasses.fields(AgentConfig)]
        for key, value in config.items():
            if key not in names:
                raise SchemaError(key, f"not a setting of the agent (the settings are {', '.join(names)})")
            kind = hints[key]
            if kind is bool:
                if not isinstance(value, bool):
                    raise SchemaError(key, f"must be true or false, found {found(value)}")
                continue
            if kind is int:
                integer(key, value)
            else:
                number(key, value)
            problem = range_problem(key, value)
            if problem:
                raise SchemaError(key, f"{problem}, found {value}")
        try:
            AgentConfig(**config)
        except (TypeError, ValueError) as exc:
            raise SchemaError("", str(exc)) from None

    def check(self, file: str, arrays: dict[str, Any]) -> None:
        if file == WEIGHTS.name:
            _check_weights(arrays)
        else:
            _check_experience(arrays)

    def check_snapshot(self, field: str, values: list) -> None:
        """The live network's parameters, N_PARAMS finite numbers, and its input scale (learner.snapshot_network;
        a snapshot written before snapshots named their scale has the parameters alone)."""
        if (len(values) not in (network.N_PARAMS, network.N_PARAMS + 1)
                or not all(is_number(v) and math.isfinite(v) for v in values)):
            raise SchemaError(field, f"must be the network's {network.N_PARAMS} finite parameters and its input scale")
        try:
            snapshot_network(values)  # the scale's bounds: the figure reads a snapshot by the same rule
        except ValueError as exc:
            raise SchemaError(field, str(exc)) from None


def _check_weights(weights: dict[str, torch.Tensor]) -> None:
    """Adam's second moments, the counts (which must agree) and the generator's state."""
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


def _check_experience(experience: dict[str, np.ndarray]) -> None:
    """The transitions (lattice indices), their priorities, and the counts."""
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
    indices = np.concatenate([data[..., COLUMNS.s], data[..., COLUMNS.s2]], axis=-1)
    if (indices != np.round(indices)).any() or (np.abs(indices) > MAX_LATTICE_INDEX).any():
        raise SchemaError("data", f"positions must be whole lattice indices within ±{MAX_LATTICE_INDEX}")
    actions = data[..., COLUMNS.a]
    if (actions != np.round(actions)).any() or (actions < 0).any() or (actions >= lattice.N_ACTIONS).any():
        raise SchemaError("data", f"actions must be whole numbers from 0 to {lattice.N_ACTIONS - 1}")
    if not np.isin(data[..., COLUMNS.terminal], (0.0, 1.0)).all():
        raise SchemaError("data", "terminal flags must be 0 or 1")


ARRAYS = QNetworkArrays()
"""The Q-agent's kind names this (kinds.Q_NETWORK.profile_arrays)."""
