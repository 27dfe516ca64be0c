import math

import torch

from nanofab_cli.agent.targets import boltzmann, expected_sarsa_target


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
