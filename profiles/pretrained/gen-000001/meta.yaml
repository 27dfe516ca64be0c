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
experiments:
- number: 0
  state: limit
  n: null
  started: null
  ended: null
  source: 'nanofab simulate --pretrain-tips: the population''s tip of run 0'
  settings:
    runs: 5
    agent: both
    trajectory: null
    tip_strength: 1.0
    max_episodes: 40
    seed: 2607
    shards: 1
    bounded_target: true
    turn_degrees: 0.0
    mirror: false
    bend_degrees: 0.0
    steepness: 1.0
    tips: population
    tip_ranges: null
    pretrain_tips: 5
  confirmation: null
  episodes: 40
  ruptures: 40
  max_episodes: 40
  tip:
    turn_degrees: 239.61454848514043
    mirror: false
    bend_degrees: -39.67573621254873
    steepness: 0.9210183517400052
    strength: 1.1128809469517422
    redraws: 0
- number: 1
  state: limit
  n: null
  started: null
  ended: null
  source: 'nanofab simulate --pretrain-tips: the population''s tip of run 1'
  settings: null
  confirmation: null
  episodes: 40
  ruptures: 40
  max_episodes: 40
  tip:
    turn_degrees: 124.32124662054913
    mirror: true
    bend_degrees: 16.83363667063199
    steepness: 0.8861841054032673
    strength: 0.828871582495033
    redraws: 0
- number: 2
  state: limit
  n: null
  started: null
  ended: null
  source: 'nanofab simulate --pretrain-tips: the population''s tip of run 2'
  settings: null
  confirmation: null
  episodes: 40
  ruptures: 40
  max_episodes: 40
  tip:
    turn_degrees: 218.31185358994546
    mirror: false
    bend_degrees: 28.121467342998983
    steepness: 0.8431408076811697
    strength: 0.8551931558095306
    redraws: 0
- number: 3
  state: limit
  n: null
  started: null
  ended: null
  source: 'nanofab simulate --pretrain-tips: the population''s tip of run 3'
  settings: null
  confirmation: null
  episodes: 40
  ruptures: 40
  max_episodes: 40
  tip:
    turn_degrees: 231.6640303945368
    mirror: false
    bend_degrees: -10.045443901854071
    steepness: 0.8083003056687734
    strength: 0.9372206510581625
    redraws: 0
- number: 4
  state: limit
  n: null
  started: null
  ended: null
  source: 'nanofab simulate --pretrain-tips: the population''s tip of run 4'
  settings: null
  confirmation: null
  episodes: 40
  ruptures: 40
  max_episodes: 40
  tip:
    turn_degrees: 87.40798494428002
    mirror: true
    bend_degrees: 7.562611089090481
    steepness: 0.9006582770737059
    strength: 1.1515945904143732
    redraws: 0
episodes_in_memory: 200
