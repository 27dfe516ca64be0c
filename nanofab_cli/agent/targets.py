"""The Boltzmann policy (paper Eq. 1) and the Expected-SARSA target (Eq. 2) with a target network."""

from __future__ import annotations

import torch


def boltzmann(q: torch.Tensor, temperature: float) -> torch.Tensor:
    """pi(s, a; T) = exp(Q/T) / sum exp(Q/T) over the last axis. T < 0 weights the *lowest* Q most."""
    if q.dim() == 3:
        # torch's softmax over a last axis of 5 is slow for many rows; over the middle axis it vectorises.
        return torch.softmax((q / temperature).transpose(1, 2), dim=1).transpose(1, 2)
    return torch.softmax(q / temperature, dim=-1)


def expected_sarsa_target(
    reward: torch.Tensor,
    terminal: torch.Tensor,
    q_live_next: torch.Tensor,
    q_target_next: torch.Tensor,
    gamma: float,
    T_train: float,
    keepdim: bool = False,
    bounds: tuple[float, float] | None = None,
) -> torch.Tensor:
    """r + gamma * sum_a pi_live(s', a; T_train) Q_target(s', a), and r alone where s' is terminal.

    The live network gives the training policy's probabilities and the target network the values
    (double Q-learning, paper Methods). `keepdim`: reward and terminal keep the action axis, as size 1.
    `bounds`: the target is clipped to (low, high), the range of returns the task can give (see
    `AgentConfig.bounded_target`).
    """
    expected = (boltzmann(q_live_next, T_train) * q_target_next).sum(dim=-1, keepdim=keepdim)
    target = torch.where(terminal, reward, reward + gamma * expected)
    return target if bounds is None else target.clamp_(*bounds)


def return_bounds(gamma: float, step_reward: float, rupture_reward: float, success_reward: float) -> tuple[float, float]:
    """The lowest and highest discounted return of an episode: a rupture now, or every step then a success."""
    return rupture_reward, success_reward + step_reward / (1.0 - gamma)
