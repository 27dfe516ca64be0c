"""The corridor planner (agent/corridor_planner.py): its evidence, its weighting of it, its plan, its profile."""

import math

import numpy as np
import pytest
import torch

from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.agent import corridor_profile, planner_config
from nanofab_cli.agent.corridor_planner import HELD, RUPTURED, CorridorPlanner, _predictive_hold
from nanofab_cli.agent.planner_config import LAYERS, PlannerConfig
from nanofab_cli.benchmark.environment import LiftingEnvironment
from nanofab_cli.benchmark.runner import run_episode, simulate_variant
from nanofab_cli.field_checks import SchemaError

SMALL = {"particles": 64}
RADIAL = PlannerConfig().radial_layer
"""The layer of radial_from (50, at 5 Å): the bonding region is below it, the search above."""


def small(runs=2, seed=0, **options):
    return CorridorPlanner.create("plan", runs, seed=seed, options={**SMALL, **options})


def test_every_step_of_an_episode_is_kept_as_evidence_where_it_was():
    agent = small(runs=2)
    environment = LiftingEnvironment(TipBatch.of(SimulatedTip(), 2))
    episode = run_episode(environment, agent)
    agent.end_episode()
    for row in range(2):
        length = int(episode.lengths[row])
        path = episode.trajectory[row, : length + 1]
        layers = path[1:, 2]
        assert torch.equal(agent.trail[row, 0, layers].long(), path[1:, :2])
        outcome = agent.outcome[row, 0]
        expected = torch.zeros(LAYERS + 1, dtype=torch.int8)
        expected[layers] = HELD
        if bool(episode.rupture[row]):
            expected[layers[-1]] = RUPTURED
        assert torch.equal(outcome, expected)
    assert agent.recorded.tolist() == [[0], [0]]


def test_older_evidence_weighs_less_and_another_tips_evidence_fades_with_this_tips_episodes():
    agent = small(runs=2, memory=0.5, inherited_weight=0.2)
    agent.recorded = torch.tensor([[-1, 0, 1, 2, -2], [-1, -1, -2, -2, -2]])
    # Run 0 has lifted 3 episodes with this tip; run 1 was just handed another tip's memory.
    agent.episodes = torch.tensor([3, 0])
    assert agent.evidence_weight().tolist() == [[pytest.approx(0.2 * 0.5**3), 0.25, 0.5, 1.0, 0.0],
                                                [pytest.approx(0.2), pytest.approx(0.2), 0.0, 0.0, 0.0]]


def test_a_pretrained_memory_becomes_inherited_evidence_and_the_count_restarts():
    agent = small(runs=1)
    environment = LiftingEnvironment(TipBatch.of(SimulatedTip(), 1))
    for _ in range(2):
        run_episode(environment, agent)
        agent.end_episode()
    agent.mark_inherited()
    assert agent.recorded.tolist() == [[-1, -1]] and agent.episodes.tolist() == [0]


def test_the_plan_avoids_where_the_bond_just_broke_and_keeps_to_where_it_held():
    agent = small(runs=1)
    # One episode straight up: held to layer 20, broke at layer 21.
    agent.trail = torch.zeros(1, 1, LAYERS + 1, 2, dtype=torch.int16)
    agent.outcome = torch.zeros(1, 1, LAYERS + 1, dtype=torch.int8)
    agent.outcome[0, 0, 1:21] = HELD
    agent.outcome[0, 0, 21] = RUPTURED
    agent.recorded = torch.tensor([[0]])
    agent.episodes = torch.tensor([1])
    # Whatever corridor it draws, straight up from layer 20 leads where it broke.
    for seed in range(5):
        agent.reseed(seed)
        agent.train()
        assert int(agent.act(torch.tensor([[0, 0, 20]]))[0]) != 0
    # A corridor drawn straight up with a wide radius: the plan climbs the held column, which it trusts more.
    agent.corridor = torch.zeros(1, LAYERS + 1, 3)
    agent.corridor[..., 2] = 3.0
    agent.predictive = None  # the plan on this corridor alone
    agent._policy = None
    assert [int(agent.act(torch.tensor([[0, 0, k]]))[0]) for k in range(0, 19)] == [0] * 19


def test_below_radial_from_the_plan_keeps_to_the_held_path_rather_than_the_drawn_centre_beside_it():
    def plan_up_the_held_column(**options):
        agent = small(runs=1, **options)
        _with_path(agent, torch.zeros(LAYERS + 1, 2, dtype=torch.int16), held_to=45)  # straight up to 4.5 Å
        agent.corridor = torch.zeros(1, LAYERS + 1, 3)
        agent.corridor[..., 0] = 0.6  # the drawn centre two lattice steps beside the held column
        agent.corridor[..., 2] = 1.0
        agent.predictive = None  # the plan on this corridor alone
        agent._policy = None
        return [int(agent.act(torch.tensor([[0, 0, k]]))[0]) for k in range(0, 40)] == [0] * 40

    assert plan_up_the_held_column()  # the default lower_centre_pull
    assert not plan_up_the_held_column(lower_centre_pull=PlannerConfig().centre_pull)


