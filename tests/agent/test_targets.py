import math

import torch

from nanofab_cli.agent.targets import boltzmann, expected_sarsa_target, return_bounds


def test_negative_temperature_weights_the_lowest_q_most():
    q = torch.tensor([[0.0, 1.0]])
    p = boltzmann(q, -0.5)
    assert p[0, 0] > p[0, 1]
    assert torch.allclose(p.sum(-1), torch.ones(1))


def test_expected_sarsa_target_by_hand_with_negative_temperature():
    # Two actions, T_train = -0.5: weights exp(-2 Q_live) / sum -> Q_live = (0, 1) gives
    # pi = (1, e^-2) / (1 + e^-2). Q_target = (0.5, -1). target = r + gamma * sum pi Q_target.
    q_live = torch.tensor([[0.0, 1.0]])
    q_target = torch.tensor([[0.5, -1.0]])
    w0, w1 = 1.0, math.exp(-2.0)
    expected = 0.01 + 0.9 * (w0 * 0.5 + w1 * -1.0) / (w0 + w1)
    y = expected_sarsa_target(torch.tensor([0.01]), torch.tensor([False]), q_live, q_target, 0.9, -0.5)
    assert y.item() == pytest_approx(expected)


def test_target_is_the_reward_alone_at_a_terminal_successor():
    y = expected_sarsa_target(
        torch.tensor([-1.0, 1.0]), torch.tensor([True, True]), torch.ones(2, 5), torch.full((2, 5), 7.0), 0.97, -0.1
    )
    assert y.tolist() == [-1.0, 1.0]


def test_positive_temperature_target_leans_to_the_best_action():
    q = torch.tensor([[0.0, 0.1]])
    y_pos = expected_sarsa_target(torch.zeros(1), torch.tensor([False]), q, q, 1.0, 0.004)
    y_neg = expected_sarsa_target(torch.zeros(1), torch.tensor([False]), q, q, 1.0, -0.1)
    assert y_pos.item() > 0.099
    assert y_neg.item() < 0.05


def pytest_approx(x):
    import pytest

    return pytest.approx(x, rel=1e-6)


def test_bounded_target_is_clipped_to_the_returns_the_task_can_give():
    low, high = return_bounds(0.97, 0.01, -1.0, 1.0)
    assert low == -1.0 and abs(high - (1.0 + 0.01 / 0.03)) < 1e-12
    # A diverged target network (Q far below -1) must not pull the target below the worst return.
    q_live = torch.tensor([[0.0, -50.0, 0.0, 0.0, 0.0]])
    q_target = torch.tensor([[-100.0, -130.0, -90.0, -120.0, -110.0]])
    reward, terminal = torch.tensor([0.01]), torch.tensor([False])
    unbounded = expected_sarsa_target(reward, terminal, q_live, q_target, 0.97, -0.1)
    bounded = expected_sarsa_target(reward, terminal, q_live, q_target, 0.97, -0.1, bounds=(low, high))
    assert unbounded.item() < -100 and bounded.item() == -1.0
    # Inside the range nothing changes, and terminal targets are the reward.
    q = torch.tensor([[0.1, 0.2, 0.3, 0.0, -0.2]])
    assert torch.equal(expected_sarsa_target(reward, terminal, q, q, 0.97, -0.1, bounds=(low, high)),
                       expected_sarsa_target(reward, terminal, q, q, 0.97, -0.1))
    assert expected_sarsa_target(torch.tensor([1.0]), torch.tensor([True]), q, q, 0.97, -0.1, bounds=(low, high)) == 1.0


def test_the_paper_target_is_kept_when_bounded_target_is_off():
    from nanofab_cli.agent import Agent, AgentConfig
    from nanofab_cli.agent.replay import Batch

    batch = Batch(s=torch.zeros(1, 4, 3), a=torch.zeros(1, 4, dtype=torch.long), r=torch.full((1, 4), -5.0),
                  s2=torch.zeros(1, 4, 3), terminal=torch.ones(1, 4, dtype=torch.bool))
    bounded, paper = Agent(AgentConfig(), 1, seed=0), Agent(AgentConfig(bounded_target=False), 1, seed=0)
    q = paper.q_values(torch.zeros(1, 1, 3))[0, 0, 0]
    # A terminal reward of -5 lies outside the returns of the task: clipped to -1 only when bounded.
    assert torch.allclose(bounded.training_step(batch), q - (-1.0))
    assert torch.allclose(paper.training_step(batch), q - (-5.0))
