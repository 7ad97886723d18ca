learner: rllib-ppo
ppo:
  clip_param: 0.2
  entropy_coeff: 0.0
  gae_lambda: 0.95
  iterations: null
  lr: 0.0003
  minibatch_size: 64
  minutes: 6
  num_epochs: 10
  save_every: 10
  train_batch_size: 2048
  vf_clip_param: 1000.0
recipe:
  actor_distill: 1.0
  actor_episode_share: 0.8
  actor_q_weight: 0.0
  ape2: true
  ape2_action_scales:
  - 0.5
  - 0.25
  ape2_draws: 2
  ape2_energy_coef: 0.05
  ape2_heuristics: true
  ape2_search: true
  ape2_sigmas:
  - 0.1
  - 0.2
  - 0.4
  batch_size: 256
  buffer_size: 400000
  checkpoint_every: 50
  device: auto
  env_overrides:
    observe_coverage: true
    observe_role: true
    team_roles: true
  episodes: 1000000
  episodes_per_level: 60
  exploration_noise: 0.1
  gamma: 0.98
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 20000
  max_steps: 300
  min_updates_per_episode: 300
  net_arch:
  - 64
  - 64
  num_drones: 2
  num_envs: 1
  overlap: false
  policy_delay: 2
  scenario: 6
  seed: 2
  target_noise_clip: 0.5
  target_policy_noise: 0.2
  tau: 0.005
  torch_threads: 1
  train_freq: 1
  trajectory_every: 100
  validation_episodes: 20
  validation_every: 100
  validation_seed: 1000000
  velocity_observation: env
  video: false
