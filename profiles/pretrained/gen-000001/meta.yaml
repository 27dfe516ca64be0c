schema_version: 2
tip: pretrained
created: null
saved: null
origin: pretrained
agent_kind: q-network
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
  bounded_target: true
  corridor_labels: false
experiments:
- number: 0
  state: success
  n: 19
  started: null
  ended: null
  source: nanofab simulate, run 3
  settings:
    runs: 4
    agent: both
    trajectory: null
    tip_strength: 1.0
    max_episodes: 150
    seed: 0
    shards: 2
    bounded_target: null
    turn_degrees: 0.0
    mirror: false
    bend_degrees: 0.0
    steepness: 1.0
    tips: single
    tip_ranges: null
    tip_changes: 0.0
    drift: 0.0
    pretrain_tips: null
  confirmation: null
episodes_in_memory: 19
