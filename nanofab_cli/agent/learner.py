"""The paper's Q-agent (kind `q-network`): acting, recording experience and training, for a batch of independent runs.

One microscope is a batch of one run; `simulate` advances many runs together. Every tensor has the
run as its leading dimension and no step loops over runs. The agent does no I/O: it is given
lattice positions and outcomes and returns actions; `state_dict` gives everything it knows as tensors.
It satisfies interface.LiftingAgent, which is all the simulation, the lift engine and the loaders use.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any, Callable, Mapping

import torch

from nanofab_cli.agent import dyna, lattice, network
from nanofab_cli.agent.config import AgentConfig, variant_config
from nanofab_cli.agent.corridor_planner import CorridorPlanner
from nanofab_cli.agent.planner_config import PlannerConfig
from nanofab_cli.agent.replay import Batch, Experience, KeySet, KnownPositions, columns, network_units
from nanofab_cli.agent.targets import boltzmann, expected_sarsa_target, return_bounds


EARLIER_SNAPSHOT_INPUT_SCALE = 3.0
"""The input scale of a snapshot of the network's parameters alone, as snapshots were before they named
theirs: every Q-agent then saw positions in units of 1/3 Å."""


def snapshot_network(values) -> tuple[torch.Tensor, float]:
    """The parameters (N_PARAMS,) and input scale of an `Agent.snapshot`, or of an earlier snapshot, which
    held the parameters alone; ValueError if `values` is neither."""
    values = torch.as_tensor(values, dtype=torch.float32).reshape(-1)
    if values.numel() == network.N_PARAMS:
        return values, EARLIER_SNAPSHOT_INPUT_SCALE
    if values.numel() != network.N_PARAMS + 1:
        raise ValueError(f"network weights of {values.numel()} values, expected {network.N_PARAMS} and the input "
                         f"scale ({network.N_PARAMS + 1})")
    scale = float(values[-1])
    if not (math.isfinite(scale) and 0 < scale <= 1000):
        raise ValueError(f"its last value, the input scale, must lie in (0, 1000], found {scale:g}")
    return values[:-1], scale


class Agent:
    """Q-network, target network, Adam, experience and random generator of `runs` independent agents."""

    kind = "q-network"
    """Its name in the registry of agent kinds (kinds.py)."""

    def __init__(self, config: AgentConfig, runs: int, seed: int = 0):
        self.config = config
        self.generator = torch.Generator().manual_seed(seed)
        self.params = network.init_params(runs, self.generator)
        self.target_params = self.params.clone()
        self.optimizer = network.Adam(config.learning_rate)
        self.adam_state = network.Adam.init_state(runs)
        self.experience = Experience(runs)
        self.episodes = torch.zeros(runs, dtype=torch.long)
        self.train_steps = torch.zeros(runs, dtype=torch.long)

    @classmethod
    def create(cls, variant: str, runs: int, seed: int = 0, options: Mapping[str, Any] | None = None,
               base: AgentConfig | None = None) -> "Agent":
        """A new agent of one of the four variants of Fig. 2D (config.VARIANTS), from `base` (default:
        AgentConfig()) with the variant's own defaults, and `options` (AgentConfig fields by name, e.g.
        bounded_target) set over both."""
        if options:
            unknown = sorted(set(options) - set(AgentConfig.__dataclass_fields__))
            if unknown:
                raise ValueError(f"{unknown[0]}: not a setting of the {cls.kind} agent "
                                 f"(its settings are the fields of AgentConfig)")
        return cls(variant_config(variant, base, options), runs, seed=seed)

    @property
    def runs(self) -> int:
        return self.params.shape[0]

    # -- acting -------------------------------------------------------------------------------------

    def q_values(self, positions_angstrom: torch.Tensor, params: torch.Tensor | None = None) -> torch.Tensor:
        """Q (runs, n, 5) of the live network at positions (runs, n, 3) in Å."""
        x = positions_angstrom * self.config.input_scale_per_angstrom
        return network.forward(network.layers(self.params if params is None else params), x)[0]

    def value(self, positions_angstrom: torch.Tensor) -> torch.Tensor:
        """The state value V(s) = sum_a pi(s, a; T_act) Q(s, a), (runs, n)."""
        q = self.q_values(positions_angstrom)
        return (boltzmann(q, self.config.T_act) * q).sum(dim=-1)

    @torch.inference_mode()
    def act(self, position_index: torch.Tensor) -> torch.Tensor:
        """One action per run (runs,), drawn from the Boltzmann policy at T_act, for lattice positions (runs, 3)."""
        q = self.q_values(lattice.to_angstrom(position_index).unsqueeze(1)).squeeze(1)
        return torch.multinomial(boltzmann(q, self.config.T_act), 1, generator=self.generator).squeeze(1)

    # -- experience ---------------------------------------------------------------------------------

    def observe(self, s, a, r, s2, terminal, mask: torch.Tensor) -> None:
        """Record one real transition (lattice indices) for every run where mask is True."""
        self.experience.add(s, a, r, s2, terminal, mask)

    def end_episode(self) -> None:
        """Count one more episode of experience for every run."""
        self.episodes += 1

    def mark_inherited(self) -> None:
        """Every transition recorded so far came from another tip (see replay.Experience: they are replayed,
        but the environment model's known rupture and success positions are this tip's own)."""
        self.experience.mark_inherited()

    def reseed(self, seed: int) -> None:
        """Restart the random generator (actions, replay and model samples) from `seed`."""
        self.generator.manual_seed(seed)

    # -- training -----------------------------------------------------------------------------------

    @torch.inference_mode()
    def training_step(self, batch: Batch) -> torch.Tensor:
        """One Expected-SARSA gradient step on `batch` (runs, B, ...) in Å for every run; returns the TD errors."""
        scale = self.config.input_scale_per_angstrom
        a, r, terminal = (t.unsqueeze(-1) for t in (batch.a, batch.r, batch.terminal))
        with _Training(self) as training:
            return training.step(batch.s * scale, a, r, batch.s2 * scale, terminal).squeeze(-1)

    @torch.inference_mode()
    def train(self) -> int:
        """Train every run after its latest episode (paper: after episode k, min(200 k, 2000) steps)."""
        cfg = self.config
        if int(self.episodes.min()) != int(self.episodes.max()):
            raise ValueError("all runs of one batch must have the same number of episodes to train together")
        steps = cfg.train_steps_after(int(self.episodes.max()))
        n_model, n_replay = cfg.model_per_batch, cfg.replay_per_batch
        known = self.experience.known_positions() if n_model else None
        breaks = self.believed_breaks(known) if known is not None and cfg.corridor_labels else None
        to_network = network_units(cfg.input_scale_per_angstrom)
        replay = self.experience.sampler(n_replay, self.generator, to_network)
        with _Training(self) as training:
            done = 0
            while done < steps:
                chunk = min(cfg.target_update_period, steps - done)
                if known is not None:
                    model = dyna.model_batches(known, chunk, n_model, cfg.dyna_max_walk, self.generator, breaks)
                    model.mul_(to_network)
                for i in range(chunk):
                    index, real = replay.draw()
                    batch = columns(torch.cat([real, model[i]], dim=1) if known is not None else real)
                    td_error = training.step(*batch)
                    self.experience.update_priorities(
                        index, td_error[:, :n_replay, 0], cfg.priority_exponent, cfg.priority_epsilon
                    )
                done += chunk
        return steps

    def believed_breaks(self, known: KnownPositions) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        """Where else the environment model labels a successor a rupture (AgentConfig.corridor_labels): where the
        corridor planner's belief, drawn from this agent's real episodes (its random generator seeded from this
        agent's), gives the bond less than an even chance, unless an episode of this tip held or lifted there."""
        seed = int(torch.randint(0, 2**62, (1,), generator=self.generator))
        e = self.experience
        belief = CorridorPlanner.of_transitions(PlannerConfig(), e.data, e.size, e.inherited, seed=seed)
        row = torch.repeat_interleave(torch.arange(self.runs), known.visited_count)
        seen = KeySet(torch.cat([lattice.with_row(known.visited, row), known.successes.keys]).sort().values)

        def breaks(index: torch.Tensor, keys: torch.Tensor) -> torch.Tensor:
            return (belief.hold_chance(index) < 0.5) & ~seen.contains(keys)

        return breaks

    # -- batch membership and persistence -----------------------------------------------------------

    def select(self, rows: torch.Tensor) -> None:
        """Keep only the given runs, in that order (finished runs leave the batch)."""
        self.params, self.target_params = self.params[rows], self.target_params[rows]
        self.adam_state = {k: v[rows] for k, v in self.adam_state.items()}
        self.experience.select(rows)
        self.episodes, self.train_steps = self.episodes[rows], self.train_steps[rows]

    def subset(self, rows: torch.Tensor) -> "Agent":
        """A new agent of the given runs only (this one is unchanged); shares the random generator's state."""
        agent = Agent.from_state_dict(self.state_dict())
        agent.select(rows)
        return agent

    def snapshot(self, row: int) -> list[float]:
        """Run `row`'s live network parameters (network.LAYOUT, flat) and, last, the scale of its inputs
        (input_scale_per_angstrom, which differs between variants): from these the report draws V (Fig. 2C)."""
        return self.params[row].tolist() + [float(self.config.input_scale_per_angstrom)]

    def state_dict(self) -> dict:
        """Everything the agent knows, as tensors and plain values (no objects), safe to save and reload."""
        return {
            "config": asdict(self.config),
            "params": self.params.clone(),
            "target_params": self.target_params.clone(),
            "adam": {k: v.clone() for k, v in self.adam_state.items()},
            "experience": self.experience.state_dict(),
            "episodes": self.episodes.clone(),
            "train_steps": self.train_steps.clone(),
            "generator": self.generator.get_state(),
        }

    @classmethod
    def from_state_dict(cls, state: dict) -> "Agent":
        """The agent whose state_dict `state` is."""
        agent = cls(AgentConfig(**state["config"]), runs=state["params"].shape[0])
        agent.load_state_dict(state)
        return agent

    def load_state_dict(self, state: dict) -> None:
        """Return to `state` (a state_dict of an agent of as many runs)."""
        self.params = state["params"].clone()
        self.target_params = state["target_params"].clone()
        self.adam_state = {k: v.clone() for k, v in state["adam"].items()}
        self.experience = Experience.from_state_dict(state["experience"])
        self.episodes = state["episodes"].clone()
        self.train_steps = state["train_steps"].clone()
        self.generator.set_state(state["generator"])


class _Training:
    """The gradient steps of one training session (after an episode), with what stays fixed prepared once.

    The runs of a batch train together, so they share their step count; the layer views, the gradient
    buffer and Adam's step are set up on entry, and the per-run step counts are advanced on exit.
    """

    def __init__(self, agent: Agent):
        counts = torch.cat([agent.train_steps.double(), agent.adam_state["step"].double()])
        self.start = int(counts[0]) if counts.numel() else 0
        if not bool((counts == self.start).all()):
            raise ValueError("all runs of one batch must share their training-step count to train together")
        self.agent = agent
        self.steps = 0
        self.live, self.target = network.layers(agent.params), network.layers(agent.target_params)
        self.grad = torch.empty_like(agent.params)
        self.grad_layers = network.layers(self.grad)
        self.adam_step = torch.tensor(float(self.start))
        cfg = agent.config
        self.gamma, self.T_train, self.target_update_period = cfg.gamma, cfg.T_train, cfg.target_update_period
        self.bounds = (
            return_bounds(cfg.gamma, dyna.STEP_REWARD, dyna.RUPTURE_REWARD, dyna.SUCCESS_REWARD)
            if cfg.bounded_target
            else None
        )
        self.params, self.target_params = agent.params, agent.target_params
        self.optimizer, self.adam_state = agent.optimizer, agent.adam_state

    def __enter__(self) -> "_Training":
        return self

    def __exit__(self, *exc) -> None:
        self.agent.train_steps += self.steps
        self.agent.adam_state["step"] += self.steps

    def step(self, s, a, r, s2, terminal) -> torch.Tensor:
        """One step on samples (runs, B, ...) with positions in network units; returns the TD errors.

        a, r and terminal are columns (runs, B, 1), as `replay.columns` gives them; so are the TD errors."""
        b = s.shape[1]
        x = torch.cat([s, s2], dim=1)
        q_live, acts = network.forward(self.live, x)
        q_now, q_live_next = q_live[:, :b], q_live[:, b:]
        q_target_next, _ = network.forward(self.target, x[:, b:])
        y = expected_sarsa_target(
            r, terminal, q_live_next, q_target_next, self.gamma, self.T_train, keepdim=True, bounds=self.bounds
        )
        td_error = q_now.gather(2, a) - y
        # d/dQ of mean((Q(s,a) - target)^2): the target is held fixed (semi-gradient).
        grad_q = torch.zeros_like(q_now).scatter_(2, a, (2.0 / b) * td_error)
        network.backward(self.live, acts.first(b), grad_q, self.grad, self.grad_layers)
        self.adam_step += 1
        self.optimizer.step(self.params, self.grad, self.adam_state, self.adam_step)
        self.steps += 1
        if (self.start + self.steps) % self.target_update_period == 0:
            self.target_params.copy_(self.params)
        return td_error
