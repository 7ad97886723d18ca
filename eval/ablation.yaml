# The paper's ablation (Figure 6): every scenario x the 11 configurations (baseline and each
# of the ten reward components removed), one seed per cell; raise seeds where the budget allows.
#   uavfire sweep --spec eval/ablation.yaml --out results/sweep
# Into the main sweep's folder, its baseline cells are that sweep's seed-0 trials (not trained
# again), and Figure 6 sets each ablated seed beside the baseline's five.
# Same keys as eval/sweep.yaml (uavfire/sweep/spec.py, SweepSpec); flags override.

scenarios: 1-6
seeds: 1
configs: all

train_config: ../train/scenario{scenario}.yaml
train: {}

eval_episodes: 500
eval_seed: 1000
baselines: [random, lawnmower, orbit, untrained]

cpus_per_trial: 1
max_failures: 1
