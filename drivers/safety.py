"""The safety envelope: the one write path to the tip's offsets, for simulated and real sources alike.

The envelope is generic in its unit: a source of setpoints (drivers/protocols.py) takes them in one unit,
volts for a voltage source summed into the piezo amplifier, metres or Å for a controller that positions
the tip itself, and every limit, step, slew and message here is in that unit. Below, "level" is a
channel's setpoint in its source's unit and 0 is the origin.

Invariants, enforced here and nowhere else:
- no level outside a channel's limits is ever written: the request is refused before anything is sent;
- no single write changes a channel by more than its maximum step; a longer move is ramped;
- no channel changes faster than its maximum slew rate, within a move or across moves, whatever the
  caller does between them: before each write the envelope waits until the change divided by the time
  since that channel's last write is within the rate (one check, in `_write`);
- `return_to_zero` ramps every channel back to 0 (the origin) under the same rules, no stop signal
  (drivers/signals.py) can cut it short, and the envelope does so on every exit when used as a context
  manager. When an instrument stops answering (or garbles its answers), its channels are still ramped
  to 0 by writes alone, as such an instrument usually still obeys them; then the error says which
  channels could not be confirmed at zero, and where they were last confirmed.
- limits apply only to a source of their unit: an envelope refuses, at construction, limits in volts for
  a source in metres.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping

from drivers.errors import DriverError, LimitError
from drivers.protocols import Position, SetpointSource
from drivers.signals import deferred

log = logging.getLogger(__name__)

LEVEL_TOLERANCE_PER_STEP = 1e-10
"""How far past a limit a level may lie and still count as inside it, as a fraction of the channel's max step:
room for the rounding of a ramp's arithmetic, and no more (1e-12 V for 0.01 V steps). A fraction of the step,
not a number of volts, so that it means the same in every unit."""
STEP_TOLERANCE = 1e-7
"""How much larger than its max step a write may be, as a fraction of the step: the ramp plan's rounding
(1e-9 V for 0.01 V steps, 1e-18 m for 0.1 Å steps)."""

RESOLUTION_PER_STEP = 1e-3
"""A channel's resolution, as a fraction of its max step: how far the level an instrument is sent may
differ from the level the envelope checked (a command template's rounding, drivers/scpi_generic.py).
At 1/1000 a step can grow by at most 0.2 % through rounding."""


@dataclass(frozen=True)
class ChannelLimits:
    """What one offset channel may do, in its source's `unit` (V, m, Å; the slew in unit/s)."""

    minimum: float
    maximum: float
    max_step: float
    max_slew_per_s: float
    settle_s: float = 0.0
    unit: str = "V"

    def __post_init__(self) -> None:
        if not self.minimum <= 0.0 <= self.maximum:
            raise ValueError(f"the limits must include 0 {self.unit}, the origin")
        if not self.max_step > 0:
            raise ValueError("max_step must be positive")
        if not self.max_slew_per_s > 0:
            raise ValueError("max_slew_per_s must be positive")
        if self.settle_s < 0:
            raise ValueError("settle_s must not be negative")

    def allows(self, level: float) -> bool:
        """Is `level` inside the limits (within `LEVEL_TOLERANCE_PER_STEP` of a step)?"""
        tolerance = self.max_step * LEVEL_TOLERANCE_PER_STEP
        return math.isfinite(level) and self.minimum - tolerance <= level <= self.maximum + tolerance

    def within_step(self, change: float) -> bool:
        """Is `change` no larger than one write may make (within `STEP_TOLERANCE` of the step)?"""
        return abs(change) <= self.max_step + self.max_step * STEP_TOLERANCE

    @property
    def largest_level(self) -> float:
        """The largest |level| the limits allow: what an instrument's range must cover."""
        return max(abs(self.minimum), abs(self.maximum))

    @property
    def resolution(self) -> float:
        """How closely a level sent must match the level checked: `RESOLUTION_PER_STEP` of the max step."""
        return self.max_step * RESOLUTION_PER_STEP

    def describe(self, level: float) -> str:
        """A level as the envelope's messages write it, e.g. `+0.3 V`."""
        return f"{level:+.6g} {self.unit}"

    def describe_range(self) -> str:
        """The limits as the envelope's messages write them, e.g. `[-0.5, 4] V`."""
        return f"[{self.minimum:g}, {self.maximum:g}] {self.unit}"


class LeftBehindError(DriverError):
    """Returning to zero failed: some channels may not be at 0.

    `left` maps each of them to the last level sent to it without error; `confirmed` to the last level
    its instrument confirmed; `sent_to_zero` holds those whose whole ramp to 0 was sent by writes
    alone (unconfirmed: the instrument did not answer, but it may well have obeyed). `unit` is the
    levels' unit (their source's).
    """

    def __init__(self, left: Mapping[str, float], cause: BaseException,
                 confirmed: Mapping[str, float] | None = None, sent_to_zero: Iterable[str] = (), unit: str = "V"):
        self.left = dict(left)
        self.confirmed = dict(left if confirmed is None else confirmed)
        self.sent_to_zero = set(sent_to_zero)
        self.cause = cause
        self.unit = unit
        where = []
        for channel, level in self.left.items():
            notes = []
            if channel in self.sent_to_zero:
                notes.append("sent by writes alone, not confirmed")
            elif confirmed is not None:
                notes.append("writes alone failed too")
            last = self.confirmed.get(channel, level)
            if last != level:
                notes.append(f"last confirmed {last:+.6g} {unit}")
            where.append(f"{channel} at {level:+.6g} {unit}" + (f" ({'; '.join(notes)})" if notes else ""))
        if self.sent_to_zero:
            what = f"Check that these outputs read 0 {unit}, or set them to 0 {unit} by hand, before touching the tip."
        else:
            what = f"Set these outputs to 0 {unit} by hand before touching the tip."
        super().__init__(f"could not return the offsets to zero ({cause}); left behind: {', '.join(where)}. {what}")


class OffsetEnvelope:
    """Writes offset setpoints to a source, only inside the limits, only in small and slow enough steps.

    Every level is in the source's unit (`source.unit`), and so is every channel's limits.
    `sleep` and `clock` (seconds, monotonic) are injectable for tests: the pacing waits with `sleep`
    until `clock` says a write may leave.
    """

    def __init__(
        self,
        source: SetpointSource,
        limits: Mapping[str, ChannelLimits],
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.monotonic,
    ):
        missing = [ch for ch in source.channels if ch not in limits]
        if missing:
            raise ValueError(f"no limits configured for channel(s) {', '.join(missing)}")
        self.unit = source.unit
        foreign = [ch for ch in source.channels if limits[ch].unit != self.unit]
        if foreign:
            raise ValueError(f"the limits of channel(s) {', '.join(foreign)} are in {limits[foreign[0]].unit}, "
                             f"but the source takes {self.unit}")
        self.source = source
        self.limits = dict(limits)
        self._sleep = sleep
        self._clock = clock
        self._levels: dict[str, float] = {}
        self._written_at: dict[str, float] = {}  # clock time after each channel's last write returned
        self._unsure: dict[str, float] = {}  # channel -> level of its last write, which failed: it may have been taken
        self._unconfirmed: dict[str, float] = {}  # channel -> last confirmed level, once ramped to zero by writes alone
        self._lost_cause: BaseException | None = None
        self._sent_to_zero: set[str] = set()
        for channel in source.channels:
            level = float(source.read_setpoint(channel))
            limit = self.limits[channel]
            if not limit.allows(level):
                raise LimitError(
                    f"channel {channel} is at {limit.describe(level)}, outside its limits {limit.describe_range()}; "
                    "set it inside them by hand before connecting"
                )
            self._levels[channel] = level
            # When the level found was last changed is unknown: count it as written just now.
            self._written_at[channel] = clock()

    @property
    def setpoints(self) -> dict[str, float]:
        """The setpoints last written (or read at connect), per channel, in the source's unit."""
        return dict(self._levels)

    def check(self, targets: Mapping[str, float]) -> None:
        """Raise LimitError if any target is outside its channel's limits (nothing is written)."""
        for channel, level in targets.items():
            if channel not in self._levels:
                raise LimitError(f"no such offset channel {channel!r}")
            limit = self.limits[channel]
            if not limit.allows(level):
                raise LimitError(
                    f"refused: channel {channel} to {limit.describe(level)} is outside its limits "
                    f"{limit.describe_range()}; nothing was written"
                )
            if channel in self._unconfirmed:
                raise LimitError(
                    f"refused: channel {channel} was sent to 0 {self.unit} by writes alone and its instrument has not "
                    "confirmed where it is; nothing was written"
                )

    def ramp_plan(self, targets: Mapping[str, float]) -> list[dict[str, float]]:
        """The writes of a move, each within every channel's max step (the pacing is `_write`'s)."""
        start = self._levels
        delta = {ch: targets[ch] - start[ch] for ch in targets}
        n = max([math.ceil(abs(d) / self.limits[ch].max_step - 1e-9) for ch, d in delta.items()] + [0])
        return [
            {ch: (targets[ch] if i == n else start[ch] + d * i / n) for ch, d in delta.items() if d != 0.0}
            for i in range(1, n + 1)
        ]

    def set(self, targets: Mapping[str, float]) -> None:
        """Move the given channels to their targets, ramped; refused whole if any target is out of limits."""
        targets = {ch: float(v) for ch, v in targets.items()}
        self.check(targets)
        plan = self.ramp_plan(targets)
        for step in plan:
            for channel, level in step.items():
                self._write(channel, level)
        if plan:
            settle = max(self.limits[ch].settle_s for ch in plan[0])
            if settle:
                self._sleep(settle)

    def _write(self, channel: str, level: float, confirm: bool = True) -> None:
        limit = self.limits[channel]
        # The last line of defence: whatever the plan, this write stays inside the envelope.
        if not limit.allows(level) or not limit.within_step(level - self._levels[channel]):
            raise LimitError(f"internal: refused a write of {level:+.6g} to channel {channel}")
        self._pace(channel, level)
        try:
            if confirm:
                self.source.write_setpoint(channel, level)
            else:
                self.source.write_setpoint(channel, level, confirm=False)
        except LimitError:  # the driver refused it before sending anything
            raise
        except BaseException:
            self._written_at[channel] = self._clock()
            self._unsure[channel] = level
            raise
        self._written_at[channel] = self._clock()
        self._levels[channel] = level
        self._unsure.pop(channel, None)

    def _pace(self, channel: str, level: float) -> None:
        """Wait until `level` is no faster than the channel's slew from each level it may be at now."""
        may_be_at = [self._levels[channel]] + ([self._unsure[channel]] if channel in self._unsure else [])
        change = max(abs(level - at) for at in may_be_at)
        # From the end of the last write, which the instrument took at some moment before it returned.
        wait = self._written_at[channel] + change / self.limits[channel].max_slew_per_s - self._clock()
        if wait > 0:
            self._sleep(wait)

    def _reread_doubtful(self) -> None:
        """Take the setpoint the instrument reports for each channel it has not confirmed, where it answers.

        After a failed write the reply must be within a step of the belief; after a return by writes
        alone, anywhere inside the limits (the instrument's word is then all there is).
        """
        for channel in sorted(set(self._unsure) | set(self._unconfirmed)):
            try:
                level = float(self.source.read_setpoint(channel))
            except Exception as exc:
                log.warning("channel %s: setpoint unknown (%s); assuming %s", channel, exc,
                            self.limits[channel].describe(self._levels[channel]))
                continue
            limit = self.limits[channel]
            if not limit.allows(level):
                continue
            if channel in self._unconfirmed or limit.within_step(level - self._levels[channel]):
                self._levels[channel] = level
                self._unsure.pop(channel, None)
                self._unconfirmed.pop(channel, None)
                self._sent_to_zero.discard(channel)

    def return_to_zero(self) -> None:
        """Ramp every channel to 0. Raises LeftBehindError naming the channels not confirmed at zero.

        No stop signal interrupts it: they are held back until the channels are at zero (or reported).
        """
        with deferred():
            self._return_to_zero()

    def _return_to_zero(self) -> None:
        if self._unsure or self._unconfirmed:
            self._reread_doubtful()
        channels = [ch for ch in self._levels if ch not in self._unconfirmed]
        cause = None
        try:
            self._zero(channels)
        except LimitError:
            raise
        except Exception as exc:  # an instrument is lost
            cause = exc
        if cause is not None:
            # One lost instrument must not keep the others' channels up: ramp each remaining channel alone.
            left = {}
            for channel in [ch for ch in channels if self._levels[ch] != 0.0 or ch in self._unsure]:
                try:
                    self._zero([channel])
                except LimitError:
                    raise
                except Exception as exc:
                    log.warning("channel %s: could not return to zero (%s)", channel, exc)
                    left[channel] = self._levels[channel]
            if left:
                # A silent or garbling instrument usually still obeys: send it the ramp, unconfirmed.
                self._sent_to_zero |= self._zero_by_writes_alone(list(left))
                self._unconfirmed.update(left)
                self._lost_cause = cause
        if self._unconfirmed:
            lost = self._lost_cause
            raise LeftBehindError({ch: self._levels[ch] for ch in self._unconfirmed}, lost,
                                  confirmed=self._unconfirmed, sent_to_zero=self._sent_to_zero,
                                  unit=self.unit) from lost

    def _zero(self, channels: list[str]) -> None:
        # A channel still unsure may be one step from what is believed: write the belief, then ramp.
        for channel in sorted(set(self._unsure) & set(channels)):
            self._write(channel, self._levels[channel])
        self.set({channel: 0.0 for channel in channels})

    def _zero_by_writes_alone(self, channels: list[str]) -> set[str]:
        """Ramp `channels` to 0 in the usual steps and pacing, with no query at all; those fully sent.

        Without the error query nothing waits for the instrument to take each write: one that is busy
        rather than hung could run writes it buffered closer together than they were sent.
        """
        failed: set[str] = set()

        def send(channel: str, level: float) -> None:
            if channel in failed:
                return
            try:
                self._write(channel, level, confirm=False)
            except LimitError:
                raise
            except Exception as exc:
                log.warning("channel %s: could not return to zero by writes alone either (%s)", channel, exc)
                failed.add(channel)

        for channel in sorted(set(self._unsure) & set(channels)):
            send(channel, self._levels[channel])
        for step in self.ramp_plan({channel: 0.0 for channel in channels if channel not in failed}):
            for channel, level in step.items():
                send(channel, level)
        return set(channels) - failed

    def __enter__(self) -> "OffsetEnvelope":
        return self

    def __exit__(self, *exc_info) -> None:
        self.return_to_zero()


@dataclass(frozen=True)
class Axis:
    """One tip axis: the source channel that carries its offset, and its calibration.

    `angstrom_per_unit` is how far the tip moves per unit of the source's setpoint: a piezo's calibration
    in Å/V for a voltage source, 1e10 for a controller that takes metres, 1 for one that takes Å (negative
    where the offset moves the tip the other way).
    """

    channel: str
    angstrom_per_unit: float


class PiezoPositioner:
    """A Positioner on an OffsetEnvelope: Å to the source's unit by each axis's calibration."""

    def __init__(self, envelope: OffsetEnvelope, axes: Mapping[str, Axis]):
        if set(axes) != {"x", "y", "z"}:
            raise ValueError("the positioner needs exactly the axes x, y and z")
        self.envelope = envelope
        self.axes = dict(axes)

    def _targets(self, position: Position) -> dict[str, float]:
        return {
            axis.channel: value / axis.angstrom_per_unit
            for axis, value in zip((self.axes["x"], self.axes["y"], self.axes["z"]), position)
        }

    def move_to(self, position_angstrom: Position) -> None:
        self.envelope.set(self._targets(position_angstrom))

    def position(self) -> Position:
        levels = self.envelope.setpoints
        x, y, z = (levels[self.axes[a].channel] * self.axes[a].angstrom_per_unit for a in ("x", "y", "z"))
        return (x, y, z)

    def return_to_origin(self) -> None:
        self.envelope.return_to_zero()

    def read_back(self) -> Position:
        """Where the instrument says the offsets are (its setpoints read back), in Å."""
        source = self.envelope.source
        x, y, z = (float(source.read_setpoint(self.axes[a].channel)) * self.axes[a].angstrom_per_unit
                   for a in ("x", "y", "z"))
        return (x, y, z)

    def max_step_angstrom(self) -> float:
        """The largest tip displacement one write may make, over all axes."""
        return min(
            self.envelope.limits[a.channel].max_step * abs(a.angstrom_per_unit) for a in self.axes.values()
        )
