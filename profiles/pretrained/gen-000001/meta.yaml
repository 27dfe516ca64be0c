schema_version: 1
tip: pretrained
created: '2026-12-12T10:03:56+00:00'
saved: '2026-12-12T10:03:57+00:00'
origin: pretrained
agent_config:
  T_act: 0.004
  T_train: -0.1
  gamma: 0.97
  learning_rate: 0.001
  batch_size: 30
  model_fraction: 0.9
  target_update_period: 200
  steps_per_episode: 200
  max_train_steps: 2000
  dyna_max_walk: 4
  priority_exponent: 1.0
  priority_epsilon: 0.001
  input_scale_per_angstrom: 3.0
experiments:
- number: 0
  state: success
  n: 14
  started: null
  ended: '2026-12-12T10:03:56+00:00'
  source: nanofab simulate, run 3
  settings:
    runs: 4
    agent: both
    trajectory: null
    tip_strength: 1.0
    max_episodes: 150
    seed: 0
    shards: 2
  confirmation: null
episodes_in_memory: 14
