# Issue 29's recipe over the sweep: fixed parts with the coverage input
# (train/team-roles-coverage.yaml: drone 0 watches, the other scouts, each drone sees where
# the fresh cells lie), every scenario, three seeds, the full default schedule.
#   uavfire sweep --spec eval/sweep-team.yaml --out results/sweep_team
# Keys and flags as eval/sweep.yaml (uavfire/sweep/spec.py, SweepSpec).

scenarios: 1-6
seeds: 3
configs: baseline
train_config: ../train/team-roles-coverage.yaml
train: {}
eval_episodes: 500
eval_seed: 1000
baselines: [random, lawnmower, orbit, divided, untrained]
cpus_per_trial: 1
max_failures: 1
