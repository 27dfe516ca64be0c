"""The batched, hand-differentiated network must give every run exactly its own autograd update."""

import pytest
import torch
from torch import nn

from nanofab_cli.agent import Agent, AgentConfig
from nanofab_cli.agent import network
from nanofab_cli.agent.replay import Batch
from nanofab_cli.agent.dyna import RUPTURE_REWARD, STEP_REWARD, SUCCESS_REWARD
from nanofab_cli.agent.targets import expected_sarsa_target, return_bounds


class ReferenceDueling(nn.Module):
    """The paper's network written plainly with torch.nn, for one run."""

    def __init__(self, flat_row: torch.Tensor):
        super().__init__()
        v = network.views(flat_row.unsqueeze(0))
        self.hidden = nn.Linear(3, 30)
        self.value_hidden, self.advantage_hidden = nn.Linear(30, 15), nn.Linear(30, 15)
        self.value_out, self.advantage_out = nn.Linear(15, 1), nn.Linear(15, 5)
        with torch.no_grad():
            self.hidden.weight.copy_(v["W1"][0].T)
            self.hidden.bias.copy_(v["b1"][0])
            self.value_hidden.weight.copy_(v["W2"][0][:, :15].T)
            self.value_hidden.bias.copy_(v["b2"][0][:15])
            self.advantage_hidden.weight.copy_(v["W2"][0][:, 15:].T)
            self.advantage_hidden.bias.copy_(v["b2"][0][15:])
            self.value_out.weight.copy_(v["W3"][0][:15, :1].T)
            self.value_out.bias.copy_(v["b3"][0][:1])
            self.advantage_out.weight.copy_(v["W3"][0][15:, 1:].T)
            self.advantage_out.bias.copy_(v["b3"][0][1:])

    def forward(self, x):
        h = torch.tanh(self.hidden(x))
        value = self.value_out(torch.tanh(self.value_hidden(h)))
        advantage = self.advantage_out(torch.tanh(self.advantage_hidden(h)))
        return value + advantage - advantage.mean(dim=-1, keepdim=True)


def random_batch(runs, b, generator):
    s = torch.randn(runs, b, 3, generator=generator) * 3
    s2 = s + torch.randn(runs, b, 3, generator=generator) * 0.2
    return Batch(
        s=s,
        a=torch.randint(0, 5, (runs, b), generator=generator),
        r=torch.randn(runs, b, generator=generator),
        s2=s2,
        terminal=torch.rand(runs, b, generator=generator) < 0.3,
    )


def test_forward_matches_reference_module():
    g = torch.Generator().manual_seed(1)
    flat = network.init_params(3, g)
    x = torch.randn(3, 7, 3, generator=g)
    q, _ = network.forward(network.layers(flat), x)
    for run in range(3):
        assert torch.allclose(q[run], ReferenceDueling(flat[run])(x[run]), atol=1e-6)


def test_batched_training_steps_equal_each_runs_own_autograd_steps():
    config = AgentConfig(target_update_period=3)
    runs, b = 4, 30
    agent = Agent(config, runs, seed=5)
    g = torch.Generator().manual_seed(2)
    batches = [random_batch(runs, b, g) for _ in range(5)]
    references = []
    for run in range(runs):
        live = ReferenceDueling(agent.params[run])
        target = ReferenceDueling(agent.params[run])
        optimizer = torch.optim.Adam(live.parameters(), lr=config.learning_rate)
        references.append((live, target, optimizer))
    scale = config.input_scale_per_angstrom
    bounds = return_bounds(config.gamma, STEP_REWARD, RUPTURE_REWARD, SUCCESS_REWARD)
    for step, batch in enumerate(batches, start=1):
        td = agent.training_step(batch)
        for run, (live, target, optimizer) in enumerate(references):
            s, a, r, s2, terminal = (t[run] for t in batch)
            with torch.no_grad():
                y = expected_sarsa_target(r, terminal, live(s2 * scale), target(s2 * scale), config.gamma, config.T_train,
                                          bounds=bounds)
            q_sa = live(s * scale).gather(1, a.unsqueeze(1)).squeeze(1)
            loss = ((q_sa - y) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            assert torch.allclose(td[run], (q_sa - y).detach(), atol=1e-5)
            if step % config.target_update_period == 0:
                target.load_state_dict(live.state_dict())
    for run, (live, _, _) in enumerate(references):
        reference_q = live(batches[0].s[run] * scale)
        batched_q = agent.q_values(batches[0].s)[run]
        assert torch.allclose(batched_q, reference_q, atol=1e-5)


def test_output_layer_stays_block_diagonal_after_training():
    agent = Agent(AgentConfig(), 2, seed=0)
    g = torch.Generator().manual_seed(0)
    for _ in range(3):
        agent.training_step(random_batch(2, 30, g))
    w3 = network.views(agent.params)["W3"]
    assert (w3 * (1 - network.output_mask())).abs().max() == 0


def test_target_network_copies_the_live_one_every_period():
    agent = Agent(AgentConfig(target_update_period=2), 1, seed=0)
    g = torch.Generator().manual_seed(0)
    agent.training_step(random_batch(1, 30, g))
    assert not torch.equal(agent.params, agent.target_params)
    agent.training_step(random_batch(1, 30, g))
    assert torch.equal(agent.params, agent.target_params)


def test_runs_that_do_not_share_their_step_count_refuse_to_train_together():
    agent = Agent(AgentConfig(), 2, seed=0)
    agent.train_steps[1] += 1
    with pytest.raises(ValueError, match="share their training-step count"):
        agent.training_step(random_batch(2, 30, torch.Generator().manual_seed(0)))
