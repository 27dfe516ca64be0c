"""A population of simulated tips: each run's own tip, drawn from ranges with the run's own random stream.

The ranges (`TipRanges`) say what a tip of the population may be; the defaults are the documented ones
(issue 12): every turn (0-360°), mirrored half the time, bent within ±120°, steepness 0.7-1.3, strength
0.8-1.2. A file of ranges (`load_ranges`, YAML) may narrow or move any of them:

    turn_degrees: [0, 360]      # each a [low, high] pair, drawn uniformly
    mirror_probability: 0.5     # the chance that a tip is mirrored
    bend_degrees: [-120, 120]
    steepness: [0.7, 1.3]
    strength: [0.8, 1.2]

A run's tip (`draw_tip`) is drawn from a random stream of the campaign's seed and the run's number alone,
so it never depends on the shard count, the variant or the other runs. A drawn tip that the action lattice
cannot lift (`solvability.is_solvable`) is refused and the next draw of the same stream taken; how many
were refused is kept with the tip. numpy and PyYAML only.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from drivers import yamlfile
from drivers.files import read_regular_file, refusal
from drivers.simulated.solvability import is_solvable
from drivers.simulated.tip import SimulatedTip

POPULATION_STREAM = 0x7E1A
"""Tells the population's streams apart from every other stream drawn from the same seed."""

MAX_DRAWS = 200
"""Draws of one run's tip before the ranges are declared (nearly) unsolvable."""

MAX_RANGES_BYTES = 64 * 2**10
"""A ranges file is a few lines of YAML."""

MAX_ANGLE_DEGREES = 720.0
"""Turns and bends beyond two full turns say nothing more."""
MAX_STEEPNESS = 10.0
"""At 10 the built-in path leans 150 Å sideways by 14 Å: far beyond what a lift can follow."""
MAX_STRENGTH = 100.0
"""As --tip-strength: at 100 the corridor is wider than the lattice's reach."""


class TipRangesError(ValueError):
    """A ranges file that cannot be used; the message names the file and the field."""


class UnsolvableRangesError(ValueError):
    """No solvable tip in MAX_DRAWS draws of one run."""


@dataclass(frozen=True)
class TipRanges:
    """What a tip of the population may be: a [low, high] range per transform and strength, drawn uniformly."""

    turn_degrees: tuple[float, float] = (0.0, 360.0)
    mirror_probability: float = 0.5
    bend_degrees: tuple[float, float] = (-120.0, 120.0)
    steepness: tuple[float, float] = (0.7, 1.3)
    strength: tuple[float, float] = (0.8, 1.2)

    def __post_init__(self) -> None:
        problem = _problem_of(asdict(self))
        if problem:
            raise TipRangesError(problem)

    def as_dict(self) -> dict[str, Any]:
        """The ranges as plain data (lists), as a results file records them."""
        return {key: list(value) if isinstance(value, tuple) else value for key, value in asdict(self).items()}


_BOUNDS = {  # field: (lowest, highest, positive)
    "turn_degrees": (-MAX_ANGLE_DEGREES, MAX_ANGLE_DEGREES, False),
    "bend_degrees": (-MAX_ANGLE_DEGREES, MAX_ANGLE_DEGREES, False),
    "steepness": (0.0, MAX_STEEPNESS, True),
    "strength": (0.0, MAX_STRENGTH, True),
}


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


def _problem_of(fields: dict[str, Any]) -> str | None:
    """'field: problem' for the first field of ranges that does not fit, None if they all do."""
    for key, value in fields.items():
        if key == "mirror_probability":
            if not (_is_number(value) and 0.0 <= value <= 1.0):
                return f"{key}: must be a number from 0 to 1, found {value!r}"
            continue
        low_bound, high_bound, positive = _BOUNDS[key]
        if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(_is_number(v) for v in value)):
            return f"{key}: must be a pair [low, high] of finite numbers, found {value!r}"
        low, high = value
        if low > high:
            return f"{key}: low {low:g} is above high {high:g}"
        if low < low_bound or high > high_bound or (positive and low <= 0):
            where = f"above 0 and at most {high_bound:g}" if positive else f"within ±{high_bound:g}"
            return f"{key}: must lie {where}, found [{low:g}, {high:g}]"
    return None


def load_ranges(path: str | Path) -> TipRanges:
    """The ranges of a YAML file: any of TipRanges' fields (the others keep their defaults), nothing else.

    Any problem is a TipRangesError naming the file and, where it is one field's, the field.
    """
    path = Path(path)
    try:
        data = read_regular_file(path, follow_links=True, max_bytes=MAX_RANGES_BYTES)
    except OSError as exc:
        raise TipRangesError(refusal(exc, path, "tip ranges file", "give a YAML file of tip ranges")) from None
    try:
        document = yamlfile.load(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise TipRangesError(f"{path}: not a text file (not UTF-8)") from None
    except yaml.YAMLError as exc:
        raise TipRangesError(f"{path}: not YAML ({' '.join(str(exc).split())[:120]})") from None
    if document is None:
        document = {}
    if not isinstance(document, dict):
        raise TipRangesError(f"{path}: must be a mapping of range fields, found {type(document).__name__}")
    known = TipRanges.__dataclass_fields__
    unknown = [str(key) for key in document if key not in known]
    if unknown:
        raise TipRangesError(f"{path}: {unknown[0][:60]}: unknown field; the fields are {', '.join(known)}")
    problem = _problem_of(document)
    if problem:
        raise TipRangesError(f"{path}: {problem}")
    return TipRanges(**{key: tuple(float(v) for v in value) if isinstance(value, list) else float(value)
                        for key, value in document.items()})


@dataclass(frozen=True)
class DrawnTip:
    """A run's tip of the population and how many draws before it were refused as unsolvable."""

    tip: SimulatedTip
    redraws: int

    def record(self) -> dict[str, Any]:
        """The tip's transform values, strength and redraws, as a results file records them."""
        return {**self.tip.transforms, "strength": self.tip.strength, "redraws": self.redraws}


def run_stream(seed: int, run: int) -> np.random.Generator:
    """The random stream of one run's tip: of the seed and the run's number only."""
    return np.random.default_rng(np.random.SeedSequence([seed % 2**63, run, POPULATION_STREAM]))


def draw_tip(ranges: TipRanges, seed: int, run: int, trajectory: np.ndarray | None = None) -> DrawnTip:
    """Run `run`'s tip: drawn from `ranges` with its own stream, drawn again while the lattice cannot lift it.

    `trajectory` is the reference trajectory the population transforms (None: the built-in one). Raises
    UnsolvableRangesError if MAX_DRAWS draws are all unsolvable.
    """
    rng = run_stream(seed, run)
    for refused in range(MAX_DRAWS):
        # Five numbers per draw, always, so that a draw's values never depend on how a range is set.
        turn, mirror, bend, steepness, strength = rng.random(5)
        tip = SimulatedTip(
            trajectory,
            strength=_within(ranges.strength, strength),
            turn_degrees=_within(ranges.turn_degrees, turn),
            mirror=bool(mirror < ranges.mirror_probability),
            bend_degrees=_within(ranges.bend_degrees, bend),
            steepness=_within(ranges.steepness, steepness),
        )
        if is_solvable(tip.bond_holds):
            return DrawnTip(tip, refused)
    raise UnsolvableRangesError(f"run {run}: no tip the lattice can lift in {MAX_DRAWS} draws from the tip ranges; "
                                f"widen them (a stronger or less bent tip)")


def _within(bounds: tuple[float, float], u: float) -> float:
    low, high = bounds
    return float(low + (high - low) * u)
