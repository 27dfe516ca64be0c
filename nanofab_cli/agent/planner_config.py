"""The corridor planner's settings and its one variant (agent/corridor_planner.py), without torch.

The registry (`kinds.py`), `simulate --help` and the profile's checks read them without loading torch;
the estimate of a run's memory is here for the same reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping, Sequence

from drivers.task import SUCCESS_Z_INDEX, Z_STEP_ANGSTROM
from nanofab_cli.agent.options import Options

LAYERS = SUCCESS_Z_INDEX
"""Lattice z layers from the origin (layer 0) to the success height (layer LAYERS): every action climbs one."""

MAX_PREDICTIVE_CORRIDORS = 4096
"""The most predictive corridors a plan may weigh (PlannerConfig.predictive_corridors)."""

VARIANTS = ("plan",)
"""`simulate --agent plan`: the corridor planner's one variant."""

BONDING_TOLERANCE = 1e-4
"""Å²: a position whose squared distance from the bonding point exceeds bonding_radius² by no more lies within it
(lattice positions often lie exactly at 3 Å, which float32 and float64 round either way)."""

HELD, RUPTURED, UNSEEN = 1, -1, 0
"""An evidence row's outcome at a layer: the bond held there, broke there, or the episode did not reach it."""
INHERITED, EMPTY = -1, -2
"""`recorded` of a row from another tip, and of a row left empty (a run of the batch with fewer episodes)."""


