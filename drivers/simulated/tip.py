"""A simulated tip: what makes one tip's lift differ from another's, and the tips of a batch of runs.

A tip is described by data (`SimulatedTip`): the reference trajectory its corridor follows (a recorded one,
or the built-in one), the transforms that make its preferred path its own (turn, mirror, bend, steepness:
`transforms.py`, applied in that module's order), and its strength, which widens or narrows the corridor. The description builds its
corridor, once, here and nowhere else. `TipBatch` gives every run of a batch its tip and answers, for
every run at once, whether the tip-molecule bond holds where its tip is. The batched simulator asks it for
all its runs, the simulated microscope (`SimulatedJunction`, the virtual lab) for its one (runs = 1).

A batch's runs share one tip, or each has its own (a population, `population.py`: a TipBatch of
different tips). A batch may also change and drift (`nonstationary.py`): it is told when each run's episode
starts (`start_episode`), and each run's tip may then be replaced by a neighbour, and its true position
drift from the commanded one; both stay behind `bond_holds`, so that whoever asks knows neither.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from drivers.simulated.corridor import Corridor, builtin_trajectory, load_trajectory
from drivers.simulated.transforms import transform_trajectory

if TYPE_CHECKING:
    from drivers.simulated.nonstationary import Nonstationarity, RunHistory

TRANSFORMS = ("turn_degrees", "mirror", "bend_degrees", "steepness")
"""The transform fields of a tip, as they are recorded (results, profiles)."""


@dataclass(frozen=True, eq=False)
class SimulatedTip:
    """The description of a simulated tip: its reference trajectory, transforms and strength, and the corridor they make.

    Frozen and picklable (the corridor travels with it, built), so that it can be handed to another
    process with a shard of runs; two descriptions are equal when their trajectory, transforms and
    strength are. The corridor is built around the reference trajectory transformed (`transforms.py`).
    """

    trajectory: np.ndarray | None = field(default=None, repr=False)
    """The recorded reference trajectory, (N, 3) in Å from the bonding origin; None: the built-in one."""
    strength: float = 1.0
    """Multiplies both hose radii of the corridor: a strong tip above 1, a weak one below."""
    turn_degrees: float = 0.0
    """The reference trajectory turned about the z axis by this much (anticlockwise seen from above)."""
    mirror: bool = False
    """The reference trajectory reflected in the plane x = 0 (x becomes -x)."""
    bend_degrees: float = 0.0
    """The heading turns with height by this much in all between z = 3 Å and z = 14 Å."""
    steepness: float = 1.0
    """Lateral distances from the z axis scaled by this (above 1 the path leans more)."""
    corridor: Corridor = field(init=False, repr=False)
    """The rupture criterion of this tip, built from the two above when the description is made."""

    def __post_init__(self) -> None:
        for name in ("strength", "turn_degrees", "bend_degrees", "steepness"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not self.steepness > 0:
            raise ValueError(f"steepness must be positive, got {self.steepness}")
        object.__setattr__(self, "mirror", bool(self.mirror))
        if self.trajectory is not None:
            # A copy of its own, read-only: the corridor is built from it and must go on describing it.
            points = np.array(self.trajectory, dtype=float)
            points.flags.writeable = False
            object.__setattr__(self, "trajectory", points)
        points = builtin_trajectory() if self.trajectory is None else self.trajectory
        points = transform_trajectory(points, self.turn_degrees, self.mirror, self.bend_degrees, self.steepness)
        object.__setattr__(self, "corridor", Corridor(points, self.strength))

    def __setstate__(self, state: dict) -> None:
        """Unpickled with its corridor as it was built (not built again), the trajectory read-only again."""
        self.__dict__.update(state)
        if self.trajectory is not None:
            self.trajectory.flags.writeable = False

    @classmethod
    def load(cls, trajectory: str | Path | None = None, strength: float = 1.0, **transforms: float | bool) -> "SimulatedTip":
        """The tip of a recorded trajectory file (`corridor.load_trajectory` checks it), or of the built-in one.

        `transforms` are any of the TRANSFORMS fields."""
        return cls(None if trajectory is None else load_trajectory(trajectory), strength, **transforms)

    @property
    def transforms(self) -> dict[str, float | bool]:
        """The tip's transform values, by field name (TRANSFORMS)."""
        return {name: getattr(self, name) for name in TRANSFORMS}

    @property
    def transformed(self) -> bool:
        """Is any transform other than its identity?"""
        return self.transforms != {"turn_degrees": 0.0, "mirror": False, "bend_degrees": 0.0, "steepness": 1.0}

    @property
    def builtin(self) -> bool:
        """Does the corridor follow the built-in reference trajectory?"""
        return self.trajectory is None

    def describe(self) -> str:
        """The tip in words, e.g. 'built-in corridor, tip strength 1' or '..., turned 90°, mirrored, tip strength 1'."""
        where = "built-in corridor" if self.builtin else "corridor of the given trajectory"
        how = [f"steepness {self.steepness:g}"] if self.steepness != 1.0 else []
        how += [f"bent {self.bend_degrees:g}°"] if self.bend_degrees else []
        how += ["mirrored"] if self.mirror else []
        how += [f"turned {self.turn_degrees:g}°"] if self.turn_degrees else []
        return ", ".join([where, *how, f"tip strength {self.strength:g}"])

    def bond_holds(self, positions_angstrom: np.ndarray) -> np.ndarray:
        """For tip positions (..., 3) in Å: True where this tip's bond to the molecule holds."""
        return self.corridor.bond_holds(positions_angstrom)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SimulatedTip):
            return NotImplemented
        if self.strength != other.strength or self.builtin != other.builtin or self.transforms != other.transforms:
            return False
        return self.builtin or bool(np.array_equal(self.trajectory, other.trajectory))

    def __hash__(self) -> int:
        return hash((self.strength, tuple(self.transforms.values()), None if self.trajectory is None else self.trajectory.tobytes()))

    def __repr__(self) -> str:
        return f"SimulatedTip({self.describe()})"


