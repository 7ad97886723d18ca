scenario: 3
episodes: 1000
episodes_per_level: 200
max_steps: 300
learning_starts: 20000
seed: 1
num_envs: 1
num_drones: 2
ape2: true
velocity_observation: env
video: false
device: auto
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
checkpoint_every: 50
validation_every: 100
validation_episodes: 20
validation_seed: 1000000
trajectory_every: 100
env_overrides:
  disabled_rewards:
  - regeneration