def test_a_position_off_the_plans_window_is_led_back_towards_the_drawn_centre():
    agent = small(runs=1, window=2)
    agent.corridor = torch.zeros(1, LAYERS + 1, 3)
    agent.corridor[..., 2] = 1.0
    agent.predictive = None  # the plan on this corridor alone
    agent._policy = None
    actions = agent.act(torch.tensor([[10, 0, 30]])), agent.act(torch.tensor([[0, -10, 30]]))
    assert [int(a[0]) for a in actions] == [2, 3]  # up-x, up+y


def test_the_drawn_corridor_explains_the_evidence():
    # A tip turned 90 degrees heads towards +x, -y (the built-in one heads towards -x, -y).
    tip = SimulatedTip(turn_degrees=90.0)
    agent = small(runs=1, particles=256)
    environment = LiftingEnvironment(TipBatch.of(tip, 1))
    for _ in range(12):
        episode = run_episode(environment, agent)
        agent.end_episode()
        if bool(episode.success[0]):
            break
        agent.train()
    held = agent.outcome[0] == HELD
    # Held positions are weighed up to radial_from (layer 50); above it the draws search among the directions
    # the ruptures have not excluded.
    reached = min(int(held.any(dim=0).nonzero().max()), PlannerConfig().radial_layer)
    centre = agent.corridor[0, reached, :2]
    assert float(centre[0]) > 0 and float(centre[1]) < 0


def _radial_path(layers, polar=math.radians(47.0), azimuth=math.radians(-135.0)):
    """Lateral lattice indices (layers + 1, 2) of a path leaving the bonding point in one direction, as near as the
    lattice lets it (z = 0.1 Å a layer, a lateral step 0.3 Å)."""
    z = torch.arange(layers + 1, dtype=torch.float64) * 0.1
    lateral = z * math.tan(polar)
    return torch.stack([torch.round(lateral * math.cos(azimuth) / 0.3),
                        torch.round(lateral * math.sin(azimuth) / 0.3)], dim=1).to(torch.int16)


def _with_path(agent, path, held_to, ruptured_at=None):
    """Give the (one-run) agent one episode of evidence along `path`: held to layer held_to, then a rupture."""
    agent.trail = torch.zeros(1, 1, LAYERS + 1, 2, dtype=torch.int16)
    agent.trail[0, 0, : len(path)] = path
    agent.outcome = torch.zeros(1, 1, LAYERS + 1, dtype=torch.int8)
    agent.outcome[0, 0, 1: held_to + 1] = HELD
    if ruptured_at is not None:
        agent.outcome[0, 0, ruptured_at] = RUPTURED
    agent.recorded = torch.tensor([[0]])
    agent.episodes = torch.tensor([1])


def _direction(centre, layer):
    x, y = float(centre[layer, 0]), float(centre[layer, 1])
    return math.atan2(math.hypot(x, y), layer * 0.1), math.atan2(y, x)


def test_above_the_bonding_region_a_drawn_corridor_keeps_its_direction_from_the_bonding_point():
    calm = {"turn_rate_spread": 1e-6, "turn_rate_noise": 1e-6, "direction_spread": 1e-6}
    radial = small(runs=1, **calm)
    by_heading = small(runs=1, radial_from=20.0, **calm)  # never: heading and speed wander all the way up
    for agent in (radial, by_heading):
        _with_path(agent, _radial_path(RADIAL), held_to=RADIAL)
        agent.train()
    # Once it has left the drawn centre at radial_from for the direction the held path pointed (47°, -135°), it
    # keeps that direction.
    for layer in (80, 110, LAYERS):
        polar, azimuth = _direction(radial.corridor[0], layer)
        assert abs(polar - math.radians(47.0)) < 0.03 and abs(azimuth - math.radians(-135.0)) < 0.03
    # The heading-and-speed corridor's lateral speed wanders, so its polar angle does not stay put.
    polar_changes = [abs(_direction(by_heading.corridor[0], layer)[0] - _direction(by_heading.corridor[0], RADIAL + 1)[0])
                     for layer in (80, 110, LAYERS)]
    assert max(polar_changes) > 0.02


def _probe(agent, layer, held=None):
    """Another episode along the drawn corridor that ruptured at `layer`; its lateral position (Å) there. With `held`
    (lattice positions up to some layer) it takes that path up to there, as the plan keeps to a held path."""
    path = torch.round(agent.corridor[0, :, :2] / 0.3).to(torch.int16)
    path[0] = 0
    if held is not None:
        path[: len(held)] = held
    trail = torch.zeros(1, 1, LAYERS + 1, 2, dtype=torch.int16)
    trail[0, 0, : layer + 1] = path[: layer + 1]
    outcome = torch.zeros(1, 1, LAYERS + 1, dtype=torch.int8)
    outcome[0, 0, 1:layer] = HELD
    outcome[0, 0, layer] = RUPTURED
    agent.trail = torch.cat([agent.trail, trail], dim=1)
    agent.outcome = torch.cat([agent.outcome, outcome], dim=1)
    agent.recorded = torch.cat([agent.recorded, agent.episodes.view(1, 1)], dim=1)
    agent.episodes += 1
    agent.train()
    return path[layer].float() * 0.3


