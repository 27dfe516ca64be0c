"""The safety envelope: the one write path to the piezo offsets, for simulated and real sources alike.

Invariants, enforced here and nowhere else:
- no voltage outside a channel's limits is ever written: the request is refused before anything is sent;
- no single write changes a channel by more than its maximum step; a longer move is ramped, at no
  more than the channel's maximum slew rate;
- `return_to_zero` ramps every channel back to 0 V (the origin) under the same rules, no stop signal
  (drivers/signals.py) can cut it short, and the envelope does so on every exit when used as a context manager. When the source no longer answers, it says
  which channel was left at which voltage.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Callable, Mapping

from drivers.errors import DriverError, LimitError
from drivers.protocols import Position, VoltageSource
from drivers.signals import deferred

log = logging.getLogger(__name__)

_EPS = 1e-12


@dataclass(frozen=True)
class ChannelLimits:
    """What one offset channel may do."""

    min_volts: float
    max_volts: float
    max_step_volts: float
    max_slew_volts_per_s: float
    settle_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.min_volts <= 0.0 <= self.max_volts:
            raise ValueError("the limits must include 0 V, the origin")
        if not self.max_step_volts > 0:
            raise ValueError("max_step_volts must be positive")
        if not self.max_slew_volts_per_s > 0:
            raise ValueError("max_slew_volts_per_s must be positive")
        if self.settle_s < 0:
            raise ValueError("settle_s must not be negative")

    def allows(self, volts: float) -> bool:
        return math.isfinite(volts) and self.min_volts - _EPS <= volts <= self.max_volts + _EPS


class LeftBehindError(DriverError):
    """Returning to zero failed; `left` maps each channel that may not be at 0 V to its last known voltage."""

    def __init__(self, left: Mapping[str, float], cause: BaseException):
        self.left = dict(left)
        where = ", ".join(f"{ch} at {v:+.6g} V" for ch, v in self.left.items())
        super().__init__(f"could not return the offsets to zero ({cause}); left behind: {where}. "
                         "Set these outputs to 0 V by hand before touching the tip.")


class OffsetEnvelope:
    """Writes offset voltages to a source, only inside the limits, only in small enough steps."""

    def __init__(
        self,
        source: VoltageSource,
        limits: Mapping[str, ChannelLimits],
        sleep: Callable[[float], None] = time.sleep,
    ):
        missing = [ch for ch in source.channels if ch not in limits]
        if missing:
            raise ValueError(f"no limits configured for channel(s) {', '.join(missing)}")
        self.source = source
        self.limits = dict(limits)
        self._sleep = sleep
        self._volts: dict[str, float] = {}
        self._unsure: set[str] = set()  # channels whose last write failed: the instrument may have taken it
        for channel in source.channels:
            volts = float(source.read_voltage(channel))
            if not self.limits[channel].allows(volts):
                raise LimitError(
                    f"channel {channel} is at {volts:+.6g} V, outside its limits "
                    f"[{self.limits[channel].min_volts:g}, {self.limits[channel].max_volts:g}] V; "
                    "set it inside them by hand before connecting"
                )
            self._volts[channel] = volts

    @property
    def volts(self) -> dict[str, float]:
        """The setpoints last written (or read at connect), per channel."""
        return dict(self._volts)

    def check(self, targets: Mapping[str, float]) -> None:
        """Raise LimitError if any target is outside its channel's limits (nothing is written)."""
        for channel, volts in targets.items():
            if channel not in self._volts:
                raise LimitError(f"no such offset channel {channel!r}")
            limit = self.limits[channel]
            if not limit.allows(volts):
                raise LimitError(
                    f"refused: channel {channel} to {volts:+.6g} V is outside its limits "
                    f"[{limit.min_volts:g}, {limit.max_volts:g}] V; nothing was written"
                )

    def ramp_plan(self, targets: Mapping[str, float]) -> tuple[list[dict[str, float]], float]:
        """The writes of a move (each within every channel's max step) and the wait between them."""
        start = self._volts
        delta = {ch: targets[ch] - start[ch] for ch in targets}
        n = max([math.ceil(abs(d) / self.limits[ch].max_step_volts - 1e-9) for ch, d in delta.items()] + [0])
        if n == 0:
            return [], 0.0
        interval = max(abs(d) / n / self.limits[ch].max_slew_volts_per_s for ch, d in delta.items())
        plan = []
        for i in range(1, n + 1):
            step = {ch: (targets[ch] if i == n else start[ch] + d * i / n) for ch, d in delta.items() if d != 0.0}
            plan.append(step)
        return plan, interval

    def set(self, targets: Mapping[str, float]) -> None:
        """Move the given channels to their targets, ramped; refused whole if any target is out of limits."""
        targets = {ch: float(v) for ch, v in targets.items()}
        self.check(targets)
        plan, interval = self.ramp_plan(targets)
        for i, step in enumerate(plan):
            if i:
                self._sleep(interval)
            for channel, volts in step.items():
                self._write(channel, volts)
        if plan:
            settle = max(self.limits[ch].settle_s for ch in plan[0])
            if settle:
                self._sleep(settle)

    def _write(self, channel: str, volts: float) -> None:
        limit = self.limits[channel]
        # The last line of defence: whatever the plan, this write stays inside the envelope.
        if not limit.allows(volts) or abs(volts - self._volts[channel]) > limit.max_step_volts + 1e-9:
            raise LimitError(f"internal: refused a write of {volts:+.6g} V to channel {channel}")
        try:
            self.source.write_voltage(channel, volts)
        except BaseException:
            self._unsure.add(channel)
            raise
        self._volts[channel] = volts
        self._unsure.discard(channel)

    def _reread_unsure(self) -> None:
        """After a failed write, take the setpoint the instrument reports, if it answers with one inside the limits."""
        for channel in sorted(self._unsure):
            try:
                volts = float(self.source.read_voltage(channel))
            except Exception as exc:
                log.warning("channel %s: setpoint unknown after a failed write (%s); assuming %+.6g V",
                            channel, exc, self._volts[channel])
                continue
            if self.limits[channel].allows(volts) and abs(volts - self._volts[channel]) <= self.limits[channel].max_step_volts + 1e-9:
                self._volts[channel] = volts
                self._unsure.discard(channel)

    def return_to_zero(self) -> None:
        """Ramp every channel to 0 V. Raises LeftBehindError naming the channels when the source fails.

        No stop signal interrupts it: they are held back until the channels are at zero (or reported).
        """
        with deferred():
            self._return_to_zero()

    def _return_to_zero(self) -> None:
        if self._unsure:
            self._reread_unsure()
        try:
            self._zero(list(self._volts))
            return
        except LimitError:
            raise
        except Exception as exc:  # an instrument is lost
            cause = exc
        # One lost instrument must not keep the others' channels up: ramp each remaining channel alone.
        left = {}
        for channel in [ch for ch, v in self._volts.items() if v != 0.0 or ch in self._unsure]:
            try:
                self._zero([channel])
            except LimitError:
                raise
            except Exception as exc:
                log.warning("channel %s: could not return to zero (%s)", channel, exc)
                left[channel] = self._volts[channel]
        if left:
            raise LeftBehindError(left, cause) from cause

    def _zero(self, channels: list[str]) -> None:
        # A channel still unsure may be one step from what is believed: write the belief, then ramp.
        for channel in sorted(self._unsure & set(channels)):
            self._write(channel, self._volts[channel])
        self.set({channel: 0.0 for channel in channels})

    def __enter__(self) -> "OffsetEnvelope":
        return self

    def __exit__(self, *exc_info) -> None:
        self.return_to_zero()


