"""The Q-agent (learner.Agent) as its callers use it: acting, experience, training, batch membership, state."""

import pytest
import torch

from nanofab_cli.agent import Agent, AgentConfig, network, variant_config
from nanofab_cli.agent.learner import snapshot_network
from nanofab_cli.agent.config import VARIANTS

ORIGIN = torch.zeros(1, 3, dtype=torch.long)


def positions(runs: int, n: int = 1, seed: int = 0) -> torch.Tensor:
    """(runs, 3) lattice positions, different per run."""
    g = torch.Generator().manual_seed(seed)
    lateral = torch.randint(-5, 6, (runs, 2), generator=g)
    return torch.cat([lateral, torch.randint(0, 40, (runs, 1), generator=g)], dim=1)


def climb(agent: Agent, steps: int = 5, rupture_at_end: bool = True, mask: torch.Tensor | None = None) -> None:
    """`steps` transitions straight up from the origin for every run (the last a rupture), then the episode's end."""
    runs = agent.runs
    mask = torch.ones(runs, dtype=torch.bool) if mask is None else mask
    for k in range(steps):
        last = k == steps - 1
        s = torch.tensor([[0, 0, k]]).expand(runs, 3)
        s2 = torch.tensor([[0, 0, k + 1]]).expand(runs, 3)
        r = torch.full((runs,), -1.0 if last and rupture_at_end else 0.01)
        agent.observe(s, torch.zeros(runs, dtype=torch.long), r, s2, torch.full((runs,), last), mask)
    agent.end_episode()


def fast_config(**changes) -> AgentConfig:
    return AgentConfig(**{"steps_per_episode": 20, "max_train_steps": 60, "target_update_period": 20, **changes})


# -- acting -------------------------------------------------------------------------------------------


def test_act_gives_one_action_per_run_among_the_five():
    agent = Agent(AgentConfig(), runs=7, seed=1)
    actions = agent.act(positions(7))
    assert actions.shape == (7,) and actions.dtype == torch.long
    assert bool(((actions >= 0) & (actions < 5)).all())


def test_the_same_seed_gives_the_same_actions_and_another_seed_other_ones():
    where = positions(64, seed=2)
    a, b, c = (Agent(AgentConfig(), runs=64, seed=s) for s in (5, 5, 6))
    first = [a.act(where) for _ in range(3)]
    assert all(torch.equal(x, b.act(where)) for x in first)
    assert not all(torch.equal(x, c.act(where)) for x in first)


def test_runs_are_independent_networks():
    agent = Agent(AgentConfig(), runs=3, seed=0)
    assert agent.params.shape == (3, network.N_PARAMS)
    assert not torch.equal(agent.params[0], agent.params[1])


# -- experience and episodes ----------------------------------------------------------------------------


def test_observe_records_only_the_masked_runs_and_end_episode_counts_every_run():
    agent = Agent(AgentConfig(), runs=3)
    climb(agent, steps=4, mask=torch.tensor([True, False, True]))
    assert agent.experience.size.tolist() == [4, 0, 4]
    assert agent.episodes.tolist() == [1, 1, 1]
    climb(agent, steps=2)
    assert agent.experience.size.tolist() == [6, 2, 6]
    assert agent.episodes.tolist() == [2, 2, 2]


# -- training -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("episodes, steps", [(1, 200), (3, 600), (10, 2000), (12, 2000)])
def test_the_paper_schedule_gives_min_200k_2000_steps_after_episode_k(episodes, steps):
    assert AgentConfig().train_steps_after(episodes) == steps


def test_train_takes_the_scheduled_steps_and_counts_them_per_run():
    agent = Agent(fast_config(), runs=2)
    done = []
    for k in range(1, 5):
        climb(agent)
        done.append(agent.train())
    assert done == [20, 40, 60, 60]  # min(20 k, 60)
    assert agent.train_steps.tolist() == [180, 180]
    assert agent.adam_state["step"].tolist() == [180.0, 180.0]


def test_train_with_the_paper_schedule_takes_200_steps_after_the_first_episode():
    agent = Agent(AgentConfig(), runs=1)
    climb(agent)
    assert agent.train() == 200 and agent.train_steps.tolist() == [200]


def test_training_changes_the_network_and_is_the_same_for_the_same_seed():
    a, b = Agent(fast_config(), runs=2, seed=4), Agent(fast_config(), runs=2, seed=4)
    before = a.params.clone()
    for agent in (a, b):
        climb(agent)
        agent.train()
    assert not torch.equal(a.params, before)
    assert torch.equal(a.params, b.params)


def test_runs_that_have_had_different_episodes_do_not_train_together():
    agent = Agent(fast_config(), runs=2)
    climb(agent)
    agent.episodes[1] += 1
    with pytest.raises(ValueError, match="same number of episodes"):
        agent.train()


def test_every_variant_trains_with_its_own_configuration():
    for variant in VARIANTS:
        agent = Agent.create(variant, runs=2, seed=0, base=fast_config())
        assert agent.config == variant_config(variant, fast_config())
        climb(agent)
        assert agent.train() == 20
    assert Agent.create("baseline", runs=1).config.model_fraction == 0.0
    assert Agent.create("baseline", runs=1).config.T_train == AgentConfig().T_act
    with pytest.raises(ValueError, match="unknown agent variant"):
        Agent.create("greedy", runs=1)


def test_create_of_the_default_variant_is_the_papers_agent():
    assert torch.equal(Agent.create("both", runs=2, seed=3).params, Agent(AgentConfig(), runs=2, seed=3).params)


# -- batch membership -------------------------------------------------------------------------------------


