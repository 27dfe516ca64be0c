"""What changes during a run of the simulated microscope: the apex (tip changes) and where the tip truly is (drift).

The real experiment is not stationary (paper, Discussion): the apex can change between two episodes, so
that the molecule's preferred path is another one, and the piezos drift, so that the tip is not quite
where it was sent. Both are modelled here as data and pure draws; `tip.TipBatch` applies them run by run.

- **A tip change** (`TipChanges`): before each episode after the first, with probability `probability`,
  the run's tip is replaced by a *neighbour*: the same reference trajectory and transforms, turned by an
  angle drawn uniformly within ±`max_turn_degrees` (30°) more, and its strength multiplied by a factor drawn
  uniformly from `strength_factor` (0.85-1.15). A neighbour the action lattice cannot lift
  (`solvability.is_solvable`) is drawn again, up to `population.MAX_DRAWS` times; if none can be lifted the
  apex keeps its shape (the change is recorded as refused). Changes compound: a run's tip wanders.
- **Drift** (`Drift`): during an episode the true tip position moves away from the commanded one at
  `angstrom_per_step` Å per step, in the plane of the layer, along a heading of the episode. Every action
  climbs one z step (0.1 Å), so after k steps, at the commanded height z = 0.1 k Å, the tip is truly
  `angstrom_per_step * k` Å further along the heading: the offset is a function of the commanded height,
  which the batched simulator and the simulated microscope both know. The heading of the first episode
  is drawn uniformly; between two episodes it turns by an angle drawn from a normal distribution of
  standard deviation `wander_degrees` (30°). Each episode starts from the bonding point again (the
  operator re-bonds at the origin), so the offset starts at zero. The drift is lateral only: the task ends
  at a commanded height (the lattice), and a vertical drift of the same size (at most 140 V Å) would move
  the success height by that little. Piezo creep after a move and thermal drift are both of this kind.

The agent is told neither. Every run draws from its own stream (`run_stream`), of the campaign's seed and
the run's number only, so that what happens to a run's tip never depends on the shard count, the variant or
the other runs. numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.simulated.solvability import is_solvable
from drivers.simulated.tip import SimulatedTip
from drivers.task import Z_STEP_ANGSTROM

NONSTATIONARY_STREAM = 0xC4A6
"""Tells the streams of tip changes and drift apart from every other stream drawn from the same seed."""

MAX_NEIGHBOUR_DRAWS = 200
"""Draws of a neighbour before the apex is left as it is (as population.MAX_DRAWS)."""

MAX_DRIFT_ANGSTROM_PER_STEP = 0.1
"""As much drift per step as the tip is moved up: beyond it the tip is lost in a few steps."""


@dataclass(frozen=True)
class TipChanges:
    """The apex changes before an episode with `probability`: the tip is replaced by a neighbour of it."""

    probability: float
    max_turn_degrees: float = 30.0
    strength_factor: tuple[float, float] = (0.85, 1.15)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.probability) and 0.0 <= self.probability <= 1.0):
            raise ValueError(f"the probability of a tip change must lie from 0 to 1, got {self.probability}")

    def neighbour(self, tip: SimulatedTip, rng: np.random.Generator) -> tuple[SimulatedTip, int]:
        """A neighbour of `tip` the lattice can lift, and how many drawn before it were refused.

        If none of MAX_NEIGHBOUR_DRAWS can be lifted, `tip` itself (refused MAX_NEIGHBOUR_DRAWS times)."""
        low, high = self.strength_factor
        for refused in range(MAX_NEIGHBOUR_DRAWS):
            turn, factor = rng.random(2)  # two numbers per draw, always
            candidate = SimulatedTip(
                tip.trajectory,
                strength=tip.strength * (low + (high - low) * factor),
                turn_degrees=tip.turn_degrees + self.max_turn_degrees * (2.0 * turn - 1.0),
                mirror=tip.mirror,
                bend_degrees=tip.bend_degrees,
                steepness=tip.steepness,
            )
            if is_solvable(candidate.bond_holds):
                return candidate, refused
        return tip, MAX_NEIGHBOUR_DRAWS


@dataclass(frozen=True)
class Drift:
    """The true tip moves away from the commanded one at `angstrom_per_step` per step, along the episode's heading."""

    angstrom_per_step: float
    wander_degrees: float = 30.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.angstrom_per_step) and 0.0 <= self.angstrom_per_step <= MAX_DRIFT_ANGSTROM_PER_STEP):
            raise ValueError(f"the drift must lie from 0 to {MAX_DRIFT_ANGSTROM_PER_STEP:g} Å per step, "
                             f"got {self.angstrom_per_step}")

    def offset(self, positions_angstrom: np.ndarray, heading_radians: np.ndarray) -> np.ndarray:
        """How far the true tip is from each commanded position (m, 3), Å, for the runs' headings (m,)."""
        steps = np.maximum(positions_angstrom[:, 2], 0.0) / Z_STEP_ANGSTROM
        reach = self.angstrom_per_step * steps
        return np.stack([reach * np.cos(heading_radians), reach * np.sin(heading_radians), np.zeros_like(reach)], axis=1)

    def first_heading(self, rng: np.random.Generator) -> float:
        return float(2.0 * math.pi * rng.random())

    def next_heading(self, heading: float, rng: np.random.Generator) -> float:
        return float((heading + math.radians(self.wander_degrees) * rng.standard_normal()) % (2.0 * math.pi))


