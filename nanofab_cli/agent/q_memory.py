"""The Q-agent's peak memory per run in a simulation (`benchmark/capacity.py` plans `simulate --runs` with it).

The estimate follows its per-run tensors (`network.py`, `replay.py`, `dyna.py`) for the longest runs the
settings allow: a run that reaches the episode limit with every episode at its longest. Measured (peak
RSS of one process, `both`, one shard): 20 and 140 runs over 60 episodes at tip strength 0.6 (most runs
fail) took 276 and 495 MB, 1.8 MB per run, where 3.6 MB are estimated.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from drivers.task import SUCCESS_Z_INDEX
from nanofab_cli.agent.config import AgentConfig, variant_config
from nanofab_cli.agent.network import N_PARAMS

FLOAT_BYTES = 4
TRANSITION_BYTES = 10 * FLOAT_BYTES
"""A packed transition (s, a, r, s', terminal: 9 floats) and its priority."""
INITIAL_CAPACITY = 256
"""Transitions an `Experience` holds before it first doubles."""
TRAINING_BYTES_PER_TRANSITION = 140
"""While training: the sampler's copy of the transitions in Å (36 B), their cumulative priorities (4 B) and the
environment model's lattice keys of visited, rupture and success positions (int64, a few copies while sorted)."""
MODEL_SAMPLE_BYTES = 256
"""One environment-model sample while a chunk of them is drawn (positions, walks and keys as int64, packed rows);
measured: 400 runs of `both` over 10 episodes peaked at 820 MB, 50 runs at 325 MB, i.e. 1.4 MB per run
for 200 x 27 samples."""
def bytes_per_run(config: AgentConfig, max_episodes: int) -> int:
    """Peak memory of one run in its shard: network, optimizer, experience and one training chunk's samples."""
    network = 5 * N_PARAMS * FLOAT_BYTES  # live and target weights, Adam's two moments, the gradient
    transitions = max_episodes * SUCCESS_Z_INDEX  # every action climbs 0.1 Å: an episode ends at 14 Å at the latest
    capacity = INITIAL_CAPACITY * 2 ** max(0, math.ceil(math.log2(max(transitions, 1) / INITIAL_CAPACITY)))
    experience = capacity * TRANSITION_BYTES * 3 // 2  # while doubling, the old buffer and the new one
    training = transitions * TRAINING_BYTES_PER_TRANSITION
    model = config.target_update_period * config.model_per_batch * MODEL_SAMPLE_BYTES
    return network + experience + training + model


def estimate(variant: str, max_episodes: int, options: Mapping[str, Any] | None = None) -> int:
    """The kind's estimate (kinds.AgentKind.memory): a run of `variant` with `options` over max_episodes; with
    corridor_labels, the corridor planner's belief it draws from its episodes besides."""
    config = variant_config(variant, options=options)
    belief = 0
    if config.corridor_labels and config.model_per_batch:
        from nanofab_cli.agent import planner_config

        belief = planner_config.bytes_per_run(planner_config.VARIANTS[0], max_episodes)
    return bytes_per_run(config, max_episodes) + belief