@dataclass(frozen=True)
class Axis:
    """One piezo axis: the source channel that carries its offset, and its calibration."""

    channel: str
    angstrom_per_volt: float


class PiezoPositioner:
    """A Positioner on an OffsetEnvelope: Å to volts by each axis's calibration."""

    def __init__(self, envelope: OffsetEnvelope, axes: Mapping[str, Axis]):
        if set(axes) != {"x", "y", "z"}:
            raise ValueError("the positioner needs exactly the axes x, y and z")
        self.envelope = envelope
        self.axes = dict(axes)

    def _targets(self, position: Position) -> dict[str, float]:
        return {
            axis.channel: value / axis.angstrom_per_volt
            for axis, value in zip((self.axes["x"], self.axes["y"], self.axes["z"]), position)
        }

    def move_to(self, position_angstrom: Position) -> None:
        self.envelope.set(self._targets(position_angstrom))

    def position(self) -> Position:
        volts = self.envelope.volts
        x, y, z = (volts[self.axes[a].channel] * self.axes[a].angstrom_per_volt for a in ("x", "y", "z"))
        return (x, y, z)

    def return_to_origin(self) -> None:
        self.envelope.return_to_zero()

    def read_back(self) -> Position:
        """Where the instrument says the offsets are (its setpoints read back), in Å."""
        source = self.envelope.source
        x, y, z = (float(source.read_voltage(self.axes[a].channel)) * self.axes[a].angstrom_per_volt
                   for a in ("x", "y", "z"))
        return (x, y, z)

    def max_step_angstrom(self) -> float:
        """The largest tip displacement one write may make, over all axes."""
        return min(
            self.envelope.limits[a.channel].max_step_volts * abs(a.angstrom_per_volt) for a in self.axes.values()
        )