@dataclass(frozen=True)
class Nonstationarity:
    """What changes during each run: tip changes, drift, either or neither; and the seed of the runs' streams."""

    changes: TipChanges | None = None
    drift: Drift | None = None
    seed: int = 0

    @classmethod
    def of(cls, tip_changes: float, drift: float, seed: int) -> "Nonstationarity | None":
        """The model of `--tip-changes P` and `--drift V` (0: not at all), None if neither changes anything.

        Raises ValueError naming the option whose value is out of bounds."""
        try:
            changes = TipChanges(tip_changes) if tip_changes != 0 else None
        except ValueError:
            raise ValueError(f"--tip-changes must be a probability from 0 to 1, got {tip_changes}") from None
        try:
            moving = Drift(drift) if drift != 0 else None
        except ValueError as exc:
            raise ValueError(f"--drift: {exc}") from None
        return None if changes is None and moving is None else cls(changes, moving, seed=seed)

    def describe(self) -> str:
        """E.g. 'the apex changes before an episode with probability 0.02; drift 0.003 Å per step'."""
        words = []
        if self.changes is not None and self.changes.probability:
            words.append(f"the apex changes before an episode with probability {self.changes.probability:g}")
        if self.drift is not None and self.drift.angstrom_per_step:
            words.append(f"drift {self.drift.angstrom_per_step:g} Å per step")
        return "; ".join(words)

    @property
    def active(self) -> bool:
        """Does anything change at all? (A probability or a drift of 0 changes nothing.)"""
        return bool((self.changes and self.changes.probability > 0) or (self.drift and self.drift.angstrom_per_step > 0))

    def record(self) -> dict[str, Any]:
        """The model as a results file or a profile records it."""
        return {
            "tip_changes": None if self.changes is None else {
                "probability": self.changes.probability, "max_turn_degrees": self.changes.max_turn_degrees,
                "strength_factor": list(self.changes.strength_factor)},
            "drift": None if self.drift is None else {
                "angstrom_per_step": self.drift.angstrom_per_step, "wander_degrees": self.drift.wander_degrees},
        }

    def run_stream(self, run: int) -> np.random.Generator:
        """The stream of one run's changes and drift: of the seed and the run's number only."""
        return np.random.default_rng(np.random.SeedSequence([self.seed % 2**63, run, NONSTATIONARY_STREAM]))


class RunHistory:
    """One run's tip as it changes and drifts, episode by episode, and the record of its changes."""

    def __init__(self, tip: SimulatedTip, model: Nonstationarity, run: int):
        self.tip = tip
        self.model = model
        self.rng = model.run_stream(run)
        self.episode = 0
        self.heading = 0.0
        self.changes: list[dict[str, Any]] = []
        """Each change of the apex: the episode before which it happened, the new tip's turn and strength."""

    def start_episode(self) -> bool:
        """The next episode begins: the apex may change (not before the first), the drift's heading moves.

        Returns True if the tip changed."""
        self.episode += 1
        changed = False
        changes, drift = self.model.changes, self.model.drift
        if changes is not None and self.episode > 1 and changes.probability > 0:
            if self.rng.random() < changes.probability:
                neighbour, refused = changes.neighbour(self.tip, self.rng)
                changed = neighbour is not self.tip
                self.changes.append({"episode": self.episode, "turn_degrees": round(neighbour.turn_degrees, 6),
                                     "strength": round(neighbour.strength, 6), "redraws": refused,
                                     "changed": changed})
                self.tip = neighbour
        if drift is not None:
            self.heading = drift.first_heading(self.rng) if self.episode == 1 else drift.next_heading(self.heading, self.rng)
        return changed
