# Issue 29's recipe over the sweep: fixed parts with the coverage input
# (train/team-roles-coverage.yaml: drone 0 watches, the other scouts, each drone sees where
# the fresh cells lie), every scenario, three seeds, on the schedule the recipe was chosen on
# (300 episodes, 60 per curriculum level; docs/reward.md, "Dividing the work").
#   uavfire sweep --spec eval/sweep-team.yaml --out results/sweep_team
# Keys and flags as eval/sweep.yaml (uavfire/sweep/spec.py, SweepSpec).  The heuristic
# baselines do not depend on the recipe: eval/sweep.yaml's folder (results/sweep_pilot) has
# them on the same 500 episodes, so this sweep adds only the untrained network in its scaffold.

scenarios: 1-6
seeds: 3
configs: baseline
train_config: ../train/team-roles-coverage.yaml
train: {episodes: 300, episodes_per_level: 60}
eval_episodes: 500
eval_seed: 1000
baselines: [untrained]
cpus_per_trial: 1
max_failures: 1
