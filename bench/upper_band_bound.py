"""How few ruptures at the upper band a search could need on the tip population, beside an agent's.

    .venv/bin/python bench/upper_band_bound.py [--tips 200 --seed 1] [--train-tips 800 --train-seed 7]
        [--polar-noise 5.1 --arc-noise 5.2] [RESULTS.json]

The simulated corridor lets a path through the upper band (r = 13.5 Å from the bonding point) only within the
tip's opening radius (1.75 Å times its strength) of the corridor's axis there, and the wide middle below it
says almost nothing of where that is: a held path there may lie 9 Å off the axis. What a run knows of the
opening before it probes the band is the direction in which its held paths pointed through the lower band
(between REFERENCE_LOW and REFERENCE_HIGH of height, as the corridor planner measures it); a bent tip's opening
then lies up to 57° of azimuth to either side of it (the bend turns the heading between z = 3 and 14 Å), and a
held path's own direction differs from the corridor's axis by a few degrees (`--polar-noise`, `--arc-noise`:
standard deviations in degrees, of polar angle and of azimuth as arc; the defaults are what the corridor
planner's successful paths showed on tuning tips, README, *fourteenth session*).

Each tip is a point on the band's sphere, its opening's offset from where the held paths pointed (Å, along the
polar angle and along the azimuth's arc), with its opening's radius. A probe at q ruptures unless the opening
lies within the tip's radius of q; a rupture says only that. So the best order of probes, for searchers that
know the population's spread of openings exactly (the spread, not the tip), is one fixed sequence, tried until
one passes: here the greedy one (each probe where it lets the most of the remaining openings through), made on
`--train-tips` tips of `--train-seed` and counted on the `--tips` tips of `--seed` (seed 1, 200 tips: the
benchmark's population of `tip_conditions.py`). Beside it, the corridor planner's own rule in the same picture
(`planner_rule`: the most probable position not yet excluded, under its prior), so that
what its rule costs and what the rest of the agent costs can be told apart. With RESULTS.json (a `simulate
--tips population` results file of the same seed and runs) each variant's own ruptures at the upper band
(`rupture_bands.py`) are printed beside it. A bound for searches that see what the corridor planner sees, not
for every agent: one that learnt the bend below the band from something this one ignores would beat it; and
an agent pays at the plane and the lower band besides. numpy only, and the simulator.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rupture_bands import run_bands  # noqa: E402

from drivers.simulated.corridor import UPPER_BAND_START_ANGSTROM, Corridor, first_point_at_radius  # noqa: E402
from drivers.simulated.population import TipRanges, draw_tip  # noqa: E402
from nanofab_cli.agent.planner_config import FLAT_SHOULDER, SLOWER_TURN_PREFERENCE, PlannerConfig  # noqa: E402

REFERENCE_LOW, REFERENCE_HIGH = 2.5, 5.0
"""The heights (Å) between which the direction of the held paths through the lower band is taken."""
REFERENCE_POINTS = 6
GRID_STEP = 0.2
"""The probe positions' spacing on the band's sphere (Å)."""
MAX_PROBES = 200
CROSSING_LAYERS = 42
"""The layers from radial_from (5 Å) to where a path at a polar angle of 45° crosses the band (r = 13.5 Å)."""
PLANNER_ARC_SPREAD = 0.61
"""The planner's prior spread of the azimuth (radians) where the band is crossed under a Gaussian prior of the turn
rate (flat_turn_rate 0, as before 2026-12-24's fifteenth session): its arc and its turn rate together
(direction_spread 0.12 rad, and turn_rate_spread 0.014 rad a layer over CROSSING_LAYERS). Its polar angle's spread,
and how far from a rupture at the band it excludes the opening (band_radius, through the soft edge), are its
settings' defaults (`PlannerConfig`)."""
NOISE_STREAM = 0xB0D


def _point_at_height(polyline: np.ndarray, z: float) -> np.ndarray:
    """The polyline's point at height z (linear between its points; the corridor's polylines rise in z)."""
    heights = polyline[:, 2]
    j = int(np.clip(np.searchsorted(heights, z), 1, len(polyline) - 1))
    a, b = polyline[j - 1], polyline[j]
    t = (z - a[2]) / (b[2] - a[2]) if b[2] != a[2] else 0.0
    return a + t * (b - a)


def _angles(v: np.ndarray) -> tuple[float, float]:
    """(polar angle, azimuth) of a vector, radians."""
    return math.atan2(math.hypot(v[0], v[1]), v[2]), math.atan2(v[1], v[0])


def opening_offset(corridor: Corridor, polar_noise: float = 0.0, arc_noise: float = 0.0,
                   rng: np.random.Generator | None = None) -> tuple[float, float, float]:
    """(along the polar angle, along the azimuth's arc, opening radius), Å: where the upper band's opening lies on
    its sphere from the direction the corridor pointed through the lower band, seen with a held path's error
    (standard deviations in degrees; 0: the axis's own direction)."""
    polyline = corridor.polyline
    points = [_point_at_height(polyline, z) for z in np.linspace(REFERENCE_LOW, REFERENCE_HIGH, REFERENCE_POINTS)]
    pointed = np.mean([p / np.linalg.norm(p) for p in points], axis=0)
    polar, azimuth = _angles(pointed)
    if rng is not None:
        polar += math.radians(polar_noise) * rng.standard_normal()
        azimuth += math.radians(arc_noise) * rng.standard_normal() / max(math.sin(polar), 0.2)
    opening_polar, opening_azimuth = _angles(first_point_at_radius(polyline, UPPER_BAND_START_ANGSTROM))
    turn = (opening_azimuth - azimuth + math.pi) % (2 * math.pi) - math.pi
    r = UPPER_BAND_START_ANGSTROM
    return (opening_polar - polar) * r, turn * r * math.sin(opening_polar), float(corridor.r_up)


def greedy_sequence(openings: np.ndarray, step: float = GRID_STEP, limit: int = MAX_PROBES) -> np.ndarray:
    """(k, 2) probe positions: each where it lets through the most of the openings (n, 3: x, y, radius) that the
    probes before it did not, until all are let through (or `limit` probes)."""
    reach = float(openings[:, 2].max())
    low, high = openings[:, :2].min(axis=0) - reach, openings[:, :2].max(axis=0) + reach
    axes = [np.arange(low[i], high[i] + step / 2, step) for i in range(2)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    left = np.ones(len(openings), dtype=bool)
    sequence = []
    while left.any() and len(sequence) < limit:
        o = openings[left]
        through = np.hypot(grid[:, None, 0] - o[None, :, 0], grid[:, None, 1] - o[None, :, 1]) < o[None, :, 2]
        best = int(through.sum(axis=1).argmax())
        sequence.append(grid[best])
        left[np.flatnonzero(left)[through[best]]] = False
    return np.array(sequence).reshape(-1, 2)


def most_probable_sequence(polar_spread: float, arc_spread: float, exclusion: float, edge: float,
                           extent: tuple[float, float] = (12.0, 25.0), step: float = GRID_STEP,
                           limit: int = MAX_PROBES, arc_flat: float = 0.0, arc_tie: float = 0.0) -> np.ndarray:
    """(limit, 2) the corridor planner's order of probes in this picture: each at the most probable position not
    yet excluded, under a prior about where the held paths pointed, each rupture excluding the positions within
    `exclusion` of it through a soft edge (`_search_direction`'s rule). The prior is Gaussian along the polar angle
    (`polar_spread`, Å) and along the arc flat within `arc_flat` (Å) either way and Gaussian beyond it
    (`arc_spread`; with arc_flat 0 a Gaussian of it), and within the flat part a position `arc_tie` Å along the
    arc costs 0.01 nats more than the centre (growing with its square: the planner's slower turn wins a tie).
    `planner_rule` gives the corridor planner's defaults."""
    axes = [np.arange(-e, e + step / 2, step) for e in extent]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    beyond = np.maximum(np.abs(grid[:, 1]) - arc_flat, 0.0)
    score = -(grid[:, 0] ** 2 / (2 * polar_spread ** 2) + beyond ** 2 / (2 * arc_spread ** 2))
    if arc_tie > 0:
        score -= SLOWER_TURN_PREFERENCE * (grid[:, 1] / arc_tie) ** 2
    sequence = []
    for _ in range(limit):
        probe = grid[int(score.argmax())]
        sequence.append(probe)
        distance = np.hypot(grid[:, 0] - probe[0], grid[:, 1] - probe[1])
        score = score - np.logaddexp(0.0, (exclusion - distance) / edge)
    return np.array(sequence)


def planner_rule(config: PlannerConfig = PlannerConfig(), radius: float = UPPER_BAND_START_ANGSTROM) -> np.ndarray:
    """The corridor planner's order of probes in this picture (`most_probable_sequence`) for its settings: its
    polar angle's spread at the band's radius; its azimuth's, at a polar angle of 45° over the CROSSING_LAYERS
    from radial_from to where it crosses the band, the turn rates' flat part (flat_turn_rate) with the arc's
    spread (direction_spread) and the rates' shoulders (turn_rate_spread / FLAT_SHOULDER) beside it, or with
    flat_turn_rate 0 the Gaussian of both (PLANNER_ARC_SPREAD, the hand figure before it); its exclusion and edge."""
    arc = radius * math.sin(math.pi / 4)
    flat = config.flat_turn_rate > 0
    spread = (math.hypot(config.direction_spread, config.turn_rate_spread / FLAT_SHOULDER * CROSSING_LAYERS) if flat
              else PLANNER_ARC_SPREAD)
    return most_probable_sequence(config.direction_spread * radius, spread * arc, config.band_radius, config.edge,
                                  arc_flat=config.flat_turn_rate * CROSSING_LAYERS * arc,
                                  arc_tie=config.turn_rate_spread * CROSSING_LAYERS * arc if flat else 0.0)


def ruptures_before(sequence: np.ndarray, opening: Sequence[float]) -> int | None:
    """How many probes of the sequence rupture before one passes this opening; None if none passes it."""
    x, y, radius = opening
    passes = np.flatnonzero(np.hypot(sequence[:, 0] - x, sequence[:, 1] - y) < radius)
    return int(passes[0]) if len(passes) else None


def population_corridors(seed: int, tips: int) -> list[Corridor]:
    """The corridors of a population's runs 0..tips-1 (as `simulate --tips population --seed`)."""
    ranges = TipRanges()
    return [draw_tip(ranges, seed, run).tip.corridor for run in range(tips)]


def population_openings(corridors: Sequence[Corridor], seed: int, polar_noise: float, arc_noise: float) -> np.ndarray:
    """(tips, 3) the corridors' openings (`opening_offset`), the held paths' errors drawn from the seed's stream."""
    rng = np.random.default_rng([seed, NOISE_STREAM])
    return np.array([opening_offset(corridor, polar_noise, arc_noise, rng) for corridor in corridors])


def opening_polar_degrees(corridor: Corridor) -> float:
    """The polar angle (degrees from the vertical) at which the corridor's axis enters the upper band."""
    return math.degrees(_angles(first_point_at_radius(corridor.polyline, UPPER_BAND_START_ANGSTROM))[0])


POLAR_BINS = ((0.0, 42.0), (42.0, 50.0), (50.0, 180.0))
"""Where the openings lie, by polar angle (degrees): steep, between, shallow (README, fourteenth session)."""


def _describe(counts: Sequence[int]) -> str:
    q1, median, q3 = np.percentile(counts, [25, 50, 75])
    return f"mean {statistics.mean(counts):.2f}, median {median:g} [{q1:g}-{q3:g}]"


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="?", help="a simulate results file of the same population seed and runs")
    parser.add_argument("--tips", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--train-tips", type=int, default=800)
    parser.add_argument("--train-seed", type=int, default=7)
    parser.add_argument("--polar-noise", type=float, default=5.1)
    parser.add_argument("--arc-noise", type=float, default=5.2)
    args = parser.parse_args(argv)
    if args.tips < 1 or args.train_tips < 1:
        parser.error("--tips and --train-tips must be at least 1")
    if args.train_seed == args.seed:
        parser.error("--train-seed must differ from --seed: the sequence is counted on tips it was not made on")
    sequence = greedy_sequence(population_openings(population_corridors(args.train_seed, args.train_tips),
                                                   args.train_seed, args.polar_noise, args.arc_noise))
    corridors = population_corridors(args.seed, args.tips)
    openings = population_openings(corridors, args.seed, args.polar_noise, args.arc_noise)
    polars = [opening_polar_degrees(c) for c in corridors]
    print(f"greedy sequence of {len(sequence)} probes (made on {args.train_tips} tips of seed {args.train_seed}; "
          f"held-path error {args.polar_noise:g}° polar, {args.arc_noise:g}° arc)")
    planner_like = planner_rule()
    counts_of = {name: [ruptures_before(probes, o) for o in openings]
                 for name, probes in (("greedy", sequence), ("most probable first (the planner's rule)", planner_like))}
    rule_counts = counts_of["most probable first (the planner's rule)"]
    for name, counts in counts_of.items():
        found = [c for c in counts if c is not None]
        print(f"  seed {args.seed}, {args.tips} tips, {name}: ruptures at the upper band before passing it "
              f"{_describe(found)}; {len(counts) - len(found)} tip(s) it never passes")
    if args.results:
        with open(args.results, encoding="utf-8") as f:
            document = json.load(f)
        for variant in document["variants"]:
            upper = {run["run"]: run_bands(run)["ruptures"]["upper band"] for run in variant["runs"]}
            print(f"  {variant['variant']} ({args.results}): ruptures at the upper band a run "
                  f"{_describe(list(upper.values()))}")
            for low, high in POLAR_BINS:
                tips = [k for k in range(args.tips) if low <= polars[k] < high and k in upper]
                rule = [rule_counts[k] for k in tips if rule_counts[k] is not None]
                if tips:
                    print(f"    openings at a polar angle of {low:g}-{high:g}°, {len(tips)} tips: "
                          f"{variant['variant']} {_describe([upper[k] for k in tips])}; the planner's rule "
                          f"{_describe(rule) if rule else '-'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
