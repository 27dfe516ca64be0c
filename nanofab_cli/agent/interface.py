"""What every kind of lifting agent is to the code that drives it: the `LiftingAgent` Protocol.

Three callers drive agents: the agent benchmark (`benchmark/runner.py`, many runs at once), the
lift engine (`episode/engine.py`, one microscope: a batch of one run) with the session that hands it
a starting memory (`episode/session.py`), and the pretrained loader (`benchmark/pretrained.py`).
They use an agent only through the members below, so that a second kind of agent (its own
arrays, its own way of choosing) is driven as the paper's Q-agent is, without their knowing which
they have.

The contract, which every kind keeps:

- **One leading run dimension.** Every tensor an agent takes or gives is `(runs, ...)`: positions
  `(runs, 3)` of lattice indices, actions, rewards, terminal flags and masks `(runs,)`. No method
  loops over runs; the runs of one batch are independent.
- **No I/O.** An agent is given lattice positions and outcomes and returns actions; it opens no
  file and knows no instrument. Its persistence is `state_dict`: everything it knows, as tensors
  and plain values, which the profile store writes as data (the kind names its arrays,
  `ProfileArrays`), never as a pickle.
- **A batch trains together.** `train` is called after an episode of every run of the batch; the
  runs of a batch have had the same number of episodes.
- **Determined by its seed.** The same seed and the same observations give the same actions.

How a kind is made, rebuilt and saved is named in the registry (`agent/kinds.py`), which imports no
torch; this module imports none either.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping, Protocol, runtime_checkable

if TYPE_CHECKING:  # annotations only: this module must not load torch
    import numpy as np
    import torch


@runtime_checkable
class LiftingAgent(Protocol):
    """An agent of `runs` independent runs that lifts a molecule on the lattice (paper Methods)."""

    kind: str
    """The name of its kind in the registry (agent/kinds.py), recorded in a tip's profile."""

    episodes: torch.Tensor
    """(runs,) episodes of experience of each run: after episode k, train uses k."""

    @classmethod
    def create(cls, variant: str, runs: int, seed: int = 0, options: Mapping[str, Any] | None = None) -> LiftingAgent:
        """A new agent of `runs` runs of one of its kind's variants, seeded.

        `options` are named settings of the kind's configuration that a benchmark may set (the
        Q-agent's: any AgentConfig field, such as bounded_target); a kind refuses one it does not have
        with a ValueError naming it. The code that drives agents passes them on without knowing them."""

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> LiftingAgent:
        """The agent whose `state_dict` this is."""

    @property
    def runs(self) -> int:
        """Runs in the batch (one microscope: 1)."""

    def act(self, position_index: torch.Tensor) -> torch.Tensor:
        """One action per run (runs,) for lattice positions (runs, 3)."""

    def observe(self, s: torch.Tensor, a: torch.Tensor, r: torch.Tensor, s2: torch.Tensor,
                terminal: torch.Tensor, mask: torch.Tensor) -> None:
        """Record one real transition (lattice indices) for every run where mask is True."""

    def end_episode(self) -> None:
        """Count one more episode of experience for every run."""

    def train(self) -> int:
        """Learn from the experience after the latest episode of every run; returns the steps taken."""

    def select(self, rows: torch.Tensor) -> None:
        """Keep only the given runs, in that order (finished runs leave the batch)."""

    def subset(self, rows: torch.Tensor) -> LiftingAgent:
        """A new agent of the given runs only; this one is unchanged."""

    def state_dict(self) -> dict[str, Any]:
        """Everything the agent knows, as tensors and plain values (no objects), safe to save and reload."""

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Return to a state given by `state_dict` (an abandoned episode is forgotten this way)."""

    def mark_inherited(self) -> None:
        """Everything it knows so far came from another tip (a pretrained memory handed to a new tip)."""

    def reseed(self, seed: int) -> None:
        """Restart its random generator from `seed` (a pretrained memory given to a tip of another seed)."""

    def snapshot(self, row: int) -> list[float]:
        """Run `row`'s state as its kind's figure reads it: a flat list of numbers (plain JSON data)."""


@dataclass(frozen=True)
class ArrayFile:
    """One file of a kind's arrays in a profile's generation, and what may vary in it.

    A `.pt` file holds torch tensors (written with torch.save, read with weights_only=True), an
    `.npz` file numpy arrays (read with allow_pickle=False). Every array is checked against the
    same array of a fresh agent of one run (its name, dtype and shape) before the kind sees it.
    """

    name: str
    """The file's name in the generation folder, e.g. weights.pt."""
    free_axes: Mapping[str, int] = field(default_factory=dict)
    """Arrays one of whose lengths is free (the number of transitions), and which axis that is."""
    optional: tuple[str, ...] = ()
    """Arrays that profiles written before them lack; the kind's `state` supplies what they mean."""
    for_people: tuple[str, ...] = ()
    """Arrays written for a reader of the profile (and for other tools), never read back."""
    others_refused: bool = True
    """An entry that is not one of the kind's arrays makes the file unreadable (True), or is left unread."""


class ProfileArrays(Protocol):
    """A kind's state in a tip's profile: its files of arrays, how its state maps to them, what they may hold.

    The store writes and reads the bytes; it checks what every profile holds (each array of its
    reference name, dtype and shape, floats finite) and leaves to the kind what only the kind knows
    (a count that must agree with another, a generator's state, an index within range). A check
    that fails raises `nanofab_cli.field_checks.SchemaError(field, problem)`; nothing here does I/O.
    """

    files: tuple[ArrayFile, ...]
    """The kind's files in a generation, besides meta.yaml and episodes.json, in the order they are read."""

    def arrays(self, state: dict[str, Any]) -> dict[str, dict[str, torch.Tensor | np.ndarray]]:
        """File name -> array name -> array of `state` (tensors for .pt files, numpy arrays for .npz)."""

    def state(self, arrays: dict[str, dict[str, Any]], config: dict[str, Any]) -> dict[str, Any]:
        """The agent's state_dict from checked arrays (as `arrays` gives them) and its configuration."""

    def config(self, state: dict[str, Any]) -> dict[str, Any]:
        """The configuration of `state`, as plain values (meta.yaml's agent_config)."""

    def episodes_in_memory(self, state: dict[str, Any]) -> int:
        """Episodes of experience in `state` (meta.yaml's episodes_in_memory, for a reader)."""

    def check_config(self, config: Any) -> None:
        """agent_config as read: SchemaError with the field inside it ("" for the whole)."""

    def check(self, file: str, arrays: dict[str, Any]) -> None:
        """What only the kind knows about one file's arrays, whose names, dtypes and shapes are checked."""

    def check_snapshot(self, field: str, values: list) -> None:
        """An episode record's snapshot (value_snapshot_params), a list: SchemaError naming `field`."""