def test_above_the_bonding_region_the_first_choice_goes_on_the_way_the_held_paths_pointed():
    for azimuth in (-135.0, 20.0, 100.0):
        agent = small(runs=1, seed=2, particles=256)
        path = _radial_path(LAYERS, azimuth=math.radians(azimuth))
        _with_path(agent, path, held_to=RADIAL)
        agent.train()
        for layer in (120, LAYERS):
            assert float((agent.corridor[0, layer, :2] - path[layer].float() * 0.3).norm()) < 0.5


def _probes(agent, count, layer=120):
    """The lateral positions (Å) of `count` successive probes that all rupture at `layer`, each keeping to the held
    radial path through the bonding region (so the search's prior stays put)."""
    held = _radial_path(LAYERS)[:RADIAL + 1]
    return [_probe(agent, layer, held=held) for _ in range(count)]


@pytest.mark.parametrize("flat_turn_rate", [PlannerConfig().flat_turn_rate, 0.0])
def test_above_the_bonding_region_each_rupture_moves_the_choice_to_a_direction_not_yet_tried(flat_turn_rate):
    agent = small(runs=1, seed=1, flat_turn_rate=flat_turn_rate)
    _with_path(agent, _radial_path(LAYERS), held_to=RADIAL)
    agent.train()
    # Each probe keeps to the held path through the bonding region, so that where the held paths pointed (the
    # search's prior) stays put and only the ruptures above it move the choice.
    probes = _probes(agent, 8)
    for i, later in enumerate(probes):
        for earlier in probes[:i]:
            # Each new choice passes the layer of the ruptures away from every earlier one (the directions within
            # band_radius of a rupture are excluded), so no direction is tried twice.
            assert float((later - earlier).norm()) > 1.0
    # The first where the held paths pointed, within a lattice step; under a Gaussian prior of the turn rate the
    # nearest next, their distance from it growing (the flat prior's sweep: the next test).
    straight = _radial_path(LAYERS)[120].float() * 0.3
    distance = [float((p - straight).norm()) for p in probes]
    assert distance[0] < 0.45
    if flat_turn_rate == 0.0:
        assert max(distance[:2]) < min(distance[4:])


def _probe_angles(agent, probes, layer=120):
    """(polar angles, azimuths), degrees, of `_probes`."""
    points = _probes(agent, probes, layer)
    z = layer * 0.1
    return ([math.degrees(math.atan2(float(p.norm()), z)) for p in points],
            [math.degrees(math.atan2(float(p[1]), float(p[0]))) for p in points])


def test_above_the_bonding_region_the_search_sweeps_the_bands_azimuth_before_other_polar_angles():
    flat, gaussian = small(runs=1, seed=1), small(runs=1, seed=1, flat_turn_rate=0.0)
    for agent in (flat, gaussian):
        _with_path(agent, _radial_path(LAYERS), held_to=RADIAL)  # pointed at 47°, -135°
        agent.train()
    polar, azimuth = _probe_angles(flat, 8)
    # Every turn rate up to flat_turn_rate is as likely: the first probes keep the held paths' polar angle and go
    # out along the band's azimuth, beyond 40° either way, a bent tip's opening being anywhere there ...
    assert max(abs(p - 47.0) for p in polar) < 1.0
    turned = [(a + 135.0 + 180.0) % 360.0 - 180.0 for a in azimuth]
    assert min(turned) < -40.0 and max(turned) > 40.0
    # ... starting where the held paths pointed (the slower turn wins a tie), and going out by turns.
    assert abs(turned[0]) < 3.0 and turned[1] * turned[2] < 0
    # Under a Gaussian prior of the turn rate, the search tries another polar angle near the held azimuth first.
    polar, azimuth = _probe_angles(gaussian, 8)
    turned = [(a + 135.0 + 180.0) % 360.0 - 180.0 for a in azimuth]
    assert max(abs(p - 47.0) for p in polar) > 2.0 and max(abs(t) for t in turned) < 40.0


def test_above_the_bonding_region_a_held_position_does_not_move_the_choice():
    path = _radial_path(LAYERS)
    drawn = []
    for held_to in (60, 119):
        agent = small(runs=1, seed=4)
        _with_path(agent, path, held_to=held_to)
        agent.train()
        drawn.append(agent.corridor.clone())
    assert torch.equal(drawn[0], drawn[1])
    below = small(runs=1, seed=4)
    _with_path(below, path, held_to=40)
    below.train()
    assert not torch.equal(below.corridor, drawn[0])  # held positions below it do


def _bent_path(rate, polar=math.radians(47.0), azimuth=math.radians(-135.0)):
    """Lateral lattice indices (LAYERS + 1, 2) of a path that leaves the bonding point as `_radial_path` does and
    whose azimuth turns by `rate` radians a layer above layer 50 (5 Å), as a bent tip's does."""
    z = torch.arange(LAYERS + 1, dtype=torch.float64) * 0.1
    azimuths = azimuth + rate * (torch.arange(LAYERS + 1, dtype=torch.float64) - RADIAL).clamp(min=0)
    lateral = z * math.tan(polar)
    return torch.stack([torch.round(lateral * torch.cos(azimuths) / 0.3),
                        torch.round(lateral * torch.sin(azimuths) / 0.3)], dim=1).to(torch.int16)


