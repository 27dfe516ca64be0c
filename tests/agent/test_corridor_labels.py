"""AgentConfig.corridor_labels: the environment model labels successors by the corridor planner's belief as well.

The belief is the planner's own, drawn from the Q-agent's real episodes (`evidence_of_transitions`), so these tests
check that the episodes it is given are the ones a planner would have recorded itself, that its chance is the one the
report draws, and that the model takes its labels only where nothing was seen.
"""

import numpy as np
import pytest
import torch

from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.agent import Agent, lattice
from nanofab_cli.agent.config import OPTIONS
from nanofab_cli.agent.corridor_planner import CorridorPlanner, evidence_of_transitions
from nanofab_cli.agent.dyna import model_samples
from nanofab_cli.agent.planner_config import EMPTY, INHERITED, PlannerConfig
from nanofab_cli.benchmark.environment import LiftingEnvironment
from nanofab_cli.report.belief import hold_probabilities
from tests.agent.test_dyna import straight_up_experience


def _episodes_with_both(runs, episodes, seed=0):
    """`episodes` episodes of a Q-agent on the built-in tip (several runs, which end at other steps), and a
    corridor planner that observed the very same steps."""
    env = LiftingEnvironment(TipBatch.of(SimulatedTip(None, strength=0.8), runs))
    agent = Agent.create("both", runs, seed=seed)
    planner = CorridorPlanner(PlannerConfig(particles=16, predictive_corridors=0), runs, seed=seed)
    for _ in range(episodes):
        position = env.reset()
        while bool(env.in_episode.any()):
            action = agent.act(position)
            step = env.step(action)
            for learner in (agent, planner):
                learner.observe(position, action, step.reward, step.position, step.terminal, step.moved)
            position = step.position
        agent.end_episode()
        planner.end_episode()
    return agent, planner


def test_the_episodes_of_a_q_agents_experience_are_the_ones_a_planner_records_itself():
    agent, planner = _episodes_with_both(runs=3, episodes=4)
    e = agent.experience
    trail, outcome, recorded = evidence_of_transitions(e.data, e.size, e.inherited)
    assert torch.equal(outcome, planner.outcome)
    assert torch.equal(trail, planner.trail)
    assert torch.equal(recorded, planner.recorded)
    assert (outcome == -1).any()  # some of them ruptured: the evidence holds both outcomes


def test_another_tips_episodes_are_inherited_and_a_run_with_fewer_has_empty_rows():
    agent, _ = _episodes_with_both(runs=2, episodes=3)
    e = agent.experience
    first_episode = int((e.data[0, 1:e.size[0], 2] == 0).nonzero()[0]) + 1  # where run 0's second episode starts
    inherited = torch.tensor([first_episode, 0])
    size = e.size.clone()
    size[1] = int((e.data[1, 1:, 2] == 0).nonzero()[0]) + 1  # run 1: its first episode only
    _, outcome, recorded = evidence_of_transitions(e.data, size, inherited)
    assert recorded.tolist() == [[INHERITED, 0, 1], [0, EMPTY, EMPTY]]
    assert not outcome[1, 1:].any()


def test_the_chance_the_model_labels_by_is_the_one_the_report_draws():
    agent, _ = _episodes_with_both(runs=1, episodes=3, seed=2)
    e = agent.experience
    belief = CorridorPlanner.of_transitions(PlannerConfig(particles=64, predictive_corridors=8), e.data, e.size,
                                            e.inherited, seed=5)
    span = torch.arange(-6, 7)
    layers = torch.tensor([5, 20, 35, 49, 50, 70, 120])  # below radial_from (predictive) and above (drawn)
    index = torch.stack(torch.meshgrid(span, span, layers, indexing="ij"), dim=-1).reshape(1, -1, 3)
    chance = belief.hold_chance(index)[0].numpy()
    positions = index[0].double().numpy() * np.array(lattice.STEP_ANGSTROM)
    drawn = hold_probabilities([belief.snapshot(0)], positions)[0]
    assert np.allclose(chance, drawn, atol=2e-3)
    assert chance.max() > 0.5 > chance.min()


def test_the_model_labels_a_rupture_where_breaks_says_and_nowhere_else_changes():
    known = straight_up_experience(5).known_positions()
    paper = model_samples(known, 5000, 4, torch.Generator().manual_seed(1))
    s, a, r, s2, terminal = model_samples(known, 5000, 4, torch.Generator().manual_seed(1),
                                          breaks=lambda index, keys: index[..., 0] > 0)
    believed = s2[..., 0] > 0
    assert believed.any() and (~believed).any()
    assert (r[believed] == -1.0).all() and terminal[believed].all()
    assert torch.equal(r[~believed], paper[2][~believed]) and torch.equal(s, paper[0])


def test_an_agents_believed_breaks_spare_every_position_an_episode_held_or_lifted_at():
    agent, _ = _episodes_with_both(runs=2, episodes=5, seed=1)
    known = agent.experience.known_positions()
    breaks = agent.believed_breaks(known)
    row = torch.repeat_interleave(torch.arange(2), known.visited_count)
    visited = lattice.with_row(known.visited, row)
    _, index = lattice.split_key(visited)
    per_run = [index[row == k] for k in range(2)]
    n = min(len(p) for p in per_run)
    index, keys = torch.stack([p[:n] for p in per_run]), torch.stack([visited[row == k][:n] for k in range(2)])
    assert not breaks(index, keys).any()
    # Off the held paths, far out at the bonding point's height, the belief says the bond breaks.
    far = torch.tensor([[[30, 30, 10]], [[-30, 30, 10]]])
    assert breaks(far, lattice.key(far, torch.arange(2).view(2, 1))).all()


@pytest.mark.parametrize("variant, taken", [("model-based", True), ("both", True), ("baseline", False),
                                            ("rupture-avoidance", False)])
def test_only_a_variant_with_an_environment_model_takes_corridor_labels(variant, taken):
    if taken:
        assert OPTIONS.parse(variant, {"corridor_labels": "true"}) == {"corridor_labels": True}
        assert Agent.create(variant, 1, options={"corridor_labels": True}).config.corridor_labels
    else:
        with pytest.raises(ValueError, match="corridor_labels: the .* variant has no environment model"):
            OPTIONS.parse(variant, {"corridor_labels": "true"})
    assert not Agent.create(variant, 1).config.corridor_labels  # the paper's model is every variant's default


def test_a_run_with_corridor_labels_is_planned_with_the_belief_it_draws():
    from nanofab_cli.agent import planner_config, q_memory

    paper = q_memory.estimate("model-based", 150)
    labelled = q_memory.estimate("model-based", 150, {"corridor_labels": True})
    assert labelled == paper + planner_config.bytes_per_run("plan", 150)
