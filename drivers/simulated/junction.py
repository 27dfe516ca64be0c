"""The simulated junction: tunnelling current through a PTCDA molecule bonded to the tip.

It reports a current, never a verdict. While the bond holds, the current falls smoothly with z
(exponential decay from about 1 nA at the origin at 10 mV bias) with about 10 % multiplicative noise;
after a rupture it is 100 times lower. The molecule drops back into the layer on rupture, and the
bond re-forms when the tip is back at the origin. At every position the tip is moved through, the
tip's corridor (`drivers/simulated/tip.py`, the same as the batched simulator's) decides whether the
bond holds, and the task (`drivers/task.py`) whether the molecule is lifted out of the layer. The tip may
change before an episode (an episode starts when the tip leaves the origin) and drift during one, as the
batched simulator's (`nonstationary.py`); the junction says which changes happened (`tip_changes`), for
the record of a rehearsal, never to the agent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drivers import task
from drivers.protocols import Position
from drivers.simulated.nonstationary import Nonstationarity
from drivers.simulated.tip import SimulatedTip, TipBatch

BONDING_RADIUS_ANGSTROM = 0.05


@dataclass(frozen=True)
class JunctionModel:
    bias_volts: float = 0.010
    current_at_origin_amps: float = 1.0e-9
    decay_length_angstrom: float = 3.0
    noise_fraction: float = 0.10
    ruptured_factor: float = 0.01


class SimulatedJunction:
    """The molecule's state and the current it lets through, given where the tip is."""

    def __init__(self, tip: SimulatedTip = SimulatedTip(), seed: int = 0, model: JunctionModel = JunctionModel(),
                 nonstationarity: Nonstationarity | None = None):
        # One microscope is a batch of one run (run 0 of its seed's streams, if its tip changes or drifts).
        self.tips = TipBatch.of(tip, 1) if nonstationarity is None else TipBatch.changing([tip], [0], nonstationarity)
        self.model = model
        self.rng = np.random.default_rng(seed)
        self.bonded = True
        self.lifted = False
        self.position: Position = (0.0, 0.0, 0.0)
        self._at_origin = True
        self._changes_told = 0

    def tip_moved(self, position: Position) -> None:
        """Update the bond for a tip now at `position` (Å).

        The tip leaving the origin, where the bond is made, starts an episode: a changing tip may change then."""
        self.position = position
        if math.dist(position, (0.0, 0.0, 0.0)) <= BONDING_RADIUS_ANGSTROM:
            self.bonded, self.lifted = True, False
            self._at_origin = True
            return
        if self._at_origin:
            self._at_origin = False
            self.tips.start_episode()
        if self.bonded and not self.lifted:
            holds = bool(self.tips.bond_holds(np.asarray(position, dtype=float)[None])[0])
            outcome = task.step_outcome(holds, position[2])
            if outcome is task.StepOutcome.RUPTURE:
                self.bonded = False
            elif outcome is task.StepOutcome.SUCCESS:
                self.lifted = True  # out of the layer: the molecule hangs on the tip from now on

    def tip_changes(self) -> list[dict]:
        """The changes of the apex since the last call (`nonstationary.RunHistory.changes`), oldest first."""
        if self.tips.histories is None:
            return []
        changes = self.tips.histories[0].changes
        new, self._changes_told = changes[self._changes_told:], len(changes)
        return [dict(change) for change in new]

    def current(self) -> float:
        """One noisy current reading in A."""
        m = self.model
        z = max(self.position[2], 0.0)
        level = m.current_at_origin_amps * math.exp(-z / m.decay_length_angstrom)
        if not self.bonded:
            level *= m.ruptured_factor
        return float(level * math.exp(m.noise_fraction * self.rng.standard_normal()))


class SimulatedSource:
    """An in-memory three-channel voltage source (a SetpointSource in V) whose outputs move the simulated tip."""

    unit = "V"

    def __init__(self, junction: SimulatedJunction, angstrom_per_volt: dict[str, float], channels=("x", "y", "z")):
        self.channels = tuple(channels)
        self.junction = junction
        self.angstrom_per_volt = dict(angstrom_per_volt)
        self._volts = {ch: 0.0 for ch in self.channels}
        self.writes: list[tuple[str, float]] = []

    def write_setpoint(self, channel: str, volts: float, confirm: bool = True) -> None:
        """Set one output; `confirm` has no meaning here, an in-memory write always arrives."""
        self._volts[channel] = volts
        self.writes.append((channel, volts))
        self.junction.tip_moved(tuple(self._volts[ch] * self.angstrom_per_volt[ch] for ch in self.channels))

    def read_setpoint(self, channel: str) -> float:
        return self._volts[channel]

    def close(self) -> None:
        pass


class SimulatedReadout:
    """The JunctionReadout of the simulated microscope."""

    def __init__(self, junction: SimulatedJunction):
        self.junction = junction

    def read_current(self) -> float:
        return self.junction.current()

    def read_frequency_shift(self) -> float | None:
        return None