def _with_success(agent, lifted, inherited):
    """Give the (one-run) agent two episodes of evidence: a path held straight through the bonding region only,
    and `lifted`, held all the way up to the success height; then draw its corridor. `inherited`: the two came
    from another tip, as a pretrained memory handed to this one (which draws when it is marked inherited)."""
    agent.trail = torch.stack([_radial_path(LAYERS), lifted]).unsqueeze(0)
    agent.outcome = torch.zeros(1, 2, LAYERS + 1, dtype=torch.int8)
    agent.outcome[0, 0, 1:RADIAL + 1] = HELD
    agent.outcome[0, 1, 1:] = HELD
    agent.recorded = torch.tensor([[0, 1]])
    agent.episodes = torch.tensor([2])
    if inherited:
        agent.mark_inherited()
    else:
        agent.train()


@pytest.mark.parametrize("rate", [0.005, 0.01, -0.015])
@pytest.mark.parametrize("inherited", [True, False])
def test_above_the_bonding_region_the_search_goes_first_the_way_a_recent_path_lifted(rate, inherited):
    lifted = _bent_path(rate)
    follows, ignores = small(runs=1, seed=1), small(runs=1, seed=1, success_pull=0.0)
    for agent in (follows, ignores):
        _with_success(agent, lifted, inherited)
    for layer in (80, 110):
        at = lifted[layer].float() * 0.3
        # It keeps close to the path that lifted (another tip's too, at inherited_weight), well within the upper
        # band's opening, even where that path turned away from where the held paths pointed (the prior's
        # centre) ...
        assert float((follows.corridor[0, layer, :2] - at).norm()) < 1.2
    # ... which is where the search goes without the successful path's pull.
    assert float((ignores.corridor[0, 110, :2] - lifted[110].float() * 0.3).norm()) > 3.0


def test_a_rupture_on_the_way_a_path_lifted_moves_the_search_on():
    lifted = _bent_path(0.01)
    agent = small(runs=1, seed=1)
    _with_success(agent, lifted, inherited=True)
    # This tip ruptures in the upper band on the other tip's way: its own rupture outweighs the old success.
    first = _probe(agent, 110, held=lifted[:RADIAL + 1])
    assert float((first - lifted[110].float() * 0.3).norm()) < 1.0
    assert float((agent.corridor[0, 110, :2] - first).norm()) > 1.0


def test_above_the_bonding_region_the_search_goes_this_tips_way_not_another_tips():
    agent = small(runs=1, seed=2, particles=256)
    theirs, ours = _radial_path(LAYERS), _radial_path(LAYERS, azimuth=math.radians(-45.0))
    agent.trail = torch.stack([theirs, ours]).unsqueeze(0)
    agent.outcome = torch.zeros(1, 2, LAYERS + 1, dtype=torch.int8)
    agent.outcome[0, :, 1:RADIAL + 1] = HELD
    agent.recorded = torch.tensor([[planner_config.INHERITED, 0]])  # another tip's path, and this tip's own
    agent.episodes = torch.tensor([1])
    agent.train()
    # Where this tip's own held path pointed, not a mean with the other tip's (a turned tip's way is not the other's).
    for layer in (110, LAYERS):
        assert float((agent.corridor[0, layer, :2] - ours[layer].float() * 0.3).norm()) < 0.5


@pytest.mark.parametrize("seed", [0, 1])
def test_ruptures_of_this_tip_on_another_tips_way_outweigh_all_that_tips_evidence(seed):
    runs, theirs = 32, _radial_path(LAYERS)
    ruptured_at = (22, 25, 28)  # this tip ruptured three times where the other tip's path held
    contained = {}
    for floor in (0.0, PlannerConfig().inherited_floor):
        agent = small(runs=runs, seed=seed, inherited_floor=floor)
        rows = 3 + len(ruptured_at)
        agent.trail = theirs.expand(runs, rows, LAYERS + 1, 2).clone()
        agent.outcome = torch.zeros(runs, rows, LAYERS + 1, dtype=torch.int8)
        agent.outcome[:, :3, 1:RADIAL + 1] = HELD  # the other tip's three paths through the bonding region
        for i, layer in enumerate(ruptured_at):
            agent.outcome[:, 3 + i, 1:layer] = HELD
            agent.outcome[:, 3 + i, layer] = RUPTURED
        agent.recorded = torch.tensor([[planner_config.INHERITED] * 3 + list(range(len(ruptured_at)))]).expand(
            runs, rows).clone()
        agent.episodes = torch.full((runs,), len(ruptured_at))
        agent.train()
        distance = (agent.corridor[:, 40, :2] - theirs[40].float() * 0.3).norm(dim=1)
        contained[floor] = int((distance < agent.corridor[:, 40, 2]).sum())
    # Above the ruptures many drawn corridors leave the other tip's way (about half; the other tip's held positions
    # within bonding_radius speak of the plane of the bonding region there, not of the corridor, so this tip's held
    # positions there no longer push its corridor off that way either); without the floor nearly all keep to it,
    # because each of the other tip's held positions counted against a corridor that left it.
    assert contained[PlannerConfig().inherited_floor] < 2 * contained[0.0] / 3 and contained[0.0] > 3 * runs / 4


