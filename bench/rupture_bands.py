"""`python bench/rupture_bands.py RESULTS.json`: where a `simulate` run's episodes go, band by band.

For each variant of a results file it prints, over its runs: successes and median n; the episode at which
a run first got past the lower band (its first rupture beyond the band, or its success), median; how many
episodes it needed after that to succeed, median; how often it ruptured at the lower band again after it
had got past it; and its ruptures per run by where they lie, by the distance r from the bonding point (the
simulated corridor's regions, `drivers/simulated/corridor.py`: the plane below r = 3 Å, the lower band to
5 Å, the wide middle, the upper band from 13.5 to 15.5 Å, above it). Ruptures within BAND_MARGIN of a band's
end count to the band (a lattice position is up to 0.2 Å beyond the point where the bond broke).

Made to see where the corridor planner spends its episodes against the paper's `both` (README, *The corridor
planner*), on the built-in tip or a population alike; the distances are from the bonding point, whatever the
tip's heading.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
from typing import Any, Sequence

from drivers.simulated.corridor import (LOWER_BAND_END_ANGSTROM, PLANE_RADIUS_ANGSTROM, UPPER_BAND_END_ANGSTROM,
                                        UPPER_BAND_START_ANGSTROM)

BAND_MARGIN = 0.2
REGIONS = ("plane", "lower band", "middle", "upper band", "above")
BELOW_THE_MIDDLE = REGIONS[:2]


def region(r: float) -> str:
    """The corridor's region at distance r (Å) from the bonding point."""
    if r <= PLANE_RADIUS_ANGSTROM:
        return "plane"
    if r <= LOWER_BAND_END_ANGSTROM + BAND_MARGIN:
        return "lower band"
    if r <= UPPER_BAND_START_ANGSTROM - BAND_MARGIN:
        return "middle"
    if r <= UPPER_BAND_END_ANGSTROM + BAND_MARGIN:
        return "upper band"
    return "above"


def run_bands(run: dict[str, Any]) -> dict[str, Any]:
    """One run's record (a results file's run): where it ruptured, when it got past the lower band."""
    where = [region(math.dist(p, (0.0, 0.0, 0.0))) for p in run["ruptures"]]
    past = next((i for i, name in enumerate(where) if name not in BELOW_THE_MIDDLE), len(where))
    return {
        "n": run["n"],
        "past_lower_band": past + 1,
        "after_lower_band": None if run["n"] is None else run["n"] - past - 1,
        "lower_band_again": sum(1 for name in where[past:] if name in BELOW_THE_MIDDLE),
        "ruptures": {name: where.count(name) for name in REGIONS},
    }


def summary(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The runs of one variant, summed up (medians over the runs; 'after' over the successes)."""
    bands = [run_bands(run) for run in runs]
    ns = [b["n"] for b in bands if b["n"] is not None]
    after = [b["after_lower_band"] for b in bands if b["after_lower_band"] is not None]
    count = len(bands)
    return {
        "runs": count,
        "successes": len(ns),
        "median_n": statistics.median(ns) if ns else None,
        "median_past_lower_band": statistics.median(b["past_lower_band"] for b in bands) if bands else None,
        "median_after_lower_band": statistics.median(after) if after else None,
        "lower_band_again_per_run": sum(b["lower_band_again"] for b in bands) / count if count else None,
        "ruptures_per_run": {name: sum(b["ruptures"][name] for b in bands) / count if count else None
                             for name in REGIONS},
    }


def main(argv: Sequence[str]) -> int:
    if len(argv) != 1:
        print("usage: python bench/rupture_bands.py RESULTS.json", file=sys.stderr)
        return 2
    with open(argv[0], encoding="utf-8") as f:
        document = json.load(f)
    for variant in document["variants"]:
        s = summary(variant["runs"])
        per_run = ", ".join(f"{name} {value:.1f}" for name, value in s["ruptures_per_run"].items())
        print(f"{variant['variant']}: {s['successes']}/{s['runs']}, median n {s['median_n']}; past the lower band "
              f"at episode {s['median_past_lower_band']} (median), then {s['median_after_lower_band']} more to "
              f"succeed; ruptures at the lower band again after that {s['lower_band_again_per_run']:.1f} a run")
        print(f"  ruptures a run: {per_run}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
