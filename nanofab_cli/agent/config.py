"""The Q-agent's hyper-parameters, with the paper's values as defaults, and the four variants of Fig. 2D."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

from nanofab_cli.agent.options import Options


@dataclass(frozen=True)
class AgentConfig:
    """Hyper-parameters of the lifting agent. Defaults are the paper's (Methods) where it gives them."""

    T_act: float = 0.004
    """Boltzmann temperature when acting (Eq. 1)."""
    T_train: float = -0.1
    """Boltzmann temperature of the training policy in the Expected-SARSA target; negative = rupture avoidance."""
    gamma: float = 0.97
    """Discount of future rewards."""
    learning_rate: float = 1e-3
    """Adam's constant learning rate."""
    batch_size: int = 30
    """Samples per training step and run."""
    model_fraction: float = 0.9
    """Share of each batch drawn from the environment model (Dyna); the rest is prioritized replay."""
    target_update_period: int = 200
    """The target network copies the live network every this many training steps."""
    steps_per_episode: int = 200
    """Training steps after episode k are min(steps_per_episode * k, max_train_steps)."""
    max_train_steps: int = 2000
    """Upper bound of training steps after one episode."""
    dyna_max_walk: int = 4
    """The model walks 0 to this many random steps from a visited state before its sampled action."""
    priority_exponent: float = 1.0
    """alpha of prioritized replay: P(i) is proportional to (|TD error| + priority_epsilon) ** alpha."""
    priority_epsilon: float = 1e-3
    """Keeps every transition sampleable after its TD error has shrunk."""
    input_scale_per_angstrom: float = 3.0
    """The network sees positions in units of 1/3 Å, about one lateral step (the paper leaves the units open).

    Chosen in the simulation (`both`, 80 runs, seed 0 unless noted, successes of 80): 0.3 → 68;
    1 (Å) → 72 and 72 (seeds 0, 1); 2 → 78 and 74; 3 → 79 and 79; 5 → 77. Larger inputs make the
    tanh units sharper, and far fewer runs end in the dead end above the lower hose (climbing
    straight up into the upper narrow band); 1/3 Å is where the failures were fewest."""

    bounded_target: bool = True
    """Clip the Expected-SARSA target to the returns the task can give, [-1, 1 + 0.01 / (1 - gamma)].

    Not in the paper. Its training policy (T_train = -0.1) weights the lowest next Q-value almost
    alone, so errors of the network are bootstrapped downwards; in about one run of 80 they diverged
    (Q near -130 at the origin, seed 0, run 74), a known rupture then looked better than any move
    that survived, and the agent walked into it for its last 53 episodes. Clipped, the same 80 runs
    gave 77 successes and a median n of 21 [17-24], against 76 and 26 [21-31]; seed 1 gave 80
    successes and a median of 20 [16-23]. False gives the paper's target unchanged."""

    corridor_labels: bool = False
    """The environment model also labels a sampled successor a rupture where the corridor planner's belief, drawn
    from the same episodes, gives the bond less than an even chance there (and no episode of this tip has held or
    lifted there): `believed_breaks`. False: a rupture only at a known rupture position, as the paper's model
    labels it (Methods, "Exploiting the Cartesian state description"). Not the paper's; only for the variants with
    an environment model."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value, kind = getattr(self, f.name), type(f.default)
            if kind is bool:
                if not isinstance(value, bool):
                    raise ValueError(f"{f.name} must be true or false, found {value!r:.40}")
            elif kind is int and (isinstance(value, bool) or not isinstance(value, int)):
                raise ValueError(f"{f.name} must be a whole number, found {value!r:.40}")
            elif kind is float and (isinstance(value, bool) or not isinstance(value, (int, float))
                                    or not math.isfinite(value)):
                raise ValueError(f"{f.name} must be a finite number, found {value!r:.40}")
            problem = range_problem(f.name, value)
            if problem:
                raise ValueError(f"{f.name} {problem}, found {value}")
        if self.T_train == 0:
            raise ValueError("T_train must not be 0")
        if self.replay_per_batch < 1:
            raise ValueError(f"a batch of {self.batch_size} with model_fraction {self.model_fraction} leaves no sample "
                             f"of replay: give a larger batch_size or a smaller model_fraction")

    @property
    def replay_per_batch(self) -> int:
        return self.batch_size - self.model_per_batch

    @property
    def model_per_batch(self) -> int:
        return int(round(self.batch_size * self.model_fraction))

    def train_steps_after(self, episodes: int) -> int:
        """Training steps after the k-th episode (k = 1, 2, ...)."""
        return min(self.steps_per_episode * max(episodes, 1), self.max_train_steps)


CONFIG_RANGES: dict[str, tuple[float, float, str]] = {
    "T_act": (0.0, math.inf, "must be positive"),
    "gamma": (0.0, 1.0, "must lie in [0, 1)"),
    "learning_rate": (0.0, 1.0, "must lie in (0, 1]"),
    "batch_size": (1, 10_000, "must lie in [1, 10000]"),
    "model_fraction": (0.0, 1.0, "must lie in [0, 1)"),
    "target_update_period": (1, 1_000_000, "must lie in [1, 1000000]"),
    "steps_per_episode": (0, 100_000, "must lie in [0, 100000]"),
    "max_train_steps": (0, 100_000, "must lie in [0, 100000] (2000 steps take about 0.3 s)"),
    "dyna_max_walk": (0, 1_000, "must lie in [0, 1000]"),
    "priority_exponent": (0.0, 10.0, "must lie in [0, 10]"),
    "priority_epsilon": (0.0, 1.0, "must lie in (0, 1]"),
    "input_scale_per_angstrom": (0.0, 1000.0, "must lie in (0, 1000]"),
}
"""The bounds of AgentConfig's numbers (low, high, what a value outside is told): checked when a configuration is made,
from a profile's agent_config (q_profile.py) or from `simulate --agent-option`."""
_OPEN_LOW = {"T_act", "learning_rate", "priority_epsilon", "input_scale_per_angstrom"}
_OPEN_HIGH = {"gamma", "model_fraction"}