@pytest.mark.parametrize("radial_from", [0.01, 0.1, 13.9])
def test_a_search_from_any_height_draws_a_corridor_it_can_plan_along(radial_from):
    agent = small(runs=2, radial_from=radial_from)
    _with_path(agent, _radial_path(LAYERS), held_to=100, ruptured_at=101)
    agent.episodes = torch.tensor([1, 1])
    agent.trail, agent.outcome = agent.trail.expand(2, -1, -1, -1).clone(), agent.outcome.expand(2, -1, -1).clone()
    agent.recorded = agent.recorded.expand(2, -1).clone()
    agent.train()
    assert bool(torch.isfinite(agent.corridor).all())
    assert agent.act(torch.zeros(2, 3, dtype=torch.long)).shape == (2,)


def test_a_memory_saved_with_the_retired_settings_resumes_without_them():
    agent = small(runs=1)
    state = agent.state_dict()
    state["config"] = {**state["config"], "polar_rate_spread": 0.002, "direction_noise": 0.003}
    corridor_profile.ARRAYS.check_config(state["config"])
    resumed = CorridorPlanner.from_state_dict(state)
    assert resumed.config == agent.config
    with pytest.raises(SchemaError, match="polar_rate"):
        corridor_profile.ARRAYS.check_config({**state["config"], "polar_rate": 0.002})


def test_it_lifts_on_the_built_in_tip_in_every_one_of_four_runs_within_45_episodes():
    # On 80 runs its median is 7 episodes, its upper quartile 12 (README); a planner that lost its way fails here.
    result = simulate_variant("plan", TipBatch.of(SimulatedTip(), 4), max_episodes=45, seed=3)
    assert all(r.n is not None for r in result.runs)


def test_a_seed_gives_the_same_run():
    first = simulate_variant("plan", TipBatch.of(SimulatedTip(), 2), max_episodes=4, seed=5,
                             agent_options=SMALL)
    again = simulate_variant("plan", TipBatch.of(SimulatedTip(), 2), max_episodes=4, seed=5,
                             agent_options=SMALL)
    assert [r.ruptures for r in first.runs] == [r.ruptures for r in again.runs]


def test_settings_outside_their_ranges_are_refused_naming_them():
    with pytest.raises(ValueError, match="particles"):
        PlannerConfig(particles=1)
    with pytest.raises(ValueError, match="memory must lie in"):
        PlannerConfig(memory=0.0)
    with pytest.raises(ValueError, match="success_pull must be a number from 0"):
        PlannerConfig(success_pull=-0.5)
    with pytest.raises(ValueError, match="flat_turn_rate must be a number from 0"):
        PlannerConfig(flat_turn_rate=-0.01)
    with pytest.raises(ValueError, match="bounded_target: not a setting of the corridor planner"):
        CorridorPlanner.create("plan", 1, options={"bounded_target": True})


def test_the_profile_refuses_evidence_the_agent_could_not_have_recorded():
    arrays = corridor_profile.ARRAYS
    state = small(runs=1).state_dict()
    state["outcome"] = torch.zeros(1, 1, LAYERS + 1, dtype=torch.int8)
    state["trail"] = torch.zeros(1, 1, LAYERS + 1, 2, dtype=torch.int16)
    state["recorded"] = torch.tensor([[0]])
    evidence = arrays.arrays(state)[corridor_profile.EVIDENCE.name]
    arrays.check(corridor_profile.EVIDENCE.name, evidence)
    bad = dict(evidence, outcome=np.full((1, 1, LAYERS + 1), 3, dtype=np.int8))
    with pytest.raises(SchemaError, match="outcome"):
        arrays.check(corridor_profile.EVIDENCE.name, bad)
    twice = evidence["outcome"].copy()
    twice[0, 0, [5, 9]] = RUPTURED
    with pytest.raises(SchemaError, match="first rupture"):
        arrays.check(corridor_profile.EVIDENCE.name, dict(evidence, outcome=twice))
    with pytest.raises(SchemaError, match="particles"):
        arrays.check_config({"particles": 1})
    with pytest.raises(SchemaError, match="window"):
        arrays.check_config({"window": 2.5})
    with pytest.raises(SchemaError, match="finite"):
        arrays.check_snapshot("value_snapshot_params", [math.nan] * (3 * (LAYERS + 1)))


