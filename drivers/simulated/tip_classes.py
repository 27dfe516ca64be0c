"""The classes of simulated tips: turned, mirrored, bent, steep, shallow, weak, strong (and plain), defined once.

A tip's class says which of its factors (its transforms and its strength, `tip.py`) departs from the
built-in tip's, and by how much at least. One table (`CLASSES`) says, for each class, its factor, how the
departure is measured and the threshold; it is used both ways:

- **membership** (`classes_of`), for tabling a population's results: a tip belongs to every class whose
  factor departs by the threshold or more, so the classes overlap (a tip turned 200° and weak is in two),
  and a tip in none is **plain**. Thresholds: turned if its turn, wrapped into ±180°, is 15° or more from
  0; mirrored if mirrored; bent if |bend| >= 30°; steep if steepness >= 1.15; shallow if <= 0.85; weak if
  strength <= 0.9; strong if >= 1.1.
- **families** (`family`, `draw_family`), for benchmarks by class: the tips that depart in the class's
  factor alone, by the threshold up to the edge of the population's documented range
  (`population.TipRanges()`), every other factor the built-in tip's. So: turned 15-345°; mirrored, no
  turn; bent 30-120° either way; steepness 1.15-1.3 (steep) or 0.7-0.85 (shallow); strength 0.8-0.9
  (weak) or 1.1-1.2 (strong); plain is the built-in tip itself. A family is one or two `TipRanges` (bent
  has one per sign: a range is one interval); run r of a family draws from range r mod their number
  (bent: even runs bend anticlockwise, odd runs clockwise) with `population.draw_tip`, so the run's
  stream, the solvability search and the redraws are the population's. A family's tips are in its class
  and in no other.

Classes are of a tip's recorded factors, not of its corridor's shape: the built-in path lies in one
vertical plane (x = y), so the built-in tip mirrored has exactly the corridor of the built-in tip turned
by 90°, yet it is "mirrored" and not "turned". numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from drivers.simulated.population import DrawnTip, TipRanges, draw_tip
from drivers.simulated.tip import SimulatedTip

PLAIN = "plain"
"""The class of a tip that departs in no factor by its class's threshold (and the family of the built-in tip)."""

IDENTITY = {"turn_degrees": 0.0, "mirror": False, "bend_degrees": 0.0, "steepness": 1.0, "strength": 1.0}
"""The built-in tip's factors: no transform, strength 1."""

TOLERANCE = 1e-9
"""A departure this close below its threshold still counts: a family's edge, computed in floats, is in its class."""


@dataclass(frozen=True)
class TipClass:
    """One class of tips: which factor departs, how its departure is measured, and from how far it counts."""

    name: str
    factor: str
    """The tip's field (IDENTITY's keys)."""
    measure: str
    """How the departure from IDENTITY is measured: "wrapped" (an angle's distance from 0 on the circle,
    0-180°), "flag" (1 if set), "magnitude" (|value - identity|, either way), "above" (value - identity)
    or "below" (identity - value)."""
    threshold: float
    """The departure from which a tip is in the class (inclusive)."""

    def departure(self, factors: Mapping[str, Any]) -> float:
        """How far the tip's factor departs from the built-in tip's, as this class measures it."""
        value, identity = factors[self.factor], IDENTITY[self.factor]
        if self.measure == "flag":
            return 1.0 if value else 0.0
        value = float(value)
        if self.measure == "wrapped":
            turned = value % 360.0
            return min(turned, 360.0 - turned)
        if self.measure == "magnitude":
            return abs(value - identity)
        return value - identity if self.measure == "above" else identity - value

    def contains(self, factors: Mapping[str, Any]) -> bool:
        """Does the tip (its factors, as `factors_of` gives them) belong to this class?"""
        return self.departure(factors) >= self.threshold - TOLERANCE

    def bands(self, population: TipRanges = TipRanges()) -> tuple[tuple[float, float], ...]:
        """The ranges of the factor that make up this class's family: from the threshold to the population's edge."""
        identity = IDENTITY[self.factor]
        if self.measure == "flag":
            return ((1.0, 1.0),)
        low, high = getattr(population, self.factor)
        if self.measure == "wrapped":
            return ((identity + self.threshold, identity + 360.0 - self.threshold),)
        up = (identity + self.threshold, high)
        down = (low, identity - self.threshold)
        return {"above": (up,), "below": (down,), "magnitude": (up, down)}[self.measure]


