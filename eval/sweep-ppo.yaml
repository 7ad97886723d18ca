# Issue 29's comparison learner over a sweep: RLlib's PPO (`uavfire ppo`, one module shared by
# the drones) on the divided-work recipe's env (train/team-roles-coverage.yaml: its reward,
# observation and curriculum), for the wall-clock time an APE2-TD3 trial of eval/sweep-team.yaml
# trains (300 episodes: 344-355 s on one core beside another training, results/team), then its
# policy alone on the same 500 held-out episodes.
#   uavfire sweep --spec eval/sweep-ppo.yaml --out results/sweep_ppo
# Keys and flags as eval/sweep.yaml (uavfire/sweep/spec.py, SweepSpec); `ppo:` takes the
# PPOSettings fields (uavfire/training/ppo.py; PPO's MuJoCo settings unless set).

scenarios: [2, 6]
seeds: 3
configs: baseline
learner: ppo
ppo: {minutes: 6}
train_config: ../train/team-roles-coverage.yaml
train: {episodes: 1000000, episodes_per_level: 60}   # the budget ends each run, not an episode count
eval_episodes: 500
eval_seed: 1000
baselines: []
cpus_per_trial: 1
max_failures: 1