def test_a_snapshot_holds_the_drawn_and_the_predictive_corridors_and_the_profile_checks_their_layout():
    agent = small(runs=2, seed=5, predictive_corridors=8)
    agent._draw()
    snapshot = agent.snapshot(1)
    corridor = 3 * (LAYERS + 1)
    lower = PlannerConfig().radial_layer + 1
    assert snapshot[corridor: corridor + 2] == [8.0, float(lower)]
    assert np.allclose(snapshot[:corridor], agent.corridor[1].flatten().numpy(), atol=1e-4)
    planes = corridor + 2 + 3 * 8 * lower
    assert np.allclose(np.reshape(snapshot[corridor + 2:planes], (lower, 8, 3)), agent.predictive[1].numpy(), atol=1e-4)
    assert np.allclose(np.reshape(snapshot[planes:], (8, 3)), agent.planes[1].numpy(), atol=1e-4)
    assert planner_config.snapshot_planes(snapshot) == snapshot[planes:]
    arrays = corridor_profile.ARRAYS
    arrays.check_snapshot("value_snapshot_params", snapshot)
    arrays.check_snapshot("value_snapshot_params", snapshot[:planes])  # recorded before snapshots kept the planes
    assert planner_config.snapshot_planes(snapshot[:planes]) is None
    arrays.check_snapshot("value_snapshot_params", snapshot[:corridor])  # recorded before snapshots kept them
    no_radius = list(snapshot)
    no_radius[corridor + 2 + 3 * 8 * 7 + 2] = 0.0  # a predictive corridor's radius at layer 7
    for damaged, words in ((snapshot[:-3], "expected"), (no_radius, "radius"),
                           (snapshot[:corridor] + [8.5] + snapshot[corridor + 1:], "whole numbers")):
        with pytest.raises(SchemaError, match=words):
            arrays.check_snapshot("value_snapshot_params", damaged)
    without = small(runs=1, predictive_corridors=0)
    assert len(without.snapshot(0)) == corridor


def test_a_profile_shows_a_reader_this_tips_ruptures_in_angstrom_not_another_tips():
    evidence = {"trail": np.zeros((1, 2, LAYERS + 1, 2), dtype=np.int16),
                "outcome": np.zeros((1, 2, LAYERS + 1), dtype=np.int8), "recorded": np.array([[-1, 4]])}
    evidence["trail"][0, :, 30] = (-3, 2)
    evidence["outcome"][0, :, 30] = RUPTURED
    positions = corridor_profile.rupture_positions(evidence)
    assert positions.tolist() == [[pytest.approx(-0.9), pytest.approx(0.6), pytest.approx(3.0)]]


def test_its_memory_estimate_grows_with_the_episodes_and_the_particles():
    assert planner_config.bytes_per_run("plan", 150) > planner_config.bytes_per_run("plan", 10)
    assert planner_config.bytes_per_run("plan", 10, {"particles": 2000}) > planner_config.bytes_per_run("plan", 10)


def _centre_cells(agent):
    """The drawn centre's own lattice cell at every layer, as _log_hold takes cells (runs, layers, 1, 1, 2)."""
    return agent._centre_index()[:, :, None, None, :]


def test_below_radial_from_the_plan_weighs_each_position_by_the_mean_of_the_predictive_corridors():
    agent = small(runs=1)
    cfg = agent.config
    top = cfg.radial_layer
    agent.corridor = torch.zeros(1, LAYERS + 1, 3)
    agent.corridor[..., 2] = 1.0
    # Two predictive corridors straight up with radius 1 Å: one on the drawn centre, one 2 Å beside it.
    predictive = torch.zeros(1, top + 1, 2, 3)
    predictive[..., 2] = 1.0
    predictive[:, :, 1, 0] = 2.0
    agent.predictive = predictive
    agent.planes = None  # the bonding region weighed by the corridors too (its planes: the test below)
    hold = agent._log_hold(_centre_cells(agent)).exp()[0, :, 0, 0]
    inside = cfg.model_trust * torch.sigmoid(torch.tensor(1.0 / cfg.edge))
    outside = cfg.model_trust * torch.sigmoid(torch.tensor(-1.0 / cfg.edge))
    assert float(hold[10]) == pytest.approx(float(inside + outside) / 2, rel=1e-5)  # below radial_from: their mean
    assert float(hold[top + 10]) == pytest.approx(float(inside), rel=1e-5)  # above it: the drawn corridor's
    agent.predictive = None
    assert float(agent._log_hold(_centre_cells(agent)).exp()[0, 10, 0, 0]) == pytest.approx(float(inside), rel=1e-5)


