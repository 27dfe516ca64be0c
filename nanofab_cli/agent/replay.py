"""Experience memory with prioritized replay, one row per run (stable-baselines3-style batched buffers).

Transitions are kept as lattice indices, packed into one float tensor (runs, capacity, 9):
s (3), a, r, s' (3), terminal. Indices are small integers, exact in float32.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from nanofab_cli.agent import lattice


class Columns(NamedTuple):
    """Where each part of a packed transition lies along its last dimension."""

    s: slice
    a: int
    r: int
    s2: slice
    terminal: int


COLUMNS = Columns(s=slice(0, 3), a=3, r=4, s2=slice(5, 8), terminal=8)
"""The packed layout, for the readers of saved transitions (q_profile.py) as for the replay itself."""
_S, _A, _R, _S2, _TERMINAL = COLUMNS
_WIDTH = 9


class Batch(NamedTuple):
    """Training samples, (runs, batch, ...): positions in Å, actions, rewards, successors, terminal flags."""

    s: torch.Tensor
    a: torch.Tensor
    r: torch.Tensor
    s2: torch.Tensor
    terminal: torch.Tensor


PACKED_TO_ANGSTROM = torch.tensor(
    [*lattice.STEP_ANGSTROM, 1.0, 1.0, *lattice.STEP_ANGSTROM, 1.0], dtype=torch.float32
)
"""Multiplying a packed transition by this turns its lattice indices into Å and leaves a, r, terminal."""


def network_units(input_scale_per_angstrom: float) -> torch.Tensor:
    """Multiplying a packed transition in Å by this gives the positions the network sees (see AgentConfig)."""
    scale = torch.ones(_WIDTH)
    scale[_S] = scale[_S2] = input_scale_per_angstrom
    return scale


def contains(sorted_keys: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
    """True where a run-tagged key (any shape) is among the sorted run-tagged keys (1-D) of all runs."""
    if sorted_keys.numel() == 0:
        return torch.zeros(query.shape, dtype=torch.bool)
    i = torch.searchsorted(sorted_keys, query).clamp_(max=sorted_keys.numel() - 1)
    return sorted_keys[i] == query


KEY_FLAGS = 262139
"""A prime near 2**18: `KeySet`'s flags take 256 KB, which stays in a core's L2 cache."""


class KeySet:
    """A set of run-tagged lattice keys (all runs' at once) that answers membership for many queries.

    A flag per residue of the keys modulo a prime rules out almost every query with one lookup; only
    the few whose flag is set are searched for among the sorted keys. The answers are exact, as
    `contains` gives them, at a fraction of a search per query (Dyna asks ~10^5 at a time)."""

    def __init__(self, sorted_keys: torch.Tensor):
        self.keys = sorted_keys
        self.flags = torch.zeros(KEY_FLAGS, dtype=torch.bool)
        self.flags[sorted_keys % KEY_FLAGS] = True

    def __len__(self) -> int:
        return self.keys.numel()

    def contains(self, query: torch.Tensor) -> torch.Tensor:
        """True where a run-tagged key (any shape) is in the set."""
        answer = self.flags[query % KEY_FLAGS]
        candidates = answer.nonzero(as_tuple=True)
        answer[candidates] = contains(self.keys, query[candidates])
        return answer


class KnownPositions(NamedTuple):
    """What the environment model knows, as lattice keys (see `lattice.key`)."""

    visited: torch.Tensor
    """Unique non-terminal visited states that are not known ruptures, all runs one after another."""
    visited_offset: torch.Tensor
    """(runs,) where each run's visited states start in `visited`."""
    visited_count: torch.Tensor
    """(runs,) how many visited states each run has."""
    ruptures: KeySet
    """All runs' known rupture positions, as run-tagged keys."""
    successes: KeySet
    """All runs' known success positions, as run-tagged keys."""


class Experience:
    """All real transitions of each run, with their replay priorities.

    The first `inherited` transitions of a run came with the pretrained memory it started from, made
    with another tip. They are replayed and their states start model samples like any others, but the
    environment model's known rupture and success positions are this tip's own: a position where the
    bond of another tip broke says little about this one, and taken as certain it would fence off the
    path this tip needs (see the README's P-agent figures).
    """

    def __init__(self, runs: int, capacity: int = 256):
        self.data = torch.zeros(runs, capacity, _WIDTH)
        self.priority = torch.zeros(runs, capacity)
        self.size = torch.zeros(runs, dtype=torch.long)
        self.max_priority = torch.ones(runs)
        self.inherited = torch.zeros(runs, dtype=torch.long)

    @property
    def runs(self) -> int:
        return self.data.shape[0]

    def state_dict(self) -> dict[str, torch.Tensor]:
        n = int(self.size.max()) if self.runs else 0
        return {
            "data": self.data[:, :n].clone(),
            "priority": self.priority[:, :n].clone(),
            "size": self.size.clone(),
            "max_priority": self.max_priority.clone(),
            "inherited": self.inherited.clone(),
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> "Experience":
        runs, n, _ = state["data"].shape
        out = cls(runs, max(256, n))
        out.data[:, :n] = state["data"]
        out.priority[:, :n] = state["priority"]
        out.size = state["size"].clone()
        out.max_priority = state["max_priority"].clone()
        if "inherited" in state:  # profiles written before it existed inherited nothing
            out.inherited = state["inherited"].clone().long()
        return out

    def mark_inherited(self) -> None:
        """Everything recorded so far came from another tip (a pretrained memory handed to a new tip)."""
        self.inherited = self.size.clone()

    def select(self, rows: torch.Tensor) -> None:
        """Keep only the given runs (rows), in that order."""
        self.data, self.priority = self.data[rows], self.priority[rows]
        self.size, self.max_priority = self.size[rows], self.max_priority[rows]
        self.inherited = self.inherited[rows]

    def add(self, s, a, r, s2, terminal, mask: torch.Tensor) -> None:
        """Append one transition (lattice indices) to each run where mask is True, at the highest priority."""
        rows = mask.nonzero().squeeze(1)
        if rows.numel() == 0:
            return
        if int(self.size[rows].max()) >= self.data.shape[1]:
            self._grow()
        packed = pack(s, a, r, s2, terminal)
        at = self.size[rows]
        self.data[rows, at] = packed[rows]
        self.priority[rows, at] = self.max_priority[rows]
        self.size[rows] += 1

    def _grow(self) -> None:
        runs, capacity, width = self.data.shape
        data = torch.zeros(runs, 2 * capacity, width)
        priority = torch.zeros(runs, 2 * capacity)
        data[:, :capacity], priority[:, :capacity] = self.data, self.priority
        self.data, self.priority = data, priority

    def sample(self, n: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """n transitions per run drawn with probability proportional to priority: indices, packed rows in Å."""
        return self.sampler(n, generator).draw()

    def sampler(
        self, n: int, generator: torch.Generator, to_network: torch.Tensor | None = None
    ) -> "PrioritizedSampler":
        """A sampler of n transitions per run for a training session: rows in Å, times `to_network` if given.

        The experience must not grow while it is used (no new transitions arrive during training);
        the priorities may change, and every draw sees them as they are."""
        return PrioritizedSampler(self, n, generator, to_network)

    def update_priorities(self, index: torch.Tensor, td_error: torch.Tensor, exponent: float, epsilon: float) -> None:
        priority = td_error.abs().add_(epsilon)
        if exponent != 1.0:
            priority.pow_(exponent)
        self.priority.scatter_(1, index, priority)
        torch.maximum(self.max_priority, priority.max(dim=1).values, out=self.max_priority)

    def known_positions(self) -> KnownPositions:
        """The sets of positions the environment model is built on, for every run at once."""
        used = int(self.size.max())
        data = self.data[:, :used]
        index = torch.arange(used).unsqueeze(0)
        valid = index < self.size.unsqueeze(1)
        row = torch.arange(self.runs).unsqueeze(1).expand(-1, used)
        s, s2 = data[..., _S].long(), data[..., _S2].long()
        terminal = (data[..., _TERMINAL] > 0) & valid & (index >= self.inherited.unsqueeze(1))
        reward = data[..., _R]
        ruptures = torch.unique(lattice.key(s2, row)[terminal & (reward < 0)])
        successes = torch.unique(lattice.key(s2, row)[terminal & (reward > 0)])
        visited = torch.unique(lattice.key(s, row)[valid])
        visited = visited[~torch.isin(visited, ruptures)]
        visited_row, _ = lattice.split_key(visited)
        count = torch.bincount(visited_row, minlength=self.runs)
        offset = torch.cumsum(count, dim=0) - count
        return KnownPositions(
            visited=lattice.strip_row(visited),
            visited_offset=offset,
            visited_count=count,
            ruptures=KeySet(ruptures),
            successes=KeySet(successes),
        )


class PrioritizedSampler:
    """`Experience.sample`, with what stays fixed while the network trains prepared once."""

    def __init__(
        self, experience: Experience, n: int, generator: torch.Generator, to_network: torch.Tensor | None = None
    ):
        used = int(experience.size.max())
        self.n, self.generator = n, generator
        self.priority = experience.priority[:, :used]
        self.rows = experience.data[:, :used].mul(PACKED_TO_ANGSTROM)
        if to_network is not None:
            self.rows.mul_(to_network)
        self.last = (experience.size - 1).clamp(min=0).unsqueeze(1)

    def draw(self) -> tuple[torch.Tensor, torch.Tensor]:
        """n transitions per run drawn with probability proportional to priority: indices, packed rows."""
        cumulative = self.priority.cumsum(dim=1)
        u = torch.rand(self.priority.shape[0], self.n, generator=self.generator).mul_(cumulative[:, -1:])
        index = torch.minimum(torch.searchsorted(cumulative, u, right=True), self.last)
        return index, self.rows.gather(1, index.unsqueeze(-1).expand(-1, -1, _WIDTH))


_COLUMN_WIDTHS = (3, 1, 1, 3, 1)


def columns(packed: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Packed transitions (..., 9) as views s (..., 3), a (..., 1) as int64, r (..., 1), s' (..., 3)
    and terminal (..., 1) as bool: what one training step reads, in one split."""
    s, a, r, s2, terminal = packed.split(_COLUMN_WIDTHS, dim=-1)
    return s, a.long(), r, s2, terminal > 0


def pack(s, a, r, s2, terminal) -> torch.Tensor:
    """Transitions (lattice indices) as one float tensor (..., 9)."""
    packed = torch.empty(*a.shape, _WIDTH)
    packed[..., _S] = s
    packed[..., _A] = a
    packed[..., _R] = r
    packed[..., _S2] = s2
    packed[..., _TERMINAL] = terminal
    return packed