@dataclass(frozen=True)
class PlannerConfig:
    """The corridor planner's settings (each a field of the tip's profile, agent_config)."""

    particles: int = 384
    """Corridors in the belief, per run."""
    start_speed: float = 0.1
    """The greatest lateral speed a corridor may leave the bonding point with (Å per 0.1 Å layer)."""
    speed_noise: float = 0.1
    """How much a corridor's lateral speed may change per layer (standard deviation, Å per layer; the speed stays
    within what a path can do, 0 to one lateral step, 0.3 Å). A third of that top speed, so that a corridor may lean
    out as fast as a path can within a few layers, as the built-in one does between z = 2 and 3 Å (from 0.09 to 0.22
    Å a layer); its heading stays smooth (heading_noise). At 0.02 (before 2026-12-23's tenth session) the draws
    leaned out too slowly, and the probes of the plane rule and the lower band fell behind the corridor and missed
    it by a little, one after another. Chosen on tuning seeds, not the benchmark's (README, tenth session)."""
    heading_noise: float = 0.01
    """How much its heading may change per layer besides its turn rate (standard deviation, radians)."""
    turn_rate_spread: float = 0.014
    """Its turn rate before any evidence (standard deviation, radians per layer): 1 sigma turns its heading by
    about 90 degrees between z = 3 and 14 Angstrom, as the population's bent tips turn (up to 120 degrees). Above
    `radial_from` the candidate directions' turn rates are spaced by a fifth of it, and their prior falls off
    beyond `flat_turn_rate` by a third of it (by all of it, a Gaussian, with flat_turn_rate 0)."""
    flat_turn_rate: float = 0.019
    """Above `radial_from`, the candidate directions' turn rates up to this either way are equally likely before any
    evidence (radians per layer; 0.019 turns a heading by 120 degrees between z = 3 and 14 Angstrom): a tip may be
    bent by anything up to that, either way, as likely unbent as bent by 100 degrees, so that the search sweeps the
    band's azimuth at the held paths' polar angle before it tries other polar angles near their azimuth, which
    the Gaussian prior (0: as before 2026-12-24's fifteenth session) made it do. Within the flat part the slower
    turn wins a tie (SLOWER_TURN_PREFERENCE), so that the sweep starts where the held paths pointed and goes out
    either way by turns. On tuning tips of the population 1.2 +- 0.7 fewer episodes a tip, on the built-in tip
    about one more (README, fifteenth session)."""
    turn_rate_noise: float = 0.001
    """How much its turn rate may change per layer (standard deviation, radians per layer)."""
    radius: float = 1.0
    """A corridor's radius before any evidence (median, Å)."""
    radius_spread: float = 0.8
    """The spread of that radius (standard deviation of its logarithm)."""
    radius_noise: float = 0.04
    """How much a corridor's radius may change per layer (standard deviation of its logarithm)."""
    radius_jump: float = 0.05
    """The chance per layer that a corridor's radius is drawn anew from its prior (a band where it narrows)."""
    edge: float = 0.12
    """The width of a corridor's soft edge in the evidence (Å): a held position this far outside costs e^-1."""
    memory: float = 0.93
    """The weight of evidence one episode older (1: never forgotten): the apex may have changed since."""
    inherited_weight: float = 0.3
    """The weight of a pretrained memory's evidence, which came from another tip, when it is handed over; it
    fades by `memory` with each episode of the new tip."""
    bonding_radius: float = 3.0
    """Within this distance (Å) of the bonding point, the bonding region, the bond holds below a plane rather than
    inside a corridor: the molecule still lies in its layer there and is peeled about its anchor, so the tip may go
    anywhere on the side of a plane through the bonding region that rises towards the way the molecule is lifted,
    and breaks it beyond. Each particle carries such a plane (its direction the particle's first heading, its tilt
    and offset drawn from `plane_tilt` and `plane_offset`), and evidence within this distance is weighed by it, not
    by the corridor; the plan takes the chance below there as the predictive corridors' planes' mean. A held path
    that leaves the bonding point far to one side says the corridor heads that way, a rupture near it that it heads
    away, where a corridor explained both by its radius and learnt the heading slowly (README, thirteenth session:
    the lower band was passed 2.3 episodes sooner on tuning seeds). 0: a corridor there too, as before 2026-12-24."""
    plane_tilt: float = 0.61
    """The plane's tilt from the horizontal before any evidence (radians; 0.61 is 35 degrees): it rises by
    tan(plane_tilt) Å per Å towards the particle's heading."""
    plane_tilt_spread: float = 0.17
    """The spread of that tilt (standard deviation, radians; 10 degrees)."""
    plane_offset: float = 1.75
    """How far the plane passes from the bonding point before any evidence (Å): straight above it the bond breaks
    at about plane_offset / cos(plane_tilt)."""
    plane_offset_spread: float = 0.4
    """The spread of that offset (standard deviation, Å). Both spreads are twice what the simulated tips of the
    population need (tilts of 32-40 degrees, offsets of 1.6-1.9 Å): on tuning seeds the lower band was passed as soon
    with these as with 5 degrees and 0.2 Å (README, thirteenth session), and a real bonding region is not ours."""
    radial_from: float = 5.0
    """Above this height (Å) the corridor keeps its direction from the bonding point, and that direction is
    searched rather than filtered: the molecule is peeled about its anchor, so beyond the bonding region the path
    leaves it in one direction (paper Fig. 2A), and the upper band lets it through at one opening, which a
    search finds by trying the most probable directions first. 14 or more: never (the filter all the way up)."""
    direction_spread: float = 0.12
    """How far the direction may differ, in polar angle and in azimuth (as arc), from where the held paths of
    recent episodes pointed between radial_from / 2 and radial_from (standard deviation, radians)."""
    band_radius: float = 1.8
    """A corridor's radius above `radial_from` (Å). There a rupture means the path missed the narrow band's
    opening, so it excludes the directions whose axis passes within this radius of it; a held position says
    little (the corridor is wide between the bands) and is not weighed in the search, only trusted in the plan.
    A little wider than the built-in tip's opening (1.75 Å; 1.4-2.1 Å over the population's strengths): at 1.5 Å
    each probe lay just beyond the last one's exclusion (a median of 1.94 Å from it), so that each covered much
    of what the last had; an opening that a near miss passed just outside of is excluded by less than one in
    the middle (the soft edge), and its exclusion fades with the rupture's evidence, so it is tried later.
    Chosen on tuning seeds, not the benchmark's (README, ninth session): 1.65, 1.8 and 2.0 against 1.5."""
    success_pull: float = 12.0
    """What a candidate direction above `radial_from` that keeps near a recent successful path all the way up gains
    in the search (`_success_pull`, log posterior per unit of the path's evidence weight; 0: nothing, as before
    2026-12-23's eleventh session). 12: another tip's success (at inherited_weight 0.3) outweighs the prior of a
    direction 2.7 direction_spreads from where the held paths pointed; a rupture of this tip's own there (up to
    15 at weight 1) outweighs even this tip's own success. Chosen on tuning tips (README, eleventh session)."""
    inherited_floor: float = 5.0
    """The most another tip's evidence, all of it as weighed, can count against a corridor in the filter (nats;
    0: no limit, as before 2026-12-23's eleventh session). A pretrained memory is either about a tip like this
    one or not: a corridor that keeps to the other tip's paths is preferred by up to e^5 to one that does not,
    and one rupture of this tip's own deep inside the other's way (its depth inside over edge: 8 nats at the
    centre of a corridor of 1 Å) outweighs all of that, so that a tip unlike the other (turned, mirrored) is not
    held to the other's way by each of its held positions until that evidence fades. It costs some of a similar
    tip's head start (README, eleventh session: 3 and 8 tried; chosen on tuning tips)."""
    predictive_corridors: int = 64
    """Below `radial_from` the plan weighs each position by the chance that the bond holds there averaged over this
    many corridors drawn from the belief (its posterior predictive, `_predictive_hold`), not by the one drawn
    corridor's: where the belief is unsure of the narrow lower band the plan keeps to what was seen to hold. The
    plan's window and its centre pull still follow the one drawn corridor, so the draw still explores (Thompson
    sampling). 0: the one drawn corridor alone, as before 2026-12-22's seventh session."""
    window: int = 10
    """The plan covers positions this many lattice steps from the drawn centre in x and in y."""
    centre_pull: float = 0.05
    """What the plan pays per layer above `radial_from` for a position one radius from the drawn centre (it follows
    the centre)."""
    lower_centre_pull: float = 0.005
    """The centre pull below `radial_from`: weaker, so that a run that has found its way through the lower band
    keeps to the held path through it rather than to the drawn centre beside it."""
    model_trust: float = 0.995
    """How sure the drawn corridor alone can make the plan that the bond holds, deep inside it."""
    held_trust: float = 0.9999
    """How sure a recent held position makes it (above model_trust: what was seen outranks what is believed)."""
    rupture_trust: float = 0.995
    """How sure a recent rupture position makes it that the bond breaks there."""

    def __post_init__(self) -> None:
        if not isinstance(self.particles, int) or not 2 <= self.particles <= 100_000:
            raise ValueError(f"particles must be a whole number from 2 to 100000, found {self.particles}")
        if (not isinstance(self.predictive_corridors, int) or isinstance(self.predictive_corridors, bool)
                or not 0 <= self.predictive_corridors <= MAX_PREDICTIVE_CORRIDORS):
            raise ValueError(f"predictive_corridors must be a whole number from 0 to {MAX_PREDICTIVE_CORRIDORS}, "
                             f"found {self.predictive_corridors}")
        if not isinstance(self.window, int) or not 1 <= self.window <= 100:
            raise ValueError(f"window must be a whole number from 1 to 100, found {self.window}")
        for name in ("start_speed", "speed_noise", "heading_noise", "turn_rate_spread", "turn_rate_noise", "radius",
                     "radius_spread", "radius_noise", "edge", "centre_pull", "lower_centre_pull", "radial_from",
                     "direction_spread", "band_radius", "plane_offset"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 < value < 1e3):
                raise ValueError(f"{name} must be a positive number below 1000, found {value}")
        for name in ("success_pull", "inherited_floor", "bonding_radius", "plane_tilt_spread", "plane_offset_spread",
                     "flat_turn_rate"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 <= value < 1e3):
                raise ValueError(f"{name} must be a number from 0 to below 1000, found {value}")
        if not (isinstance(self.plane_tilt, (int, float)) and 0 < self.plane_tilt < math.pi / 2):
            raise ValueError(f"plane_tilt must be an angle in radians between 0 and pi/2, found {self.plane_tilt}")
        for name in ("radius_jump", "memory", "inherited_weight", "model_trust", "held_trust", "rupture_trust"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 < value <= 1):
                raise ValueError(f"{name} must lie in (0, 1], found {value}")

    @property
    def radial_layer(self) -> int:
        """The lattice layer of `radial_from`: above it the belief keeps a direction and the plan pulls harder."""
        return round(self.radial_from / Z_STEP_ANGSTROM)

    @property
    def bonding_layer(self) -> int:
        """The highest lattice layer with a position within `bonding_radius` of the bonding point (straight above it)."""
        return math.floor(self.bonding_radius / Z_STEP_ANGSTROM + 1e-9)


