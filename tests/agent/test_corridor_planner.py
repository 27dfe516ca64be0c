"""The corridor planner (agent/corridor_planner.py): its evidence, its weighting of it, its plan, its profile."""

import math

import numpy as np
import pytest
import torch

from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.agent import corridor_profile, planner_config
from nanofab_cli.agent.corridor_planner import HELD, RUPTURED, CorridorPlanner
from nanofab_cli.agent.planner_config import LAYERS, PlannerConfig
from nanofab_cli.benchmark.environment import LiftingEnvironment
from nanofab_cli.benchmark.runner import run_episode, simulate_variant
from nanofab_cli.field_checks import SchemaError

SMALL = {"particles": 64}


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
    agent._policy = None
    assert [int(agent.act(torch.tensor([[0, 0, k]]))[0]) for k in range(0, 19)] == [0] * 19


def test_a_position_off_the_plans_window_is_led_back_towards_the_drawn_centre():
    agent = small(runs=1, window=2)
    agent.corridor = torch.zeros(1, LAYERS + 1, 3)
    agent.corridor[..., 2] = 1.0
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
    reached = held.any(dim=0).nonzero().max()
    centre = agent.corridor[0, int(reached), :2]
    assert float(centre[0]) > 0 and float(centre[1]) < 0


def test_it_lifts_on_the_built_in_tip_in_fewer_episodes_than_the_papers_agent_needs_at_the_median():
    # The paper's `both` needs a median of 21 episodes on this tip (README); 4 runs of 30 episodes here.
    result = simulate_variant("plan", TipBatch.of(SimulatedTip(), 4), max_episodes=30, seed=3)
    solved = sorted(r.n for r in result.runs if r.n is not None)
    assert len(solved) >= 2 and solved[len(solved) // 2 - 1] < 21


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
