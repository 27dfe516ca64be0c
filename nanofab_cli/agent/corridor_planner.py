"""The corridor planner (kind `corridor-planner`): believe in a corridor, choose one, plan a lattice path along it.

The paper's state is the tip's Cartesian position and its transitions are known ("Exploiting the
Cartesian state description"), so everything an episode shows is exact: every position the tip passed
held the bond, and the position where it ruptured did not. This agent keeps exactly that evidence and
nothing learned by gradient:

1. **Belief, below `radial_from`** (5 Å). The bond holds inside a corridor: at each height z the positions
   within a radius rho(z) of a centre c(z), and the centre rises from the bonding point and turns smoothly
   (paper Fig. 2A: a tube around a reference trajectory). A population of such corridors (particles) is
   filtered layer by layer up the lattice (each z layer is 0.1 Å higher, every action climbs one): each
   particle's centre moves with a heading, a turn rate and a lateral speed that wander, its radius wanders
   and now and then is drawn anew (a band where the corridor narrows), and at each layer it is weighted by
   how well it explains the evidence there (each held position inside, each rupture outside, through a soft
   edge of width `edge`; distances are measured across the corridor's tilted axis, `_tube_distance`). Within
   `bonding_radius` of the bonding point (the bonding region, where the molecule still lies in its layer) the bond
   holds below a plane rather than inside the corridor: each particle carries a plane that rises towards its first
   heading (`_plane_margin`), and evidence there is weighed by it, so that a rupture near the bonding point tells
   which way the corridor does not head, and a held path far out to one side which way it does.
   Evidence counts less the older it is (`memory` per episode), because the apex can change; what a
   pretrained memory knew of another tip counts `inherited_weight` as much at first, and fades with this
   tip's episodes, and all of it counts at most `inherited_floor` against a corridor (the new tip may be
   unlike the other). Before each episode one corridor is drawn from it by tracing one particle's ancestry
   down the layers (Thompson sampling): where the evidence is thick the draws agree; above it they differ,
   so the agent tries a new way through the narrow lower band in proportion to its uncertainty.
2. **Search, above it.** There the corridor keeps its direction from the bonding point (the molecule is
   peeled about its anchor), its azimuth turning at a steady rate as a bent tip's does, and it is as narrow
   as the upper band's opening. Which direction is searched, not sampled (`_search_direction`): a grid of
   candidate directions and turn rates about where the held paths pointed at the top of the bonding region,
   with a Gaussian prior; a rupture up there excludes the candidates whose axis passes near it, a held
   position (which the wide middle of the corridor says little about) is not weighed, and the candidate
   of the greatest posterior is taken; a recent successful path (another tip's too) draws it to its way
   (`_success_pull`). The band lets the path through at one opening, so the most probable
   directions are tried first and each rupture moves the choice on to the next one not yet excluded;
   sampling instead spread the probes over the whole prior and tried the same directions again.
3. **Plan.** Over the lattice layers, a dynamic programme finds from every position of a window around
   the drawn centre the path to the success height with the best chance that the bond holds all the way
   (the belief's chance at each position, overridden where there is evidence: a recent rupture position is
   avoided, a recent held one trusted). Below `radial_from` that chance is the posterior predictive, the mean
   over `predictive_corridors` corridors drawn from the filter as the one corridor is (`_predictive_hold`; in the
   bonding region over their planes), so
   that where the belief is unsure of the narrow lower band the plan keeps to what was seen to hold; above it,
   and for the window and the centre pull everywhere, the one drawn corridor's. The agent then acts by that plan.

Batched over runs (one leading run dimension; the direction search takes them 8 at a time to bound its
memory), no I/O; its state is the evidence,
the drawn corridor and the predictive ones with their planes, the episode counts and its random generator
(`corridor_profile.py` writes it).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any, Mapping

import torch

from nanofab_cli.agent import lattice
from nanofab_cli.agent.planner_config import (ANGLE_STEPS, BONDING_TOLERANCE, EMPTY, FLAT_SHOULDER, HELD, INHERITED,
                                              LAYERS, PREDICTIVE_LAYERS, RATE_STEPS, RUPTURED, SEARCH_CHUNK,
                                              SEARCH_ROWS, SLOWER_TURN_PREFERENCE, SUCCESS_LAYER_STRIDE, SUCCESS_ROWS,
                                              VARIANTS, PlannerConfig, config_with, saved_config)

_LATERAL = torch.tensor(lattice.LATERAL_STEP_ANGSTROM)
_ACTION_LATERAL = lattice.ACTION_STEPS[:, :2]  # (5, 2) lateral lattice step of each action


class CorridorPlanner:
    """Evidence, drawn corridor and plan of `runs` independent runs (interface.LiftingAgent)."""

    kind = "corridor-planner"

    def __init__(self, config: PlannerConfig, runs: int, seed: int = 0,
                 evidence: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None):
        self.config = config
        self.generator = torch.Generator().manual_seed(seed)
        self.episodes = torch.zeros(runs, dtype=torch.long)
        # The evidence: per run and recorded episode, the lateral lattice position at each layer and its outcome.
        self.trail = torch.zeros(runs, 0, LAYERS + 1, 2, dtype=torch.int16)
        self.outcome = torch.zeros(runs, 0, LAYERS + 1, dtype=torch.int8)
        self.recorded = torch.zeros(runs, 0, dtype=torch.long)
        """The episode (of the run's own count) each evidence row belongs to; INHERITED: from another tip, EMPTY: none."""
        if evidence is not None:  # (trail, outcome, recorded) of episodes seen before (`evidence_of_transitions`)
            self.trail, self.outcome, self.recorded = evidence
            self.episodes = (self.recorded.amax(dim=1) + 1).clamp(min=0) if self.recorded.shape[1] else self.episodes
        self._current = torch.full((runs,), -1, dtype=torch.long)
        """The evidence row of each run's episode in progress (-1: none yet)."""
        self.corridor = torch.zeros(runs, LAYERS + 1, 3)
        """The drawn corridor: centre x, y (Å) and radius (Å) at each layer."""
        self.corridor[..., 2] = config.radius
        self.predictive: torch.Tensor | None = None
        """(runs, radial_layer + 1, predictive_corridors, 3) the corridors drawn for the plan's posterior predictive
        below radial_from: centre x, y and radius (Å) at each layer; None: the drawn corridor alone (with
        predictive_corridors 0, or a memory saved before them, until its next draw)."""
        self.planes: torch.Tensor | None = None
        """(runs, predictive_corridors, 3) each predictive corridor's plane of the bonding region: its direction and
        tilt (radians) and offset (Å), `_plane_margin`; None: the bonding region as a corridor too (bonding_radius 0,
        no predictive corridors, or a memory saved before them, until its next draw)."""
        self._policy: torch.Tensor | None = None
        self._centre: torch.Tensor | None = None
        """(runs, layers + 1, 2) the lateral lattice index of the plan's window centre at each layer (with _policy)."""
        self._draw()

    @classmethod
    def of_transitions(cls, config: PlannerConfig, transitions: torch.Tensor, size: torch.Tensor, inherited: torch.Tensor,
                       seed: int = 0) -> "CorridorPlanner":
        """A planner whose evidence is that of the real transitions another agent recorded (a Q-agent's experience:
        `evidence_of_transitions`), its corridor drawn from it: what it believes of where the bond holds."""
        return cls(config, transitions.shape[0], seed=seed, evidence=evidence_of_transitions(transitions, size, inherited))

    @torch.inference_mode()
    def hold_chance(self, index: torch.Tensor) -> torch.Tensor:
        """(runs, n) the chance the bond holds at lattice positions (runs, n, 3) in the belief alone, as the plan
        weighs it before the evidence's overrides: below radial_from the predictive corridors' mean (in the bonding
        region their planes'), above it the drawn corridor's (`_log_hold`); a position above the top layer as at the
        top layer."""
        cfg = self.config
        layer = index[..., 2].long().clamp(0, LAYERS)
        points = index[..., :2].float() * _LATERAL
        centre, radius = self.corridor[..., :2], self.corridor[..., 2]
        velocity = _layer_moves(centre)
        at = layer.unsqueeze(-1).expand(*layer.shape, 2)
        p = _chance_inside(points - centre.gather(1, at), velocity.gather(1, at), radius.gather(1, layer), cfg.edge)
        if self.predictive is not None:
            lower = self.predictive.shape[1]
            below = layer < lower
            for run in range(self.runs):  # one run at a time: (n, corridors) distances
                k = layer[run, below[run]]
                if not len(k):
                    continue
                corridors = self.predictive[run]  # (lower, count, 3)
                moves = _layer_moves(corridors[None, ..., :2])[0]
                offset = points[run, below[run]].unsqueeze(1) - corridors[k, :, :2]
                p[run, below[run]] = _chance_inside(offset, moves[k], corridors[k, :, 2], cfg.edge).mean(dim=1)
        if self.planes is not None:
            height = layer.float() * lattice.Z_STEP_ANGSTROM
            bonding = _within(points, height, cfg.bonding_radius) & (layer < self.predictive.shape[1])
            p = torch.where(bonding, _chance_below_planes(points, height, self.planes.unsqueeze(1), cfg.edge), p)
        return cfg.model_trust * p

    @classmethod
    def create(cls, variant: str, runs: int, seed: int = 0,
               options: Mapping[str, Any] | None = None) -> "CorridorPlanner":
        if variant not in VARIANTS:
            raise ValueError(f"unknown variant {variant!r} of the corridor planner; it has {', '.join(VARIANTS)}")
        config = config_with(options)
        return cls(config, runs, seed=seed)

    @property
    def runs(self) -> int:
        return self.episodes.shape[0]

    # -- acting -------------------------------------------------------------------------------------

    @torch.inference_mode()
    def act(self, position_index: torch.Tensor) -> torch.Tensor:
        """The plan's action at each run's lattice position (runs, 3); off the plan's window, towards its centre."""
        policy = self._plan()
        runs = self.runs
        rows = torch.arange(runs)
        layer = position_index[:, 2].clamp(0, LAYERS - 1)
        centre = self._centre[rows, layer]  # (runs, 2): the plan's window centres
        offset = position_index[:, :2] - centre
        w = self.config.window
        inside = (offset.abs() <= w).all(dim=1)
        u, v = (offset + w).clamp(0, 2 * w).unbind(1)
        planned = policy[rows, layer, u, v].long()
        # Outside the window (a position the plan never leads to): the lateral step that closes the larger gap.
        dx, dy = (-offset).unbind(1)
        toward = torch.where(dx.abs() >= dy.abs(), torch.where(dx > 0, 1, 2), torch.where(dy > 0, 3, 4))
        toward = torch.where((dx == 0) & (dy == 0), 0, toward)
        return torch.where(inside, planned, toward)

    # -- evidence -----------------------------------------------------------------------------------

    def observe(self, s, a, r, s2, terminal, mask: torch.Tensor) -> None:
        """Record where each masked run's tip went (lattice indices s2) and whether its bond held there."""
        if not bool(mask.any()):
            return
        new = mask & (self._current < 0)
        if bool(new.any()):
            self._open_rows(new)
        rows = mask.nonzero().squeeze(1)
        layer = s2[rows, 2].clamp(0, LAYERS)
        entry = self._current[rows]
        self.trail[rows, entry, layer] = s2[rows, :2].to(torch.int16)
        ruptured = terminal[rows] & (r[rows] < 0)
        self.outcome[rows, entry, layer] = torch.where(ruptured, RUPTURED, HELD).to(torch.int8)

    def _open_rows(self, new: torch.Tensor) -> None:
        """A fresh evidence row for each run in `new` (its first step of an episode)."""
        free = (self.recorded == EMPTY)  # rows left empty by other runs' longer histories
        has_free = free.any(dim=1)
        need_column = bool((new & ~has_free).any())
        if need_column:
            runs = self.runs
            self.trail = torch.cat([self.trail, torch.zeros(runs, 1, LAYERS + 1, 2, dtype=torch.int16)], dim=1)
            self.outcome = torch.cat([self.outcome, torch.zeros(runs, 1, LAYERS + 1, dtype=torch.int8)], dim=1)
            self.recorded = torch.cat([self.recorded, torch.full((runs, 1), EMPTY, dtype=torch.long)], dim=1)
            free = self.recorded == EMPTY
        rows = new.nonzero().squeeze(1)
        column = free[rows].to(torch.int8).argmax(dim=1)
        self.recorded[rows, column] = self.episodes[rows]
        self._current[rows] = column

    def end_episode(self) -> None:
        """Count one more episode of every run; the next step opens a new evidence row."""
        self.episodes += 1
        self._current.fill_(-1)

    @torch.inference_mode()
    def mark_inherited(self) -> None:
        """Everything recorded so far came from another tip: it is kept, with inherited_weight, and the corridor
        of the first episode is drawn again from the evidence so weighed (with the generator as it stands, reseeded
        for the new tip where a tip is handed the memory), not the one the other tip would have taken next."""
        self.recorded = torch.where(self.recorded >= 0, torch.full_like(self.recorded, INHERITED), self.recorded)
        self.episodes.zero_()
        self._draw()

    def reseed(self, seed: int) -> None:
        self.generator.manual_seed(seed)

    # -- learning: belief, draw, plan --------------------------------------------------------------

    @torch.inference_mode()
    def train(self) -> int:
        """Draw a corridor from the belief given all the evidence; the next act plans along it. Returns 0 steps."""
        self._draw()
        self._plan()
        return 0

    def evidence_weight(self) -> torch.Tensor:
        """(runs, rows) the weight of each evidence row: memory^age; 0 for an empty row.

        Another tip's rows (a pretrained memory) weigh inherited_weight at first and fade by memory with each
        episode of this tip: what the other tip showed counts less the more this one has shown, as an old
        episode of this tip's does."""
        cfg = self.config
        memory = torch.tensor(cfg.memory, dtype=torch.float64)
        age = (self.episodes.unsqueeze(1) - 1 - self.recorded).clamp(min=0).double()
        weight = torch.pow(memory, age).float()
        inherited = cfg.inherited_weight * torch.pow(memory, self.episodes.double()).float().unsqueeze(1)
        weight = torch.where(self.recorded == INHERITED, inherited.expand_as(weight), weight)
        return torch.where(self.recorded == EMPTY, torch.tensor(0.0), weight)

    def _draw(self) -> None:
        """The drawn corridor: below radial_from one particle of the filter, traced down its ancestry (Thompson
        sampling); above it the most probable direction not yet excluded (`_search_direction`)."""
        cfg = self.config
        top = min(cfg.radial_layer, LAYERS)
        position = self.trail.float() * _LATERAL  # (runs, rows, layers, 2) Å
        weight = self.evidence_weight()  # (runs, rows)
        drawn, centre, log_weight, predictive, planes = self._filter_below(top, position, weight)
        if top < LAYERS:
            likelihood = (log_weight - log_weight.max(dim=1, keepdim=True).values).exp()
            believed = (likelihood.unsqueeze(-1) * centre).sum(dim=1) / likelihood.sum(dim=1, keepdim=True)
            drawn[:, top + 1:, :2] = self._search_direction(drawn[:, top, :2], believed, position, weight)
            drawn[:, top + 1:, 2] = cfg.band_radius
        self.corridor = drawn
        self.predictive = predictive if predictive.shape[2] > 0 else None
        self.planes = planes if self.predictive is not None else None
        self._policy = None

    def _filter_below(self, top: int, position: torch.Tensor, weight: torch.Tensor
                      ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """Filter the particles up to layer `top` against the evidence (its positions in Å and its rows' weights)
        and trace one particle's ancestry per run, and then predictive_corridors more.

        Within bonding_radius of the bonding point evidence is weighed by each particle's plane instead of its
        corridor (`_plane_margin`): the plane's direction is the particle's first heading, its tilt and offset are
        drawn from their priors, and all three go with the particle when it is resampled.

        Returns the drawn corridor (runs, layers + 1, 3), filled up to `top`, the particles' centres (runs, m, 2)
        and log weights (runs, m) at `top`, the predictive corridors (runs, top + 1, predictive_corridors, 3) and
        their planes (runs, predictive_corridors, 3; None with bonding_radius 0)."""
        cfg = self.config
        runs, m = self.runs, cfg.particles
        g = self.generator
        outcome = self.outcome
        heading = torch.rand(runs, m, generator=g) * (2 * math.pi)
        turn_rate = cfg.turn_rate_spread * torch.randn(runs, m, generator=g)
        speed = torch.rand(runs, m, generator=g) * cfg.start_speed
        centre = torch.zeros(runs, m, 2)
        log_radius = math.log(cfg.radius) + cfg.radius_spread * torch.randn(runs, m, generator=g)
        planes = None  # (runs, m, 3): each particle's plane of the bonding region, if it has one
        if cfg.bonding_radius > 0:
            tilt = cfg.plane_tilt + cfg.plane_tilt_spread * torch.randn(runs, m, generator=g)
            offset = cfg.plane_offset + cfg.plane_offset_spread * torch.randn(runs, m, generator=g)
            planes = torch.stack([heading, tilt, offset], dim=-1)
        log_weight = torch.zeros(runs, m)
        states = torch.empty(top + 1, runs, m, 3)
        parents = torch.empty(top + 1, runs, m, dtype=torch.long)
        states[0] = torch.cat([centre, log_radius.exp().unsqueeze(-1)], dim=-1)
        parents[0] = torch.arange(m)
        identity = torch.arange(m).expand(runs, m)
        limit = lattice.LATERAL_STEP_ANGSTROM
        # What each particle has so far lost to another tip's evidence, all of it (the loss stops at inherited_floor).
        inherited = (self.recorded == INHERITED).unsqueeze(1)  # (runs, 1, rows)
        floored = cfg.inherited_floor > 0 and bool(inherited.any())
        spent = torch.zeros(runs, m)
        for k in range(1, top + 1):
            turn_rate = turn_rate + cfg.turn_rate_noise * torch.randn(runs, m, generator=g)
            heading = heading + turn_rate + cfg.heading_noise * torch.randn(runs, m, generator=g)
            speed = (speed + cfg.speed_noise * torch.randn(runs, m, generator=g)).clamp(0.0, limit)
            velocity = torch.stack([speed * torch.cos(heading), speed * torch.sin(heading)], dim=-1)
            l1 = velocity.abs().sum(dim=-1, keepdim=True)
            velocity = velocity * torch.clamp(limit / l1.clamp(min=1e-9), max=1.0)
            centre = centre + velocity
            log_radius = log_radius + cfg.radius_noise * torch.randn(runs, m, generator=g)
            jump = torch.rand(runs, m, generator=g) < cfg.radius_jump
            fresh = math.log(cfg.radius) + cfg.radius_spread * torch.randn(runs, m, generator=g)
            log_radius = torch.where(jump, fresh, log_radius)
            here = outcome[:, :, k]
            if bool(here.any()):
                radius = log_radius.exp()
                d = _tube_distance(position[:, :, k], centre, velocity)  # (runs, m, rows)
                margin = (radius.unsqueeze(-1) - d) / cfg.edge  # > 0 inside
                if planes is not None and k <= cfg.bonding_layer:
                    height = torch.tensor(k * lattice.Z_STEP_ANGSTROM)
                    bonding = _within(position[:, :, k], height, cfg.bonding_radius)
                    below = _plane_margin(position[:, :, k].unsqueeze(1), height, planes.unsqueeze(2),
                                          cfg.edge)  # (runs, m, rows), > 0 below the plane
                    margin = torch.where(bonding.unsqueeze(1), below, margin)
                sign = here.float().unsqueeze(1)  # +1 held, -1 ruptured, 0 none
                loss = torch.nn.functional.logsigmoid(sign * margin) * (sign != 0) * weight.unsqueeze(1)
                if floored:
                    theirs = (loss * inherited).sum(dim=-1)  # (runs, m)
                    floor = -cfg.inherited_floor
                    log_weight = (log_weight + (loss * ~inherited).sum(dim=-1)
                                  + (spent + theirs).clamp(min=floor) - spent.clamp(min=floor))
                    spent = spent + theirs
                else:
                    log_weight = log_weight + loss.sum(dim=-1)
            parent = identity
            log_weight = log_weight - log_weight.max(dim=1, keepdim=True).values
            w = log_weight.exp()
            ess = w.sum(dim=1) ** 2 / (w * w).sum(dim=1)
            resample = ess < m / 2
            if bool(resample.any()):
                chosen = _systematic(w, g)
                parent = torch.where(resample.unsqueeze(1), chosen, identity)
                centre = centre.gather(1, parent.unsqueeze(-1).expand(-1, -1, 2))
                heading, turn_rate, speed = heading.gather(1, parent), turn_rate.gather(1, parent), speed.gather(1, parent)
                log_radius = log_radius.gather(1, parent)
                if planes is not None:
                    planes = planes.gather(1, parent.unsqueeze(-1).expand(-1, -1, 3))
                spent = spent.gather(1, parent)
                log_weight = torch.where(resample.unsqueeze(1), torch.zeros_like(log_weight), log_weight)
            parents[k] = parent
            states[k] = torch.cat([centre, log_radius.exp().unsqueeze(-1)], dim=-1)
        # One particle by its final weight, traced down its ancestry.
        pick = torch.multinomial(log_weight.exp(), 1, generator=g).squeeze(1)
        rows = torch.arange(runs)
        drawn = torch.empty(runs, LAYERS + 1, 3)
        for k in range(top, -1, -1):
            drawn[:, k] = states[k, rows, pick]
            pick = parents[k, rows, pick]
        # The posterior predictive's corridors: more particles by their final weights, each traced the same way.
        count = cfg.predictive_corridors
        predictive = torch.empty(runs, top + 1, count, 3)
        predictive_planes = None
        if count:
            index = torch.multinomial(log_weight.exp(), count, replacement=True, generator=g)  # (runs, count)
            if planes is not None:
                predictive_planes = planes.gather(1, index.unsqueeze(-1).expand(-1, -1, 3))
            for k in range(top, -1, -1):
                predictive[:, k] = states[k].gather(1, index.unsqueeze(-1).expand(-1, -1, 3))
                index = parents[k].gather(1, index)
        return drawn, centre, log_weight, predictive, predictive_planes

    def _search_direction(self, start: torch.Tensor, believed: torch.Tensor, position: torch.Tensor,
                          weight: torch.Tensor) -> torch.Tensor:
        """The corridor's centre above radial_from (runs, LAYERS - radial_layer, 2): the most probable of the
        directions from the bonding point that no recent rupture up there has excluded.

        Each candidate direction (`_DirectionGrid`) leaves the drawn centre at radial_from (`start`, runs x 2)
        for its polar angle and an azimuth that turns at its rate, as a bent tip's does. Their prior is centred
        where the held paths of recent episodes pointed between radial_from / 2 and radial_from (this tip's own
        once one has got so far, another tip's before; `believed`, the particles' mean there, until a path has got
        so far), spread by direction_spread in both angles, and flat in the rate up to flat_turn_rate (a bent
        tip's opening may lie anywhere along the band's azimuth within its bend). A rupture above radial_from
        excludes the candidates whose axis passes within band_radius of it, through the soft edge, by the
        rupture's evidence weight; a held position there says nothing (the corridor is wide between the bands).
        The candidate of the greatest posterior is
        chosen, not one drawn from it: the opening is found by trying the most probable directions first, each
        rupture moving the choice on to the next, as a search for one hidden opening should."""
        cfg = self.config
        low, top = cfg.radial_layer // 2, cfg.radial_layer
        # This tip's own paths where one has got so far; until then another tip's (a pretrained memory's), whose
        # direction a turned tip does not share.
        region, outcome = position[:, :, low + 1: top + 1], self.outcome[:, :, low + 1: top + 1]
        pointed = _held_direction(region, outcome, torch.where(self.recorded >= 0, weight, 0.0), low + 1)
        theirs = _held_direction(region, outcome, weight, low + 1)
        pointed = torch.where(torch.isnan(pointed), theirs, pointed)
        z = max(top, 1) * lattice.Z_STEP_ANGSTROM  # at layer 0 (radial_from below 0.05 Å) the direction is up
        fallback = torch.cat([believed, torch.full((self.runs, 1), z)], dim=1)
        pointed = torch.where(torch.isnan(pointed), fallback / fallback.norm(dim=1, keepdim=True), pointed)
        polar = torch.atan2(pointed[:, :2].norm(dim=1), pointed[:, 2])
        azimuth = torch.atan2(pointed[:, 1], pointed[:, 0])
        grid = _DirectionGrid.of(cfg)
        # Each evidence row's rupture above radial_from: its layer (0: none) and position.
        layers = torch.arange(LAYERS + 1)
        ruptured = (self.outcome == RUPTURED) & (layers > top)
        rupture_layer = (ruptured * layers).amax(dim=-1)  # (runs, rows)
        rows = weight.shape[1]
        # Each run's heaviest successful rows (those that held up to the success height).
        lifted = self.outcome[:, :, LAYERS] == HELD
        success_weight, success = torch.where(lifted, weight, 0.0).topk(min(SUCCESS_ROWS, rows), dim=1)
        chosen = torch.empty(self.runs, LAYERS - top, 2)
        for first in range(0, self.runs, SEARCH_CHUNK):
            part = slice(first, first + SEARCH_CHUNK)
            centre, velocity = grid.centres(start[part], polar[part], azimuth[part], top)  # (n, H, U, 2)
            score = grid.log_prior.expand(centre.shape[0], -1).clone()
            for lo in range(0, rows, SEARCH_ROWS):
                layer = rupture_layer[part, lo: lo + SEARCH_ROWS]  # (n, r)
                if not bool((layer > 0).any()):
                    continue
                r = layer.shape[1]
                index = (layer - top - 1).clamp(min=0).view(-1, 1, r, 1).expand(-1, centre.shape[1], r, 2)
                c, v = centre.gather(2, index), velocity.gather(2, index)  # (n, H, r, 2)
                point = position[part, lo: lo + SEARCH_ROWS].gather(2, layer.view(-1, r, 1, 1).expand(-1, r, 1, 2))
                margin = (cfg.band_radius - _axis_distance(point.transpose(1, 2) - c, v)) / cfg.edge  # (n, H, r)
                evidence = (weight[part, lo: lo + SEARCH_ROWS] * (layer > 0)).unsqueeze(1)
                score = score + (torch.nn.functional.logsigmoid(-margin) * evidence).sum(dim=-1)
            score = score + self._success_pull(centre, velocity, position[part, :, top + 1:], success[part],
                                               success_weight[part])
            best = score.argmax(dim=1)
            chosen[part] = centre[torch.arange(centre.shape[0]), best]
        return chosen

    def _success_pull(self, centre: torch.Tensor, velocity: torch.Tensor, position: torch.Tensor,
                      success: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """(n, H) what each candidate direction gains by keeping near the recent successful paths above
        radial_from: for each of a run's SUCCESS_ROWS heaviest successful rows (`success`, (n, k) row indices, with
        their evidence weights (n, k); weight 0: none), success_pull times its evidence weight times the mean over
        the layers up there (every SUCCESS_LAYER_STRIDE-th) of how near the candidate's axis passes the path: 1
        within half band_radius, falling linearly to 0 one band_radius farther out.

        A successful path passed the upper band's opening somewhere above radial_from, so a direction that keeps
        close to it all the way up passes it too (within half band_radius, because the path itself may have passed
        near the opening's edge), and one beside it likely: a steeper or weaker tip's opening lies near the other
        tip's. A gain that ends 1.5 band_radius out, not a cost that grows with the distance: a direction far from
        another tip's success (a turned tip's) is not drawn towards it, so the search among those is ordered as
        without it. Without the pull a pretrained memory's success (another tip's, weighed inherited_weight)
        counted for nothing up there, and the search tried again what the other tip had excluded before it went
        the way that tip had lifted. A rupture of this tip's own on that way outweighs even its own success (an
        exclusion costs up to band_radius / edge = 15 times the rupture's weight, the pull at most success_pull,
        12, times the success's)."""
        cfg = self.config
        pull = torch.zeros(centre.shape[0], centre.shape[1])
        centre, velocity = centre[:, :, ::SUCCESS_LAYER_STRIDE], velocity[:, :, ::SUCCESS_LAYER_STRIDE]
        for j in range(success.shape[1]):
            w = weight[:, j]
            if not bool((w > 0).any()):
                continue
            path = position[torch.arange(position.shape[0]), success[:, j], ::SUCCESS_LAYER_STRIDE]  # (n, U', 2)
            d = _axis_distance(path.unsqueeze(1) - centre, velocity)  # (n, H, U')
            near = (1 - (d - cfg.band_radius / 2) / cfg.band_radius).clamp(0.0, 1.0)
            pull = pull + w.unsqueeze(1) * near.mean(dim=-1)
        return cfg.success_pull * pull

    def _centre_index(self) -> torch.Tensor:
        """(runs, layers + 1, 2) the drawn centre as the nearest lateral lattice index; the origin at layer 0."""
        centre = torch.round(self.corridor[..., :2] / _LATERAL).long()
        centre[:, 0] = 0
        return centre

    def _plan(self) -> torch.Tensor:
        """(runs, layers, 2w+1, 2w+1) the best action from each position of the window around the drawn centre."""
        if self._policy is not None:
            return self._policy
        cfg = self.config
        w = cfg.window
        size = 2 * w + 1
        runs = self.runs
        centre = self._centre_index()  # (runs, L+1, 2)
        self._centre = centre
        span = torch.arange(-w, w + 1)
        # Lattice lateral index of every window cell: (runs, L+1, size, size, 2)
        cell = torch.stack(torch.meshgrid(span, span, indexing="ij"), dim=-1)
        cells = centre[:, :, None, None, :] + cell
        log_hold = self._log_hold(cells)  # (runs, L+1, size, size)
        value = torch.zeros(runs, size, size)  # at layer L: success, nothing more to survive
        policy = torch.empty(runs, LAYERS, size, size, dtype=torch.int8)
        for k in range(LAYERS - 1, -1, -1):
            # From cell (u, v) of layer k an action lands on lattice centre_k + (u, v) + step, which is
            # window cell (u, v) + step - (centre_{k+1} - centre_k) of layer k + 1.
            shift = centre[:, k + 1] - centre[:, k]  # (runs, 2)
            target = (cell.view(1, 1, size, size, 2) + _ACTION_LATERAL.view(1, 5, 1, 1, 2)
                      - shift.view(runs, 1, 1, 1, 2))  # (runs, 5, size, size, 2)
            inside = ((target >= -w) & (target <= w)).all(dim=-1)
            t = (target + w).clamp(0, size - 1)
            index = (t[..., 0] * size + t[..., 1]).view(runs, -1)
            gain = (log_hold[:, k + 1] + value).view(runs, -1).gather(1, index).view(runs, 5, size, size)
            gain = torch.where(inside, gain, torch.tensor(-1e9))
            value, best = gain.max(dim=1)
            policy[:, k] = best.to(torch.int8)
        self._policy = policy
        return policy

    def _log_hold(self, cells: torch.Tensor) -> torch.Tensor:
        """log P(the bond holds) at lattice cells (runs, L+1, size, size, 2): the belief's (below radial_from the
        predictive corridors' mean, in the bonding region their planes', above it the drawn corridor's), then the
        evidence's."""
        cfg = self.config
        centre, radius = self.corridor[..., :2], self.corridor[..., 2]
        velocity = _layer_moves(centre)
        runs, layers, size = cells.shape[0], cells.shape[1], cells.shape[2]
        points = (cells.float() * _LATERAL).reshape(runs * layers, size * size, 2)
        d = _tube_distance(points, centre.reshape(runs * layers, 1, 2),
                           velocity.reshape(runs * layers, 1, 2)).reshape(runs, layers, size, size)
        p = cfg.model_trust * torch.sigmoid((radius[:, :, None, None] - d) / cfg.edge)
        if self.predictive is not None:
            lower = self.predictive.shape[1]
            p[:, :lower] = cfg.model_trust * _predictive_hold(cells[:, :lower], self.predictive, cfg.edge)
            if self.planes is not None:
                # The bonding region's layers: there the chance is the mean of the planes', within bonding_radius.
                near = min(lower, cfg.bonding_layer + 1)
                points = cells[:, :near].float() * _LATERAL  # (runs, near, size, size, 2)
                height = (torch.arange(near, dtype=torch.float32) * lattice.Z_STEP_ANGSTROM).view(1, near, 1, 1)
                bonding = _within(points, height, cfg.bonding_radius)
                below = _chance_below_planes(points, height, self.planes.view(runs, 1, 1, 1, -1, 3), cfg.edge)
                p[:, :near] = torch.where(bonding, cfg.model_trust * below, p[:, :near])
        # Evidence at each cell: the heaviest recent held and rupture weights recorded there.
        weight = self.evidence_weight()  # (runs, rows)
        held_w, rupture_w = _evidence_on_cells(self.trail, self.outcome, weight, cells)
        p = held_w * cfg.held_trust + (1 - held_w) * p
        p = rupture_w * (1 - cfg.rupture_trust) + (1 - rupture_w) * p
        above = torch.arange(layers) > cfg.radial_layer
        pull = torch.where(above, cfg.centre_pull, cfg.lower_centre_pull).view(1, layers, 1, 1)
        log_p = torch.log(p.clamp(min=1e-6)) - pull * (d / radius[:, :, None, None]) ** 2
        return log_p

    # -- batch membership and persistence ----------------------------------------------------------

    def select(self, rows: torch.Tensor) -> None:
        self.episodes = self.episodes[rows]
        self.trail, self.outcome, self.recorded = self.trail[rows], self.outcome[rows], self.recorded[rows]
        self._current = self._current[rows]
        self.corridor = self.corridor[rows]
        self.predictive = None if self.predictive is None else self.predictive[rows]
        self.planes = None if self.planes is None else self.planes[rows]
        self._policy = None if self._policy is None else self._policy[rows]
        self._centre = None if self._policy is None else self._centre[rows]

    def subset(self, rows: torch.Tensor) -> "CorridorPlanner":
        agent = CorridorPlanner.from_state_dict(self.state_dict())
        agent.select(rows)
        return agent

    def snapshot(self, row: int) -> list[float]:
        """Run `row`'s belief as the plan weighs it, flat (planner_config.SNAPSHOT_CORRIDOR): the drawn corridor's
        centre x, y and radius (Å) at each layer; then, if it has predictive corridors, their count and layers and
        their centres and radii at those layers, and then their planes of the bonding region if it has them. Rounded
        to 0.1 mÅ: a record for figures (belief.pt keeps the belief exact), of about 10,000 numbers at the default
        settings."""
        values = self.corridor[row].flatten()
        if self.predictive is not None:
            layers, count = self.predictive.shape[1], self.predictive.shape[2]
            values = torch.cat([values, torch.tensor([float(count), float(layers)]), self.predictive[row].flatten()])
            if self.planes is not None:
                values = torch.cat([values, self.planes[row].flatten()])
        return [round(v, 4) for v in values.tolist()]

    def state_dict(self) -> dict[str, Any]:
        return {
            "config": asdict(self.config),
            "episodes": self.episodes.clone(),
            "trail": self.trail.clone(),
            "outcome": self.outcome.clone(),
            "recorded": self.recorded.clone(),
            "corridor": self.corridor.clone(),
            **({} if self.predictive is None else {"predictive": self.predictive.clone()}),
            **({} if self.planes is None else {"planes": self.planes.clone()}),
            "generator": self.generator.get_state(),
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> "CorridorPlanner":
        agent = cls.__new__(cls)
        agent.config = saved_config(state["config"])
        agent.generator = torch.Generator()
        agent.load_state_dict(state)
        return agent

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.episodes = state["episodes"].clone()
        self.trail = state["trail"].clone()
        self.outcome = state["outcome"].clone()
        self.recorded = state["recorded"].clone()
        self.corridor = state["corridor"].clone()
        predictive = state.get("predictive")
        self.predictive = predictive.clone() if predictive is not None and predictive.shape[2] > 0 else None
        planes = state.get("planes")
        usable = (self.predictive is not None and planes is not None and planes.shape[1] == self.predictive.shape[2]
                  and self.config.bonding_radius > 0)
        self.planes = planes.clone() if usable else None
        self.generator.set_state(state["generator"])
        self._current = torch.full((self.episodes.shape[0],), -1, dtype=torch.long)
        self._policy = None
        self._centre = None


def _predictive_hold(cells: torch.Tensor, predictive: torch.Tensor, edge: float) -> torch.Tensor:
    """P(the bond holds) at lattice cells (runs, layers, size, size, 2) by the mean over the predictive corridors
    (runs, layers, n, 3), each through the soft edge: (runs, layers, size, size). One run and PREDICTIVE_LAYERS
    layers at a time, to bound the memory of the distances."""
    runs, layers, size = cells.shape[0], cells.shape[1], cells.shape[2]
    centre, radius = predictive[..., :2], predictive[..., 2]
    velocity = _layer_moves(centre)
    points = (cells.float() * _LATERAL).reshape(runs, layers, size * size, 1, 2)
    hold = torch.empty(runs, layers, size * size)
    for run in range(runs):
        for lo in range(0, layers, PREDICTIVE_LAYERS):
            part = slice(lo, lo + PREDICTIVE_LAYERS)
            hold[run, part] = _chance_inside(points[run, part] - centre[run, part, None], velocity[run, part, None],
                                             radius[run, part, None], edge).mean(dim=-1)
    return hold.view(runs, layers, size, size)


def _within(points: torch.Tensor, height: torch.Tensor, radius: float) -> torch.Tensor:
    """Whether lateral points (..., 2, Å) at `height` (..., Å) lie within `radius` of the bonding point; a lattice
    position at the radius to rounding (a 3-4-5 triangle of steps) counts as within, as the report counts it."""
    return points.pow(2).sum(-1) + height ** 2 <= radius ** 2 + BONDING_TOLERANCE


def _plane_margin(points: torch.Tensor, height: torch.Tensor, planes: torch.Tensor, edge: float) -> torch.Tensor:
    """How far below a plane of the bonding region lateral points (..., 2, Å) at `height` (..., Å) lie, in units of
    the soft edge (> 0 below: the bond holds); `planes` (..., 3): direction phi and tilt t (radians), offset b (Å);
    the three broadcast together. The plane is n . p = b with n = (-sin t cos phi, -sin t sin phi, cos t): it rises
    towards phi by tan(t) per Å and passes b from the bonding point."""
    direction, tilt, offset = planes.unbind(-1)
    along = points[..., 0] * torch.cos(direction) + points[..., 1] * torch.sin(direction)
    above = -torch.sin(tilt) * along + torch.cos(tilt) * height
    return (offset - above) / edge


def _chance_below_planes(points: torch.Tensor, height: torch.Tensor, planes: torch.Tensor, edge: float) -> torch.Tensor:
    """The chance the bond holds at lateral points (..., 2, Å) at `height` (...), the mean over `planes` (..., n, 3,
    broadcast with the points' dimensions) of a logistic of how far below each plane they lie (`_plane_margin`)."""
    return torch.sigmoid(_plane_margin(points.unsqueeze(-2), height.unsqueeze(-1), planes, edge)).mean(dim=-1)


def _chance_inside(offset: torch.Tensor, velocity: torch.Tensor, radius: torch.Tensor, edge: float) -> torch.Tensor:
    """The chance the bond holds at lateral offsets (..., 2) from a corridor's axis (moving by `velocity`, of
    `radius`; all broadcast): a logistic of how far inside the corridor they lie, in units of the soft edge."""
    return torch.sigmoid((radius - _axis_distance(offset, velocity)) / edge)


def _layer_moves(centre: torch.Tensor) -> torch.Tensor:
    """A corridor's lateral move at each layer from its centres (runs, layers, ..., 2): the step to the next layer's
    centre, at layer 0 the same as at layer 1 (its move out of the bonding point); no move for a single layer."""
    if centre.shape[1] < 2:
        return torch.zeros_like(centre)
    step = centre[:, 1:] - centre[:, :-1]
    return torch.cat([step[:, :1], step], dim=1)


def _tube_distance(points: torch.Tensor, centre: torch.Tensor, velocity: torch.Tensor) -> torch.Tensor:
    """Distance (Å) from lateral points (runs, rows, 2) of a layer to each particle's corridor axis there (runs, m, rows).

    The axis passes the centre (runs, m, 2) rising 0.1 Å per layer while it moves by `velocity` (runs, m, 2).
    """
    return _axis_distance(points.unsqueeze(1) - centre.unsqueeze(2), velocity.unsqueeze(2))  # (runs, m, rows)


def _axis_distance(offset: torch.Tensor, velocity: torch.Tensor) -> torch.Tensor:
    """Distance (Å) of lateral offsets (..., 2) from an axis through their origin that rises 0.1 Å per layer while
    it moves by `velocity` (broadcast to offset's shape): an offset along the direction of motion is foreshortened
    by the axis's tilt, one across it is not."""
    speed = velocity.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    along = (offset * (velocity / speed)).sum(-1)
    across2 = (offset * offset).sum(-1) - along * along
    tilt2 = 1.0 / (1.0 + (speed.squeeze(-1) / lattice.Z_STEP_ANGSTROM) ** 2)  # cos^2 of the axis's angle from vertical
    return (across2.clamp(min=0) + along * along * tilt2).sqrt()


_STEEPEST_POLAR = 1.45
"""The largest polar angle (radians, about 83 degrees from the vertical) a corridor's direction may take."""


class _DirectionGrid:
    """The candidate directions above radial_from: offsets of the polar angle and of the azimuth (as arc on the
    sphere) from where the held paths pointed, by a third of direction_spread out to 7 such steps either way, and
    turn rates by a fifth of turn_rate_spread out to 12 such steps either way; with their log prior (Gaussian in
    the two angles, flat in the turn rate up to flat_turn_rate, `_turn_rate_cost`)."""

    def __init__(self, polar: torch.Tensor, arc: torch.Tensor, rate: torch.Tensor, log_prior: torch.Tensor):
        self.polar, self.arc, self.rate, self.log_prior = polar, arc, rate, log_prior

    @classmethod
    def of(cls, cfg: PlannerConfig) -> "_DirectionGrid":
        angle = torch.arange(-ANGLE_STEPS, ANGLE_STEPS + 1, dtype=torch.float32) * (cfg.direction_spread / 3)
        turn = torch.arange(-RATE_STEPS, RATE_STEPS + 1, dtype=torch.float32) * (cfg.turn_rate_spread / 5)
        polar, arc, rate = (t.flatten() for t in torch.meshgrid(angle, angle, turn, indexing="ij"))
        log_prior = -(polar ** 2 + arc ** 2) / (2 * cfg.direction_spread ** 2) - _turn_rate_cost(rate, cfg)
        return cls(polar, arc, rate, log_prior.unsqueeze(0))

    def centres(self, start: torch.Tensor, polar: torch.Tensor, azimuth: torch.Tensor,
                top: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Each candidate's centre and its move at every layer above `top` ((n, H, LAYERS - top, 2) each), from
        the centre `start` (n, 2) at `top`, for the held paths' direction (polar, azimuth; (n,) each). Each layer
        it moves towards its direction at that height, at most one lateral lattice step (in x plus y), as a path
        can."""
        offset_polar, arc, rate = (t.unsqueeze(0) for t in (self.polar, self.arc, self.rate))
        tilt = (polar.unsqueeze(1) + offset_polar).clamp(0.0, _STEEPEST_POLAR)
        heading = azimuth.unsqueeze(1) + arc / torch.sin(tilt).clamp(min=0.2)
        slope = torch.tan(tilt)
        limit = lattice.LATERAL_STEP_ANGSTROM
        centre = start.unsqueeze(1).expand(-1, tilt.shape[1], 2)
        centres, moves = [], []
        for k in range(top + 1, LAYERS + 1):
            turned = heading + rate * (k - top)
            target = (k * lattice.Z_STEP_ANGSTROM * slope).unsqueeze(-1) * torch.stack([torch.cos(turned),
                                                                                        torch.sin(turned)], dim=-1)
            move = target - centre
            l1 = move.abs().sum(dim=-1, keepdim=True)
            move = move * torch.clamp(limit / l1.clamp(min=1e-9), max=1.0)
            centre = centre + move
            centres.append(centre)
            moves.append(move)
        return torch.stack(centres, dim=2), torch.stack(moves, dim=2)


def _turn_rate_cost(rate: torch.Tensor, cfg: PlannerConfig) -> torch.Tensor:
    """The negative log prior of candidate turn rates: flat up to flat_turn_rate either way (but for the slower
    turn's faint preference) and falling off beyond it; a Gaussian of turn_rate_spread with flat_turn_rate 0."""
    if cfg.flat_turn_rate <= 0:
        return rate ** 2 / (2 * cfg.turn_rate_spread ** 2)
    beyond = (rate.abs() - cfg.flat_turn_rate).clamp(min=0)
    return (beyond ** 2 / (2 * (cfg.turn_rate_spread / FLAT_SHOULDER) ** 2)
            + SLOWER_TURN_PREFERENCE * (rate / cfg.turn_rate_spread) ** 2)


def evidence_of_transitions(transitions: torch.Tensor, size: torch.Tensor,
                            inherited: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The planner's evidence (trail, outcome, recorded) of real transitions (runs, n, 9) as a Q-agent packs them
    (replay.COLUMNS: s, a, r, s', terminal, lattice indices), each run's first `size` (runs,) of them: one row per
    episode (an episode starts where s is at the bonding point's height), the position and outcome of each s' at
    its layer; the episodes that start among a run's first `inherited` (runs,) transitions came from another tip."""
    runs, n = transitions.shape[:2]
    step = torch.arange(n).unsqueeze(0)
    valid = step < size.unsqueeze(1)
    successor = transitions[..., 5:8].long()
    start = valid & (transitions[..., 2] == 0)
    episode = torch.cumsum(start.long(), dim=1) - 1  # (runs, n); -1 before a run's first start
    kept = valid & (episode >= 0)
    count = torch.where(kept, episode + 1, 0).amax(dim=1) if n else torch.zeros(runs, dtype=torch.long)
    rows = int(count.max()) if runs else 0
    trail = torch.zeros(runs, rows, LAYERS + 1, 2, dtype=torch.int16)
    outcome = torch.zeros(runs, rows, LAYERS + 1, dtype=torch.int8)
    run = torch.arange(runs).unsqueeze(1).expand(runs, n)[kept]
    row, layer = episode[kept], successor[..., 2].clamp(0, LAYERS)[kept]
    trail[run, row, layer] = successor[..., :2][kept].to(torch.int16)
    broke = ((transitions[..., 8] > 0) & (transitions[..., 4] < 0))[kept]
    outcome[run, row, layer] = torch.where(broke, RUPTURED, HELD).to(torch.int8)
    theirs = (start & (step < inherited.unsqueeze(1))).sum(dim=1, keepdim=True)  # (runs, 1) inherited episodes
    j = torch.arange(rows).unsqueeze(0)
    recorded = torch.where(j < theirs, torch.tensor(INHERITED), j - theirs)
    recorded = torch.where(j < count.unsqueeze(1), recorded, torch.tensor(EMPTY))
    return trail, outcome, recorded


def _held_direction(position: torch.Tensor, outcome: torch.Tensor, weight: torch.Tensor, first: int) -> torch.Tensor:
    """(runs, 3) the unit direction from the bonding point in which the held paths pointed over some layers
    (position (runs, rows, layers, 2) Å, outcome (runs, rows, layers), from layer `first`): the mean of the
    directions of their held positions, each path weighed by its evidence weight; only the paths that held
    over the last of these layers. NaN for a run with no such path."""
    held = outcome == HELD
    through = held[:, :, -1:].float() * weight.unsqueeze(-1)  # (runs, rows, 1)
    z = (torch.arange(position.shape[2], dtype=torch.float32) + first) * lattice.Z_STEP_ANGSTROM
    point = torch.cat([position, z.view(1, 1, -1, 1).expand(*position.shape[:3], 1)], dim=-1)
    unit = point / point.norm(dim=-1, keepdim=True)
    total = (unit * (held.float() * through).unsqueeze(-1)).sum(dim=(1, 2))  # (runs, 3)
    length = total.norm(dim=1, keepdim=True)
    return torch.where(length > 0, total / length.clamp(min=1e-12), torch.tensor(float("nan")))


def _systematic(w: torch.Tensor, g: torch.Generator) -> torch.Tensor:
    """Systematic resampling of each row of weights (runs, m): m particle indices per run."""
    runs, m = w.shape
    cumulative = torch.cumsum(w / w.sum(dim=1, keepdim=True), dim=1)
    u = (torch.rand(runs, 1, generator=g) + torch.arange(m).unsqueeze(0)) / m
    return torch.searchsorted(cumulative, u).clamp(max=m - 1)


def _evidence_on_cells(trail, outcome, weight, cells):
    """(held, rupture) weights (runs, L+1, size, size): the heaviest evidence row of each outcome at each cell."""
    runs, rows = weight.shape
    layers, size = cells.shape[1], cells.shape[2]
    held = torch.zeros(runs, layers, size, size)
    rupture = torch.zeros(runs, layers, size, size)
    if rows == 0:
        return held, rupture
    origin = cells[:, :, 0, 0, :]  # (runs, L+1, 2): the window's first cell
    rel = trail.long() - origin.unsqueeze(1)  # (runs, rows, L+1, 2)
    inside = ((rel >= 0) & (rel < size)).all(dim=-1) & (outcome != 0)
    flat = (rel[..., 0].clamp(0, size - 1) * size + rel[..., 1].clamp(0, size - 1))
    layer_index = torch.arange(layers).view(1, 1, layers)
    target = (layer_index * size * size + flat).view(runs, -1)
    w = weight.unsqueeze(-1).expand(runs, rows, layers)
    for kind, out in ((HELD, held), (RUPTURED, rupture)):
        value = torch.where(inside & (outcome == kind), w, torch.tensor(0.0)).reshape(runs, -1)
        out.view(runs, -1).scatter_reduce_(1, target, value, reduce="amax")
    return held, rupture