ANGLE_STEPS = 7
"""Candidate directions above radial_from: polar-angle and azimuth offsets of direction_spread / 3, this many
either way,"""
RATE_STEPS = 12
"""and turn rates of turn_rate_spread / 5, this many either way."""
FLAT_SHOULDER = 3
"""Beyond flat_turn_rate the turn rates' prior falls off as a Gaussian of turn_rate_spread / FLAT_SHOULDER."""
SLOWER_TURN_PREFERENCE = 0.01
"""Within flat_turn_rate, what a turn rate of turn_rate_spread costs against none (nats, growing with its square):
a tie-break, far below what a step of the polar angle costs (about 0.3 nats one spread out)."""
DIRECTION_CANDIDATES = (2 * ANGLE_STEPS + 1) ** 2 * (2 * RATE_STEPS + 1)
SUCCESS_ROWS = 2
"""A run's successful evidence rows (its heaviest) that draw the search above radial_from to them,"""
SUCCESS_LAYER_STRIDE = 3
"""compared with the candidates at every this many layers up there."""
SEARCH_CHUNK = 8
"""Runs whose candidate directions are traced together (8 MB a run at the default settings)."""
SEARCH_ROWS = 16
"""Evidence rows weighed against the candidates at a time (2.5 MB a run at the default settings)."""
PREDICTIVE_LAYERS = 16
"""Layers of one run whose positions are weighed against the predictive corridors at a time (`_predictive_hold`;
about 11 MB at the default settings)."""