def range_problem(name: str, value: float) -> str | None:
    """What is wrong with `value` of the setting `name` by CONFIG_RANGES (None: within them, or unbounded)."""
    if name not in CONFIG_RANGES:
        return None
    low, high, problem = CONFIG_RANGES[name]
    below = value <= low if name in _OPEN_LOW else value < low
    above = value >= high if name in _OPEN_HIGH else value > high
    return problem if below or above else None


VARIANTS = ("both", "model-based", "rupture-avoidance", "baseline")
"""The four agents of Fig. 2D, best first, as the paper orders them: the Q-agent's variants.

Written here only; the registry (kinds.py) gives them to `simulate --agent` and to the report's order."""


PAPER_CHOICES: dict[str, object] = {"input_scale_per_angstrom": 1.0, "bounded_target": False}
"""The paper's own values of the two settings where AgentConfig's defaults are ours: positions in Å and
the Expected-SARSA target unclipped. Ours were chosen on `both` (see their fields)."""

VARIANT_DEFAULTS: dict[str, dict[str, object]] = {"model-based": PAPER_CHOICES}
"""Where a variant's default settings are not AgentConfig's, and which.

model-based (Dyna without rupture avoidance) trains near-greedily (T_train = T_act), and our two
choices, made for `both`, made it worse: within 80 episodes on the built-in tip, 2 of 40 runs lifted
with them and 11 of 40 with the paper's values (seeds 0 and 1, 20 runs each; Fisher's exact test
p = 0.013; README, "The experiment"). The other two variants were not measured with the paper's values
and keep ours. A setting given explicitly (Agent.create's options, `simulate --paper-target`) wins."""


WITH_MODEL = ("both", "model-based")
"""The variants that train on the environment model's samples (Dyna); the others' model_fraction is 0."""
WITH_AVOIDANCE = ("both", "rupture-avoidance")
"""The variants with rupture avoidance (their own T_train); the others train at T_act."""


def variant_config(variant: str, base: AgentConfig | None = None,
                   options: Mapping[str, object] | None = None) -> AgentConfig:
    """The configuration of one of the four variants of Fig. 2D: `base` (default: AgentConfig()), the
    variant's own defaults (VARIANT_DEFAULTS) over it, the `options` given over those."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown agent variant {variant!r}; choose one of {', '.join(VARIANTS)}")
    base = replace(base or AgentConfig(), **{**VARIANT_DEFAULTS.get(variant, {}), **(options or {})})
    return replace(
        base,
        model_fraction=base.model_fraction if variant in WITH_MODEL else 0.0,
        T_train=base.T_train if variant in WITH_AVOIDANCE else base.T_act,
    )


def _check_variant_options(variant: str, options: Mapping[str, Any]) -> AgentConfig:
    """The variant's configuration with `options`; a ValueError for a setting the variant fixes itself."""
    if variant not in WITH_MODEL and "model_fraction" in options:
        raise ValueError(f"model_fraction: the {variant} variant has no environment model (its model_fraction is 0); "
                         f"give it to {' or '.join(WITH_MODEL)}")
    if variant not in WITH_MODEL and options.get("corridor_labels"):
        raise ValueError(f"corridor_labels: the {variant} variant has no environment model to label; "
                         f"give it to {' or '.join(WITH_MODEL)}")
    if variant not in WITH_AVOIDANCE and "T_train" in options:
        raise ValueError(f"T_train: the {variant} variant has no rupture avoidance (it trains at T_act); "
                         f"give it to {' or '.join(WITH_AVOIDANCE)}")
    return variant_config(variant, options=options)


OPTIONS = Options(owner="the q-network agents", configuration=AgentConfig, check=_check_variant_options,
                  elsewhere={"bounded_target": "as --bounded-target or --paper-target"})
"""The Q-agent's settings that `simulate --agent-option` may give (kinds.AgentKind.options)."""
