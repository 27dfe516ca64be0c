"""A second kind of agent, for the tests only: it shows what a kind must give to be driven, saved and reported.

The tally agent counts, per z layer and action, how often the bond broke, and acts where it broke
least (ties at random). It has its own arrays (tally.npz), its own configuration (none) and no figure.
`register(monkeypatch)` adds it to the registry for one test.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import torch

from nanofab_cli.agent import kinds
from nanofab_cli.agent.interface import ArrayFile
from nanofab_cli.field_checks import SchemaError, mapping

LAYERS = 160
ACTIONS = 5


class TallyAgent:
    """Rupture counts (runs, LAYERS, ACTIONS) and a random generator of `runs` independent runs."""

    kind = "tally"

    def __init__(self, runs: int, seed: int = 0):
        self.generator = torch.Generator().manual_seed(seed)
        self.ruptures = torch.zeros(runs, LAYERS, ACTIONS)
        self.episodes = torch.zeros(runs, dtype=torch.long)

    @classmethod
    def create(cls, variant: str, runs: int, seed: int = 0, options: Mapping[str, Any] | None = None) -> "TallyAgent":
        if variant != "tally":
            raise ValueError(f"unknown variant {variant!r} of the tally agent")
        if options:
            raise ValueError(f"{sorted(options)[0]}: not a setting of the tally agent (it has none)")
        return cls(runs, seed)

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "TallyAgent":
        agent = cls(state["ruptures"].shape[0])
        agent.load_state_dict(state)
        return agent

    @property
    def runs(self) -> int:
        return self.ruptures.shape[0]

    def act(self, position_index: torch.Tensor) -> torch.Tensor:
        z = position_index[:, 2].clamp(0, LAYERS - 1)
        counts = self.ruptures[torch.arange(self.runs), z]
        return (counts + 0.5 * torch.rand(self.runs, ACTIONS, generator=self.generator)).argmin(dim=1)

    def observe(self, s, a, r, s2, terminal, mask) -> None:
        broke = (mask & terminal.bool() & (r < 0)).nonzero().squeeze(1)
        z = s[broke, 2].clamp(0, LAYERS - 1)
        self.ruptures.index_put_((broke, z, a[broke]), torch.ones(len(broke)), accumulate=True)

    def end_episode(self) -> None:
        self.episodes += 1

    def train(self) -> int:
        return 0  # it learns as it observes

    def select(self, rows: torch.Tensor) -> None:
        self.ruptures, self.episodes = self.ruptures[rows], self.episodes[rows]

    def subset(self, rows: torch.Tensor) -> "TallyAgent":
        agent = TallyAgent.from_state_dict(self.state_dict())
        agent.select(rows)
        return agent

    def state_dict(self) -> dict[str, Any]:
        return {"ruptures": self.ruptures.clone(), "episodes": self.episodes.clone(),
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ruptures, self.episodes = state["ruptures"].clone(), state["episodes"].clone()
        self.generator.set_state(state["generator"])

    def mark_inherited(self) -> None:
        self.ruptures *= 0.5  # another tip's ruptures count half

    def reseed(self, seed: int) -> None:
        self.generator.manual_seed(seed)

    def snapshot(self, row: int) -> list[float]:
        return self.ruptures[row].flatten().tolist()


class TallyArrays:
    """interface.ProfileArrays of the tally agent: one file, tally.npz."""

    files = (ArrayFile("tally.npz"),)

    def arrays(self, state):
        return {"tally.npz": {k: v.numpy() for k, v in state.items()}}

    def state(self, arrays, config):
        return {k: torch.from_numpy(np.array(v)) for k, v in arrays["tally.npz"].items()}

    def config(self, state):
        return {}

    def episodes_in_memory(self, state):
        return int(state["episodes"].max()) if state["episodes"].numel() else 0

    def check_config(self, config):
        if mapping("", config):
            raise SchemaError(sorted(config)[0], "the tally agent has no settings")

    def check(self, file, arrays):
        if (arrays["ruptures"] < 0).any():
            raise SchemaError("ruptures", "must not be negative")
        try:
            torch.Generator().set_state(torch.from_numpy(np.array(arrays["generator"])))
        except (RuntimeError, ValueError):
            raise SchemaError("generator", "not the state of a random generator") from None

    def check_snapshot(self, field, values):
        if len(values) != LAYERS * ACTIONS:
            raise SchemaError(field, f"must be the {LAYERS * ACTIONS} rupture counts")


ARRAYS = TallyArrays()


def bytes_per_run(variant: str, max_episodes: int, options: Mapping[str, Any] | None = None) -> int:
    """Its rupture counts and a generator's state."""
    return LAYERS * ACTIONS * 4 + 5056

TALLY = kinds.AgentKind(
    name="tally",
    summary="counts ruptures per z layer and action; acts where the bond broke least",
    variants=("tally",),
    agent_class="tests.agent.toy_kind:TallyAgent",
    profile_arrays="tests.agent.toy_kind:ARRAYS",
    figure=None,
    memory="tests.agent.toy_kind:bytes_per_run",
)


def register(monkeypatch) -> kinds.AgentKind:
    """Add the tally kind to the registry for one test."""
    monkeypatch.setitem(kinds.KINDS, TALLY.name, TALLY)
    return TALLY