SNAPSHOT_CORRIDOR = 3 * (LAYERS + 1)
"""A snapshot's first values (corridor_planner.snapshot): the drawn corridor's centre x, y and radius (Å) at each
layer. Then, if the plan had predictive corridors, their count and their layers, and their centre x, y and radius
at each of those layers (layer by layer, and within a layer corridor by corridor); and then, if it had their planes
of the bonding region (`PlannerConfig.bonding_radius`), each corridor's plane: direction, tilt (radians), offset (Å)."""


def predictive_shape(values: Sequence[float]) -> tuple[int, int]:
    """(count, layers) of a snapshot's predictive corridors (SNAPSHOT_CORRIDOR); (0, 0) for the drawn corridor
    alone (a plan without them, or a snapshot taken before snapshots kept them). A ValueError says how the
    values (numbers) fail that layout."""
    n = len(values)
    if n == SNAPSHOT_CORRIDOR:
        return 0, 0
    if n < SNAPSHOT_CORRIDOR + 2:
        raise ValueError(f"{n} values, expected {SNAPSHOT_CORRIDOR} (the drawn corridor) and optionally its "
                         f"predictive corridors after them")
    count, layers = float(values[SNAPSHOT_CORRIDOR]), float(values[SNAPSHOT_CORRIDOR + 1])
    if not (count.is_integer() and layers.is_integer() and 1 <= count <= MAX_PREDICTIVE_CORRIDORS
            and 1 <= layers <= LAYERS + 1):
        raise ValueError(f"its predictive corridors' count {count:g} and layers {layers:g} must be whole numbers "
                         f"from 1 to {MAX_PREDICTIVE_CORRIDORS} and from 1 to {LAYERS + 1}")
    expected = SNAPSHOT_CORRIDOR + 2 + 3 * int(count) * int(layers)
    if n not in (expected, expected + 3 * int(count)):
        raise ValueError(f"{n} values, expected {expected} for {int(count)} predictive corridors over "
                         f"{int(layers)} layers, or {expected + 3 * int(count)} with their planes")
    return int(count), int(layers)