def test_in_the_bonding_region_the_plan_weighs_each_position_by_the_mean_of_the_predictive_corridors_planes():
    agent = small(runs=1)
    cfg = agent.config
    agent.corridor = torch.zeros(1, LAYERS + 1, 3)
    agent.corridor[..., 2] = 1.0
    predictive = torch.zeros(1, cfg.radial_layer + 1, 2, 3)
    predictive[..., 2] = 1.0
    agent.predictive = predictive
    # Two planes of 35 degrees through 1.75 Å from the bonding point, rising towards +x and towards -x.
    tilt, offset = math.radians(35.0), 1.75
    agent.planes = torch.tensor([[[0.0, tilt, offset], [math.pi, tilt, offset]]])
    cells = _centre_cells(agent).clone()
    cells[..., 0] += 5  # 1.5 Å towards +x from the centre
    # Less the plan's pull to the drawn centre, 1.5 radii of it away (below radial_from, lower_centre_pull).
    hold = agent._log_hold(cells).exp()[0, :, 0, 0] / math.exp(-cfg.lower_centre_pull * 1.5 ** 2)

    def below(direction, layer):  # the chance under one plane at (1.5, 0) Å, layer's height, in plain arithmetic
        height = -math.sin(tilt) * 1.5 * math.cos(direction) + math.cos(tilt) * layer * 0.1
        return 1.0 / (1.0 + math.exp(-(offset - height) / cfg.edge))

    for layer in (5, 15, 25):  # within bonding_radius (3 Å) of the bonding point: the planes' mean
        expected = cfg.model_trust * (below(0.0, layer) + below(math.pi, layer)) / 2
        assert float(hold[layer]) == pytest.approx(expected, rel=1e-4)
    assert below(0.0, 25) > 0.99 and below(math.pi, 25) < 0.01  # at 2.5 Å: under the first plane only
    # Beyond it (1.5 Å aside at z = 2.9 Å is 3.26 Å away) the corridors' again.
    corridors = _predictive_hold(cells[:, :cfg.radial_layer + 1], predictive, cfg.edge)[0, :, 0, 0]
    assert float(hold[29]) == pytest.approx(cfg.model_trust * float(corridors[29]), rel=1e-4)
    # hold_chance (the environment model's labels, the report's figure) weighs them alike.
    index = torch.tensor([[[5, 0, 25], [5, 0, 29]]])
    assert agent.hold_chance(index)[0].tolist() == pytest.approx([float(hold[25]), float(hold[29])], rel=1e-4)


@pytest.mark.parametrize("azimuth", [0.0, 2.0, -2.5])
def test_the_bonding_regions_evidence_tells_the_planes_which_way_the_corridor_heads(azimuth):
    """A rupture close to the bonding point says the corridor heads away from it; a path that held far out to one
    side low down says it heads that way. The predictive corridors' planes then point so; without a bonding region
    the planner keeps none."""
    direction = torch.tensor([math.cos(azimuth), math.sin(azimuth)])

    def path(lateral_per_layer, layers):  # lateral lattice indices of a straight path in `azimuth`
        k = torch.arange(LAYERS + 1, dtype=torch.float64).clamp(max=layers)
        return torch.round(k.unsqueeze(1) * lateral_per_layer * direction.double() / 0.3).to(torch.int16)

    def planes_after(held_to, ruptured, lateral_per_layer, **options):
        agent = small(runs=4, seed=1, particles=256, predictive_corridors=64, **options)
        agent.trail = path(lateral_per_layer, held_to).expand(4, 1, LAYERS + 1, 2).clone()
        agent.outcome = torch.zeros(4, 1, LAYERS + 1, dtype=torch.int8)
        agent.outcome[:, 0, 1:held_to + 1] = HELD
        if ruptured:
            agent.outcome[:, 0, held_to] = RUPTURED
        agent.recorded = torch.zeros(4, 1, dtype=torch.long)
        agent.episodes = torch.ones(4, dtype=torch.long)
        agent.train()
        return agent.planes

    def towards(planes):  # the mean cosine between the planes' directions and the path's
        return float(torch.cos(planes[..., 0] - azimuth).mean())

    # Out at 0.2 Å a layer and broken at z = 1.2 Å (2.7 Å from the bonding point): the corridor heads elsewhere.
    assert towards(planes_after(12, True, 0.2)) < -0.3
    # Out at 0.1 Å a layer and held to z = 2.1 Å (2.97 Å from the bonding point, all of it within the bonding
    # region), higher than the bond holds straight above the bonding point: it heads that way.
    assert towards(planes_after(21, False, 0.1)) > 0.4
    assert planes_after(12, True, 0.2, bonding_radius=0.0) is None


def _lifted(episodes, **options):
    agent = small(runs=2, seed=4, **options)
    environment = LiftingEnvironment(TipBatch.of(SimulatedTip(), 2))
    for _ in range(episodes):
        run_episode(environment, agent)
        agent.end_episode()
        agent.train()
    return agent


def test_its_predictive_corridors_are_drawn_from_the_belief_and_resume_from_the_profile():
    agent = _lifted(3)
    count, top = agent.config.predictive_corridors, agent.config.radial_layer
    assert agent.predictive.shape == (2, top + 1, count, 3)
    # They differ from one another where the evidence is thin, and start at the bonding point.
    assert float(agent.predictive[:, top, :, :2].std(dim=1).max()) > 0.05
    assert torch.equal(agent.predictive[:, 0, :, :2], torch.zeros(2, count, 2))
    # Through the profile's arrays and back (as lift resumes after SIGKILL): the same plan.
    arrays = corridor_profile.ARRAYS
    files = arrays.arrays(agent.state_dict())
    assert "predictive" in files[corridor_profile.BELIEF.name]
    resumed = CorridorPlanner.from_state_dict(arrays.state(files, agent.state_dict()["config"]))
    assert torch.equal(resumed._plan(), agent._plan())
    # A profile saved before them plans along the drawn corridor alone until its next draw (a different plan).
    files[corridor_profile.BELIEF.name].pop("predictive")
    older = CorridorPlanner.from_state_dict(arrays.state(files, agent.state_dict()["config"]))
    assert older.predictive is None and not torch.equal(older._plan(), agent._plan())
    older.train()
    assert older.predictive.shape == agent.predictive.shape
    flat = dict(files[corridor_profile.BELIEF.name], predictive=agent.predictive.clone())
    arrays.check(corridor_profile.BELIEF.name, flat)
    flat["predictive"][0, 3, 5, 2] = 0.0
    with pytest.raises(SchemaError, match="predictive"):
        arrays.check(corridor_profile.BELIEF.name, flat)
    # A run's own predictive corridors go with it when the batch is cut.
    part = agent.subset(torch.tensor([1]))
    assert torch.equal(part.predictive[0], agent.predictive[1])