CLASSES = (
    TipClass("turned", "turn_degrees", "wrapped", 15.0),
    TipClass("mirrored", "mirror", "flag", 1.0),
    TipClass("bent", "bend_degrees", "magnitude", 30.0),
    TipClass("steep", "steepness", "above", 0.15),
    TipClass("shallow", "steepness", "below", 0.15),
    TipClass("weak", "strength", "below", 0.1),
    TipClass("strong", "strength", "above", 0.1),
)
"""The table of classes: the one source of both membership and families."""

CLASS_NAMES = tuple(c.name for c in CLASSES) + (PLAIN,)
"""Every class, in the order tables show them; plain last."""

_BY_NAME = {c.name: c for c in CLASSES}


def factors_of(tip: SimulatedTip | Mapping[str, Any]) -> dict[str, Any]:
    """A tip's factors (IDENTITY's keys): of a SimulatedTip, or of a record (a population's `tips[]` entry, or
    a results file's settings, whose strength is `tip_strength`); a factor a record lacks is the built-in's."""
    if isinstance(tip, SimulatedTip):
        return {**tip.transforms, "strength": tip.strength}
    record = dict(tip)
    if "strength" not in record and "tip_strength" in record:
        record["strength"] = record["tip_strength"]
    return {name: record.get(name, identity) for name, identity in IDENTITY.items()}


def classes_of(tip: SimulatedTip | Mapping[str, Any]) -> tuple[str, ...]:
    """Every class the tip belongs to, in CLASSES order; (PLAIN,) if none."""
    factors = factors_of(tip)
    return tuple(c.name for c in CLASSES if c.contains(factors)) or (PLAIN,)


def family(name: str, population: TipRanges = TipRanges()) -> tuple[TipRanges, ...]:
    """The ranges of a class's family: its factor over the class's band(s), every other factor the built-in's."""
    fixed = {"turn_degrees": (0.0, 0.0), "mirror_probability": 0.0, "bend_degrees": (0.0, 0.0),
             "steepness": (1.0, 1.0), "strength": (1.0, 1.0)}
    if name == PLAIN:
        return (TipRanges(**fixed),)
    if name not in _BY_NAME:
        raise ValueError(f"no tip class {name!r}; the classes are {', '.join(CLASS_NAMES)}")
    tip_class = _BY_NAME[name]
    if tip_class.measure == "flag":
        return (TipRanges(**{**fixed, "mirror_probability": 1.0}),)
    return tuple(TipRanges(**{**fixed, tip_class.factor: band}) for band in tip_class.bands(population))


def draw_family(name: str, seed: int, run: int, trajectory: np.ndarray | None = None) -> DrawnTip:
    """Run `run`'s tip of the class's family: drawn with `population.draw_tip` (the run's stream, redrawn
    while unsolvable) from the family's range number `run mod len(family)`."""
    ranges = family(name)
    return draw_tip(ranges[run % len(ranges)], seed, run, trajectory)


def describe_thresholds() -> dict[str, str]:
    """Each class's membership rule in words, for tables' notes and the README (plain last)."""
    words = {"wrapped": "|{f}| wrapped into ±180 >= {t:g}", "flag": "{f} is true", "magnitude": "|{f}| >= {t:g}",
             "above": "{f} >= {v:g}", "below": "{f} <= {v:g}"}
    out = {}
    for c in CLASSES:
        identity = IDENTITY[c.factor]
        value = identity + c.threshold if c.measure == "above" else identity - c.threshold
        out[c.name] = words[c.measure].format(f=c.factor, t=c.threshold, v=round(value, 12))
    out[PLAIN] = "in none of the above"
    return out