def snapshot_planes(values: Sequence[float]) -> Sequence[float] | None:
    """The values of a snapshot's planes of the bonding region (direction, tilt, offset of each predictive corridor,
    SNAPSHOT_CORRIDOR), None if it has none; a ValueError as `predictive_shape` for a snapshot of another layout."""
    count, layers = predictive_shape(values)
    start = SNAPSHOT_CORRIDOR + 2 + 3 * count * layers if count else len(values)
    return values[start:] if len(values) > start else None


RETIRED = ("polar_rate_spread", "direction_noise")
"""Settings of the planner before its direction above radial_from was searched instead of filtered (2026-12-22):
a profile saved with them resumes without them (`saved_config`)."""


def saved_config(config: Mapping[str, Any]) -> PlannerConfig:
    """The settings of a saved memory: its fields by name, without the retired ones."""
    return PlannerConfig(**{name: value for name, value in config.items() if name not in RETIRED})


def config_with(options: Mapping[str, Any] | None) -> PlannerConfig:
    """The default settings with `options` (fields by name) set; a ValueError names one that is not a setting."""
    if not options:
        return PlannerConfig()
    names = {f.name for f in fields(PlannerConfig)}
    unknown = sorted(set(options) - names)
    if unknown:
        raise ValueError(f"{unknown[0]}: not a setting of the corridor planner (its settings are "
                         f"{', '.join(sorted(names))})")
    return replace(PlannerConfig(), **options)


OPTIONS = Options(owner="the corridor planner", configuration=PlannerConfig,
                  check=lambda variant, options: config_with(options))
"""The planner's settings that `simulate --agent-option` may give (kinds.AgentKind.options): every one."""


def bytes_per_run(variant: str, max_episodes: int, options: Mapping[str, Any] | None = None) -> int:
    """Peak memory of one run (kinds.AgentKind.memory): its evidence, and while it draws and plans, the filter's
    layers of particles and their distances to the evidence, and the plan's window."""
    config = config_with(options)
    layers = LAYERS + 1
    evidence = max_episodes * layers * (2 * 2 + 1) + max_episodes * 8
    filtering = layers * config.particles * (3 * 4 + 8) + 4 * config.particles * max_episodes * 4
    # Above radial_from: each candidate direction's centre and move at every layer up there, and its distances to
    # SEARCH_ROWS evidence rows at a time (agent/corridor_planner.py, _DirectionGrid); counted for every run, though
    # the search holds SEARCH_CHUNK runs at a time.
    upper = max(LAYERS - config.radial_layer, 0)
    # And, against a successful row, the candidates' distances to it at every SUCCESS_LAYER_STRIDE-th layer (about ten
    # numbers each while they are worked out).
    strided = -(-upper // SUCCESS_LAYER_STRIDE)
    per_candidate = upper * 2 * 2 * 4 + SEARCH_ROWS * (2 * 2 * 4 + 3 * 4) + 3 * 4 + strided * 10 * 4
    direction = DIRECTION_CANDIDATES * per_candidate if upper else 0
    size = 2 * config.window + 1
    planning = layers * size * size * (4 * 6 + 8 * 2) + 5 * size * size * 8 * 4
    # Below radial_from: the predictive corridors kept between draws, and the distances of PREDICTIVE_LAYERS layers
    # of the window to each (about six tensors of them at once); counted for every run, though one run is weighed at
    # a time.
    lower = min(config.radial_layer, LAYERS) + 1
    predictive = config.predictive_corridors * (lower * 3 * 4 + PREDICTIVE_LAYERS * size * size * 4 * 6)
    # The bonding region's planes: the particles' (and their margins to one layer's evidence rows), the predictive
    # corridors', and the plan's chance under each of those at every cell of the bonding region's layers (about four
    # tensors of them at once).
    planes = 0
    if config.bonding_radius > 0:
        near = min(config.bonding_layer + 1, lower)
        planes = (config.particles * (3 * 4 + max_episodes * 4 * 2) + config.predictive_corridors * 3 * 4
                  + near * size * size * config.predictive_corridors * 4 * 4)
    return evidence + filtering + direction + planning + predictive + planes