def test_the_planes_of_the_bonding_region_resume_from_the_profile_and_a_profile_saved_before_them_plans_without():
    agent = _lifted(3)
    assert agent.planes.shape == (2, agent.config.predictive_corridors, 3)
    arrays = corridor_profile.ARRAYS
    files = arrays.arrays(agent.state_dict())
    assert torch.equal(files[corridor_profile.BELIEF.name]["planes"], agent.planes)
    resumed = CorridorPlanner.from_state_dict(arrays.state(files, agent.state_dict()["config"]))
    assert torch.equal(resumed.planes, agent.planes) and torch.equal(resumed._plan(), agent._plan())
    # Saved before them (or by a planner without a bonding region): the bonding region is weighed by the corridors
    # until the next draw, which draws the planes again.
    files[corridor_profile.BELIEF.name].pop("planes")
    older = CorridorPlanner.from_state_dict(arrays.state(files, agent.state_dict()["config"]))
    assert older.planes is None and not torch.equal(older._plan(), agent._plan())
    older.train()
    assert older.planes.shape == agent.planes.shape
    # A run's own planes go with it when the batch is cut; a planner told there is no bonding region keeps none.
    assert torch.equal(agent.subset(torch.tensor([1])).planes[0], agent.planes[1])
    flat = _lifted(1, bonding_radius=0.0)
    assert flat.planes is None and "planes" not in flat.state_dict()
    state = dict(agent.state_dict(), config={**agent.state_dict()["config"], "bonding_radius": 0.0})
    assert CorridorPlanner.from_state_dict(state).planes is None


@pytest.mark.parametrize("options, words", [
    ({"bonding_radius": -1.0}, "bonding_radius must be a number from 0"),
    ({"plane_tilt": 1.6}, "plane_tilt must be an angle in radians between 0 and pi/2"),
    ({"plane_tilt": 0.0}, "plane_tilt must be an angle"),
    ({"plane_offset": 0.0}, "plane_offset must be a positive number"),
    ({"plane_tilt_spread": -0.1}, "plane_tilt_spread must be a number from 0"),
    ({"plane_offset_spread": float("nan")}, "plane_offset_spread must be a number from 0"),
])
def test_the_bonding_regions_settings_are_checked(options, words):
    with pytest.raises(ValueError, match=words):
        planner_config.config_with(options)
    with pytest.raises(SchemaError, match=next(iter(options))):
        corridor_profile.ARRAYS.check_config(options)


def test_without_predictive_corridors_the_plan_follows_the_drawn_corridor_alone():
    agent = _lifted(3, predictive_corridors=0)
    assert agent.predictive is None and "predictive" not in agent.state_dict()  # one form of "none"
    plan = agent._plan()
    # The plan is the drawn corridor's: the same corridor weighed by predictive corridors plans otherwise.
    other = CorridorPlanner.from_state_dict(agent.state_dict())
    other.predictive = other.corridor[:, : PlannerConfig().radial_layer + 1, None, :].repeat(1, 1, 4, 1)
    other.predictive[..., :2] += 0.6
    assert not torch.equal(other._plan(), plan)
    # A memory saved with an empty array of them (before 2026-12-22's eighth session) resumes with none.
    state = agent.state_dict()
    state["predictive"] = torch.empty(agent.runs, PlannerConfig().radial_layer + 1, 0, 3)
    resumed = CorridorPlanner.from_state_dict(state)
    assert resumed.predictive is None and torch.equal(resumed._plan(), plan)


def test_the_predictive_corridors_setting_is_checked_and_counted():
    with pytest.raises(ValueError, match="predictive_corridors must be a whole number from 0 to 4096"):
        PlannerConfig(predictive_corridors=-1)
    with pytest.raises(SchemaError, match="predictive_corridors"):
        corridor_profile.ARRAYS.check_config({"predictive_corridors": 2.5})
    assert planner_config.bytes_per_run("plan", 10, {"predictive_corridors": 256}) > planner_config.bytes_per_run("plan", 10)
    assert (planner_config.bytes_per_run("plan", 10, {"predictive_corridors": 0})
            < planner_config.bytes_per_run("plan", 10))


def test_the_bonding_regions_planes_are_counted_in_a_runs_memory():
    assert (planner_config.bytes_per_run("plan", 10, {"bonding_radius": 0.0})
            < planner_config.bytes_per_run("plan", 10)
            < planner_config.bytes_per_run("plan", 10, {"bonding_radius": 4.0}))
