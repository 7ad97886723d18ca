# The main sweep of issue 13: every scenario, five seeds, the full default schedule.
#   uavfire sweep --spec eval/sweep.yaml --out results/sweep
# Flags override any value here (e.g. --scenarios 5,6 --seeds 2); rerunning the same command
# skips finished trials and resumes interrupted ones.  Keys: uavfire/sweep/spec.py (SweepSpec).

scenarios: 1-6              # a list [1, 3], a range 1-6 or one number
seeds: 5                    # a count (seeds 0..4) or a list [0, 3]
configs: baseline           # baseline | all (the paper's 11) | [baseline, no_discovery, ...]

# Each trial's TrainConfig: this file per scenario (relative to this YAML), then `train:`,
# then the grid's scenario and seed.  Videos are off unless `train:` sets video: true.
train_config: ../train/scenario{scenario}.yaml
train: {}                   # TrainConfig fields for every trial, e.g. {episodes: 1000, max_steps: 300}

eval_episodes: 500          # deterministic episodes per trained policy (the paper's 500)
eval_seed: 1000             # episode k is reset with seed 1000 + k, as uavfire eval --seed 1000
baselines: [random, lawnmower, orbit, divided, untrained]   # evaluated once per scenario, with the same episodes

cpus_per_trial: 1           # cores each trial reserves (training uses one torch thread)
max_failures: 1             # a failed trial is retried this many times, then reported
