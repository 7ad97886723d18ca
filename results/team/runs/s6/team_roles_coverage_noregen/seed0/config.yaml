scenario: 6
episodes: 300
episodes_per_level: 60
max_steps: 300
learning_starts: 20000
seed: 0
num_envs: 1
num_drones: 2
ape2: true
velocity_observation: env
video: false
device: auto
overlap: false
torch_threads: 1
net_arch:
- 64
- 64
batch_size: 256
learning_rate: 0.001
gamma: 0.98
tau: 0.005
buffer_size: 400000
train_freq: 1
gradient_steps: 1
min_updates_per_episode: 300
policy_delay: 2
target_policy_noise: 0.2
target_noise_clip: 0.5
exploration_noise: 0.1
ape2_sigmas:
- 0.1
- 0.2
- 0.4
ape2_draws: 2
ape2_action_scales:
- 0.5
- 0.25
ape2_energy_coef: 0.05
ape2_heuristics: true
ape2_search: true
actor_distill: 1.0
actor_q_weight: 0.0
actor_episode_share: 0.8
checkpoint_every: 50
validation_every: 100
validation_episodes: 20
validation_seed: 1000000
trajectory_every: 100
env_overrides:
  team_roles: true
  observe_role: true
  observe_coverage: true
  disabled_rewards:
  - regeneration
