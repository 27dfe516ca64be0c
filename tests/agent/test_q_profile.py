"""The Q-agent's arrays in a profile (q_profile.ARRAYS): its state maps to them and back, and what they may hold."""

import numpy as np
import pytest
import torch

from nanofab_cli.agent import Agent, AgentConfig, network
from nanofab_cli.agent.q_profile import ARRAYS, EXPERIENCE, WEIGHTS, terminal_positions
from nanofab_cli.field_checks import SchemaError


def agent_with(transitions, inherited: int = 0) -> Agent:
    """An agent of one run that observed (s, a, r, s2, terminal) transitions; the first `inherited` from another tip."""
    agent = Agent(AgentConfig(), runs=1)
    for k, (s, a, r, s2, terminal) in enumerate(transitions):
        if k == inherited and inherited:
            agent.mark_inherited()
        agent.observe(torch.tensor([s]), torch.tensor([a]), torch.tensor([r]), torch.tensor([s2]),
                      torch.tensor([terminal]), torch.tensor([True]))
    agent.end_episode()
    return agent


def test_the_state_maps_to_the_two_files_and_back_exactly():
    agent = agent_with([((0, 0, 0), 1, 0.01, (1, 0, 1), False), ((1, 0, 1), 0, -1.0, (1, 0, 2), True)])
    state = agent.state_dict()
    arrays = ARRAYS.arrays(state)
    assert list(arrays) == [WEIGHTS.name, EXPERIENCE.name]
    assert [k for k in arrays[WEIGHTS.name] if k.startswith("live.")] == [f"live.{n}" for n, _ in network.LAYOUT]
    back = ARRAYS.state(arrays, ARRAYS.config(state))
    for key in ("params", "target_params", "episodes", "train_steps", "generator"):
        assert torch.equal(back[key], state[key]), key
    assert back["adam"].keys() == state["adam"].keys()
    assert set(back["experience"]) == set(state["experience"])  # the arrays for people are not read back
    for key, value in state["experience"].items():
        assert torch.equal(back["experience"][key], value), key
    assert ARRAYS.episodes_in_memory(state) == 1


def test_the_arrays_for_people_hold_this_tips_ruptures_and_successes_in_angstrom():
    agent = agent_with([((0, 0, 0), 0, -1.0, (0, 0, 1), True),  # inherited: another tip's rupture
                        ((0, 0, 0), 1, 0.01, (1, 0, 1), False),
                        ((1, 0, 1), 3, -1.0, (1, 1, 2), True),
                        ((0, 0, 139), 0, 1.0, (0, 0, 140), True)], inherited=1)
    experience = ARRAYS.arrays(agent.state_dict())[EXPERIENCE.name]
    np.testing.assert_allclose(experience["rupture_positions_angstrom"], [[0.3, 0.3, 0.2]], atol=1e-6)
    np.testing.assert_allclose(experience["success_positions_angstrom"], [[0.0, 0.0, 14.0]], atol=1e-5)
    ruptures, _ = terminal_positions({k: v for k, v in experience.items() if k != "inherited"})
    assert len(ruptures) == 2  # without the count of inherited transitions, every rupture is this tip's


def test_the_configuration_is_checked_field_by_field_with_the_field_inside_agent_config():
    ARRAYS.check_config({"T_act": 0.01})  # a missing field takes AgentConfig's default
    with pytest.raises(SchemaError) as unknown:
        ARRAYS.check_config({"T_foo": 1.0})
    assert unknown.value.field == "T_foo" and unknown.value.problem.startswith("not a setting of the agent")
    with pytest.raises(SchemaError, match="gamma: must lie in"):
        ARRAYS.check_config({"gamma": 1.0})
    with pytest.raises(SchemaError) as whole:
        ARRAYS.check_config({"T_train": 0.0})
    assert whole.value.field == "" and "T_train must not be 0" in whole.value.problem


def test_a_snapshot_must_be_the_networks_parameters_and_its_input_scale():
    ARRAYS.check_snapshot("x", [0.5] * network.N_PARAMS)  # written before snapshots named their scale
    ARRAYS.check_snapshot("x", [0.5] * network.N_PARAMS + [1.0])
    with pytest.raises(SchemaError, match="x: its last value, the input scale, must lie in"):
        ARRAYS.check_snapshot("x", [0.5] * network.N_PARAMS + [0.0])
    for values in ([0.5] * 10, [float("nan")] * network.N_PARAMS, ["a"] * network.N_PARAMS):
        with pytest.raises(SchemaError, match=f"x: must be the network.s {network.N_PARAMS} finite parameters and"):
            ARRAYS.check_snapshot("x", values)


def test_the_kinds_own_checks_name_the_field():
    arrays = ARRAYS.arrays(agent_with([((0, 0, 0), 1, 0.01, (1, 0, 1), False)]).state_dict())
    weights = dict(arrays[WEIGHTS.name])
    weights["adam.step"] = weights["adam.step"] + 1
    with pytest.raises(SchemaError, match="adam.step: .* differs from train_steps"):
        ARRAYS.check(WEIGHTS.name, weights)
    experience = dict(arrays[EXPERIENCE.name])
    experience["data"] = experience["data"].copy()
    experience["data"][0, 0, 3] = 5.0
    with pytest.raises(SchemaError, match="data: actions must be whole numbers from 0 to 4"):
        ARRAYS.check(EXPERIENCE.name, experience)
