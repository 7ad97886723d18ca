# Issue 29's bigger team: the divided-work recipe with four drones (train/team-roles-coverage-4.yaml:
# drone 0 watches, drones 1-3 scout) on scenarios 2 and 6, three seeds, the schedule of
# eval/sweep-team.yaml (300 episodes, 60 per curriculum level).  Its baselines fly four drones
# too, so this sweep evaluates its own.
#   uavfire sweep --spec eval/sweep-team4.yaml --out results/sweep_team4
# Keys and flags as eval/sweep.yaml (uavfire/sweep/spec.py, SweepSpec).

scenarios: [2, 6]
seeds: 3
configs: baseline
train_config: ../train/team-roles-coverage-4.yaml
train: {episodes: 300, episodes_per_level: 60}
eval_episodes: 500
eval_seed: 1000
baselines: [lawnmower, orbit, divided, untrained]
cpus_per_trial: 1
max_failures: 1