class TipBatch:
    """The tips of a batch of runs, row for row (rows as in the agent's batch): does each run's bond hold?

    Without histories the tips never change. With a history per run (`changing`), `start_episode` lets each
    run's apex change and its drift heading move, and `bond_holds` asks at the true positions."""

    def __init__(self, tips: Sequence[SimulatedTip], histories: Sequence[RunHistory] | None = None):
        self.tips = tuple(tips)
        self.histories = None if histories is None else list(histories)
        if self.histories is not None and len(self.histories) != len(self.tips):
            raise ValueError(f"{len(self.histories)} histories for {len(self.tips)} tips")
        self._group()

    def _group(self) -> None:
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

    @classmethod
    def changing(cls, tips: Sequence[SimulatedTip], runs: Sequence[int], model: Nonstationarity) -> "TipBatch":
        """The tips of the runs numbered `runs` (their streams' numbers), changing and drifting as `model` says.

        A model that changes nothing gives a batch without histories: exactly the stationary one."""
        from drivers.simulated.nonstationary import RunHistory

        tips = tuple(tips)
        if len(tips) != len(runs):
            raise ValueError(f"{len(tips)} tips for {len(runs)} runs")
        if not model.active:
            return cls(tips)
        return cls(tips, [RunHistory(tip, model, int(run)) for tip, run in zip(tips, runs)])

    def __len__(self) -> int:
        return len(self.tips)

    def start_episode(self, rows: np.ndarray | Sequence[int] | None = None) -> None:
        """An episode begins for the runs `rows` (default: all): their apex may change, their drift heading moves."""
        if self.histories is None:
            return
        rows = range(len(self.tips)) if rows is None else np.asarray(rows, dtype=np.int64).tolist()
        changed = False
        for row in rows:
            changed |= self.histories[row].start_episode()
        if changed:
            self.tips = tuple(history.tip for history in self.histories)
            self._group()

    def bond_holds(self, positions_angstrom: np.ndarray, rows: np.ndarray | Sequence[int] | None = None) -> np.ndarray:
        """Where each run's tip is sent (Å, (len(rows), 3)), for the runs `rows` (default: all): does its bond hold?

        A run's answer depends on its own tip and position (and its own drift) only, never on the other runs
        asked with it.
        """
        positions = np.asarray(positions_angstrom, dtype=float).reshape(-1, 3)
        rows = np.arange(len(self.tips)) if rows is None else np.asarray(rows, dtype=np.int64)
        which = self._which[rows]
        if len(positions) != len(which):
            raise ValueError(f"{len(positions)} positions for {len(which)} runs")
        if self.histories is not None and len(rows):
            drift = self.histories[0].model.drift
            if drift is not None and drift.angstrom_per_step > 0:
                headings = np.array([self.histories[row].heading for row in rows.tolist()])
                positions = positions + drift.offset(positions, headings)
        if len(self._distinct) == 1:
            return self._distinct[0].bond_holds(positions)
        holds = np.empty(len(positions), dtype=bool)
        for number, tip in enumerate(self._distinct):
            mine = which == number
            if mine.any():
                holds[mine] = tip.bond_holds(positions[mine])
        return holds

    def select(self, rows: np.ndarray | Sequence[int]) -> "TipBatch":
        """The tips of the runs `rows` only, in that order (with their histories)."""
        rows = np.asarray(rows, dtype=np.int64).tolist()
        histories = None if self.histories is None else [self.histories[row] for row in rows]
        return TipBatch([self.tips[row] for row in rows], histories)