def test_select_keeps_the_given_runs_in_that_order():
    agent = Agent(fast_config(), runs=4, seed=0)
    for run in range(4):
        climb(agent, steps=run + 1, mask=torch.arange(4) == run)  # run i records i + 1 transitions
    agent.train()
    params, target, sizes = agent.params.clone(), agent.target_params.clone(), agent.experience.size.clone()
    moment = agent.adam_state["exp_avg"].clone()
    rows = torch.tensor([3, 1])
    agent.select(rows)
    assert agent.runs == 2
    assert torch.equal(agent.params, params[rows]) and torch.equal(agent.target_params, target[rows])
    assert torch.equal(agent.adam_state["exp_avg"], moment[rows])
    assert agent.experience.size.tolist() == sizes[rows].tolist() == [4, 2]
    assert agent.episodes.shape == agent.train_steps.shape == (2,)


def test_subset_gives_a_new_agent_of_those_runs_and_leaves_this_one_whole():
    agent = Agent(fast_config(), runs=3, seed=2)
    climb(agent)
    agent.train()
    before = agent.state_dict()
    part = agent.subset(torch.tensor([2]))
    assert part.runs == 1 and agent.runs == 3
    assert torch.equal(part.params[0], agent.params[2])
    assert torch.equal(agent.params, before["params"])
    assert part.snapshot(0) == agent.snapshot(2)


# -- state -----------------------------------------------------------------------------------------------


def test_a_state_round_trip_gives_identical_actions_and_training():
    agent = Agent(fast_config(), runs=3, seed=8)
    climb(agent)
    agent.train()
    copy = Agent.from_state_dict(agent.state_dict())
    where = positions(3, seed=1)
    for _ in range(5):
        assert torch.equal(agent.act(where), copy.act(where))
    for a in (agent, copy):
        climb(a)
        a.train()
    assert torch.equal(agent.params, copy.params)
    assert torch.equal(agent.act(where), copy.act(where))


def test_load_state_dict_returns_to_the_saved_state():
    agent = Agent(fast_config(), runs=1, seed=1)
    climb(agent)
    agent.train()
    saved = agent.state_dict()
    first = [agent.act(ORIGIN) for _ in range(6)]
    climb(agent)
    agent.train()
    agent.load_state_dict(saved)
    assert [agent.act(ORIGIN) for _ in range(6)] == first
    assert agent.experience.size.tolist() == [5] and agent.episodes.tolist() == [1]


def test_state_dict_is_tensors_and_plain_values_only():
    state = Agent(AgentConfig(), runs=1).state_dict()

    def plain(value):
        if isinstance(value, dict):
            return all(isinstance(k, str) and plain(v) for k, v in value.items())
        return isinstance(value, (torch.Tensor, int, float, bool, str))

    assert plain(state)


def test_reseed_restarts_the_random_generator():
    a, b = Agent(AgentConfig(), runs=16, seed=1), Agent(AgentConfig(), runs=16, seed=1)
    where = positions(16)
    a.act(where)
    a.reseed(9)
    b.reseed(9)
    assert torch.equal(a.act(where), b.act(where))


def test_mark_inherited_marks_every_transition_recorded_so_far():
    agent = Agent(AgentConfig(), runs=2)
    climb(agent, steps=3)
    agent.mark_inherited()
    climb(agent, steps=2)
    assert agent.experience.inherited.tolist() == [3, 3]
    assert agent.experience.size.tolist() == [5, 5]


def test_snapshot_is_the_runs_live_network_and_its_input_scale_as_plain_numbers():
    agent = Agent(AgentConfig(input_scale_per_angstrom=2.5), runs=2, seed=0)
    snapshot = agent.snapshot(1)
    assert isinstance(snapshot, list) and len(snapshot) == network.N_PARAMS + 1
    assert all(isinstance(v, float) for v in snapshot)
    assert torch.equal(torch.tensor(snapshot[:-1]), agent.params[1]) and snapshot[-1] == 2.5
    params, scale = snapshot_network(snapshot)
    assert torch.equal(params, agent.params[1]) and scale == 2.5
    # a snapshot written before snapshots named their scale holds the weights alone, seen in 1/3 Å
    assert snapshot_network(snapshot[:-1])[1] == 3.0
    with pytest.raises(ValueError, match="expected"):
        snapshot_network(snapshot + [1.0])


def test_model_based_defaults_to_the_papers_units_and_target_and_a_given_setting_wins():
    model_based = Agent.create("model-based", runs=1).config
    assert (model_based.input_scale_per_angstrom, model_based.bounded_target) == (1.0, False)
    assert (model_based.model_fraction, model_based.T_train) == (AgentConfig().model_fraction, AgentConfig().T_act)
    for variant in ("both", "rupture-avoidance", "baseline"):  # ours, chosen on both
        config = Agent.create(variant, runs=1).config
        assert (config.input_scale_per_angstrom, config.bounded_target) == (3.0, True), variant
    given = Agent.create("model-based", runs=1, options={"bounded_target": True}).config
    assert (given.input_scale_per_angstrom, given.bounded_target) == (1.0, True)


def test_options_set_fields_of_the_configuration_and_an_unknown_one_is_refused_by_name():
    agent = Agent.create("both", runs=1, options={"bounded_target": False, "gamma": 0.9})
    assert agent.config.bounded_target is False and agent.config.gamma == 0.9
    assert agent.config.T_train == AgentConfig().T_train  # the variant's own settings still apply
    with pytest.raises(ValueError, match="bounded_targt: not a setting of the q-network agent"):
        Agent.create("both", runs=1, options={"bounded_targt": False})
