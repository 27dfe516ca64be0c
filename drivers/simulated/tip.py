"""A simulated tip: what makes one tip's lift differ from another's, and the tips of a batch of runs.

A tip is described by data (`SimulatedTip`): the reference trajectory its corridor follows (a recorded one,
or the built-in one) and its strength, which widens or narrows the corridor. The description builds its
corridor, once, here and nowhere else. `TipBatch` gives every run of a batch its tip and answers, for
every run at once, whether the tip-molecule bond holds where its tip is. The batched simulator asks it for
all its runs, the simulated microscope (`SimulatedJunction`, the virtual lab) for its one (runs = 1).

Today a batch's runs share one tip and a tip never changes. Tips that differ (a population, one per run)
are a TipBatch of different tips; tips that change between episodes, or drift, a TipBatch that is told
when an episode starts and how far each tip has gone: both fit behind `bond_holds`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from drivers.simulated.corridor import Corridor, builtin_trajectory, load_trajectory


@dataclass(frozen=True, eq=False)
class SimulatedTip:
    """The description of a simulated tip: its reference trajectory and strength, and the corridor they make.

    Frozen and picklable (the corridor travels with it, built), so that it can be handed to another
    process with a shard of runs; two descriptions are equal when their trajectory and strength are.
    """

    trajectory: np.ndarray | None = field(default=None, repr=False)
    """The recorded reference trajectory, (N, 3) in Å from the bonding origin; None: the built-in one."""
    strength: float = 1.0
    """Multiplies both hose radii of the corridor: a strong tip above 1, a weak one below."""
    corridor: Corridor = field(init=False, repr=False)
    """The rupture criterion of this tip, built from the two above when the description is made."""

    def __post_init__(self) -> None:
        if self.trajectory is not None:
            # A copy of its own, read-only: the corridor is built from it and must go on describing it.
            points = np.array(self.trajectory, dtype=float)
            points.flags.writeable = False
            object.__setattr__(self, "trajectory", points)
        points = builtin_trajectory() if self.trajectory is None else self.trajectory
        object.__setattr__(self, "corridor", Corridor(points, self.strength))

    def __setstate__(self, state: dict) -> None:
        """Unpickled with its corridor as it was built (not built again), the trajectory read-only again."""
        self.__dict__.update(state)
        if self.trajectory is not None:
            self.trajectory.flags.writeable = False

    @classmethod
    def load(cls, trajectory: str | Path | None = None, strength: float = 1.0) -> "SimulatedTip":
        """The tip of a recorded trajectory file (`corridor.load_trajectory` checks it), or of the built-in one."""
        return cls(None if trajectory is None else load_trajectory(trajectory), strength)

    @property
    def builtin(self) -> bool:
        """Does the corridor follow the built-in reference trajectory?"""
        return self.trajectory is None

    def describe(self) -> str:
        """The tip in words, e.g. 'built-in corridor, tip strength 1'."""
        where = "built-in corridor" if self.builtin else "corridor of the given trajectory"
        return f"{where}, tip strength {self.strength:g}"

    def bond_holds(self, positions_angstrom: np.ndarray) -> np.ndarray:
        """For tip positions (..., 3) in Å: True where this tip's bond to the molecule holds."""
        return self.corridor.bond_holds(positions_angstrom)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SimulatedTip):
            return NotImplemented
        if self.strength != other.strength or self.builtin != other.builtin:
            return False
        return self.builtin or bool(np.array_equal(self.trajectory, other.trajectory))

    def __hash__(self) -> int:
        return hash((self.strength, None if self.trajectory is None else self.trajectory.tobytes()))

    def __repr__(self) -> str:
        return f"SimulatedTip({self.describe()})"


class TipBatch:
    """The tips of a batch of runs, row for row (rows as in the agent's batch): does each run's bond hold?"""

    def __init__(self, tips: Sequence[SimulatedTip]):
        self.tips = tuple(tips)
        # The distinct tips, and each row's among them: the rows of one tip are asked in one vectorised call.
        self._distinct: list[SimulatedTip] = []
        number: dict[int, int] = {}
        for tip in self.tips:
            if id(tip) not in number:
                number[id(tip)] = len(self._distinct)
                self._distinct.append(tip)
        self._which = np.array([number[id(tip)] for tip in self.tips], dtype=np.int64)

    @classmethod
    def of(cls, tip: SimulatedTip, runs: int) -> "TipBatch":
        """`runs` runs that all lift with the same tip."""
        return cls([tip] * runs)

    def __len__(self) -> int:
        return len(self.tips)

    def bond_holds(self, positions_angstrom: np.ndarray, rows: np.ndarray | Sequence[int] | None = None) -> np.ndarray:
        """Where each run's tip is (Å, (len(rows), 3)), for the runs `rows` (default: all): does its bond hold?

        A run's answer depends on its own tip and position only, never on the other runs asked with it.
        """
        positions = np.asarray(positions_angstrom, dtype=float).reshape(-1, 3)
        which = self._which if rows is None else self._which[np.asarray(rows, dtype=np.int64)]
        if len(positions) != len(which):
            raise ValueError(f"{len(positions)} positions for {len(which)} runs")
        if len(self._distinct) == 1:
            return self._distinct[0].bond_holds(positions)
        holds = np.empty(len(positions), dtype=bool)
        for number, tip in enumerate(self._distinct):
            mine = which == number
            if mine.any():
                holds[mine] = tip.bond_holds(positions[mine])
        return holds

    def select(self, rows: np.ndarray | Sequence[int]) -> "TipBatch":
        """The tips of the runs `rows` only, in that order."""
        return TipBatch([self.tips[int(row)] for row in np.asarray(rows, dtype=np.int64)])
