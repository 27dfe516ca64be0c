schema_version: 2
tip: pretrained
created: null
saved: null
origin: pretrained
agent_kind: corridor-planner
agent_config:
  particles: 384
  start_speed: 0.1
  speed_noise: 0.1
  heading_noise: 0.01
  turn_rate_spread: 0.014
  turn_rate_noise: 0.001
  radius: 1.0
  radius_spread: 0.8
  radius_noise: 0.04
  radius_jump: 0.05
  edge: 0.12
  memory: 0.93
  inherited_weight: 0.3
  radial_from: 5.0
  direction_spread: 0.12
  band_radius: 1.8
  predictive_corridors: 64
  window: 10
  centre_pull: 0.05
  lower_centre_pull: 0.005
  model_trust: 0.995
  held_trust: 0.9999
  rupture_trust: 0.995
experiments:
- number: 0
  state: success
  n: 5
  started: null
  ended: null
  source: nanofab simulate, run 3
  settings:
    runs: 4
    agent: plan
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
episodes_in_memory: 5
