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
# On scenarios 3 and 4 a uniform-random warm-up episode crashes early, so the default 20,000
# warm-up rows would outlast the 300 episodes on scenario 3 (its first trial never trained) and
# take 156 of them on scenario 4.  These end the warm-up near episode 100 on both, as 20,000
# rows do on scenarios 5 and 6 (86, 105; 47 on 1 and 2).  `uavfire sweep --spec
# eval/sweep-team.yaml --check-warmup` prints where each scenario's warm-up ends (docs/reward.md).
train_by_scenario:
  3: {learning_starts: 6500}
  4: {learning_starts: 13000}
eval_episodes: 500
eval_seed: 1000
baselines: [untrained]
cpus_per_trial: 1
max_failures: 1
