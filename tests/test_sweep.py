"""``uavfire sweep``: the statistics on hand-computed cases, the spec's validation, and tiny
real sweeps on a local Ray (train, evaluate, tables, figures; rerun; an injected failure)."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from uavfire.cli import main
from uavfire.errors import UserError
from uavfire.sweep import stats
from uavfire.sweep.jobs import flatten, run_payload, train_payload
from uavfire.sweep.results import (
    SUMMARY_METRICS,
    TEAM_METRICS,
    markdown_table,
    measured_metrics,
    read_seed_values,
    summarize,
    trials_table,
)
from uavfire.sweep.runner import SweepLock, run_sweep
from uavfire.sweep.spec import CONFIGS, Job, load_spec, make_spec, parse_configs, parse_int_list, parse_seeds

REPO = Path(__file__).resolve().parent.parent

TINY_TRAIN = {
    "episodes": 2,
    "max_steps": 8,
    "learning_starts": 12,
    "net_arch": [8, 8],
    "batch_size": 8,
    "buffer_size": 500,
    "min_updates_per_episode": 2,
    "checkpoint_every": 1,
    "trajectory_every": 1,
}


def tiny_spec(tmp_path: Path, **extra) -> Path:
    data = {
        "scenarios": [6],
        "seeds": 2,
        "configs": ["baseline", "no_discovery"],
        "train": TINY_TRAIN,
        "eval_episodes": 2,
        "eval_seed": 100,
        "baselines": ["orbit", "random", "untrained"],
        **extra,
    }
    path = tmp_path / "tiny_sweep.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


# ------------------------------------------------------------------ statistics, by hand
def test_iqm_of_known_arrays():
    assert stats.iqm([0, 1, 2, 3, 10]) == pytest.approx(2.0)  # one cut from each end: mean(1, 2, 3)
    assert stats.iqm([7, 1, 100, 3, 2, 5, 4, 6]) == pytest.approx(4.5)  # mean(3, 4, 5, 6)
    assert stats.iqm([4.0]) == 4.0


def test_bootstrap_interval_brackets_the_iqm_and_is_reproducible():
    values = [0.2, 0.9, 0.5, 0.7, 1.0]
    centre, low, high = stats.iqm_ci(values, seed=3)
    assert centre == pytest.approx(0.7)
    assert min(values) <= low <= centre <= high <= max(values) and low < high
    assert stats.iqm_ci(values, seed=3) == (centre, low, high)
    # constant values: the interval collapses onto them
    assert stats.iqm_ci([0.5, 0.5, 0.5]) == (0.5, 0.5, 0.5)
    # one seed gives no interval
    only = stats.iqm_ci([0.8])
    assert only[0] == 0.8 and np.isnan(only[1]) and np.isnan(only[2])


def test_bootstrap_is_stratified():
    # Each stratum is constant, so every stratified resample is [0, 0, 10, 10] (IQM 5) and
    # the interval is exactly (5, 5); resampling the pooled four values would vary it.
    assert stats.iqm_ci([[0.0, 0.0], [10.0, 10.0]]) == (5.0, 5.0, 5.0)
    pooled = stats.iqm_ci([0.0, 0.0, 10.0, 10.0])
    assert pooled[1] < 5.0 < pooled[2]


def test_probability_of_improvement_by_hand():
    # pairs (x, y): x=1 beats 0 (1); x=2 ties 2 twice (0.5 + 0.5) and beats 0 (1); x=3 beats all (3)
    assert stats.probability_of_improvement([1, 2, 3], [2, 2, 0]) == pytest.approx(6 / 9)
    assert stats.probability_of_improvement([1, 1], [1, 1]) == 0.5
    assert stats.probability_of_improvement([5, 6], [1, 2]) == 1.0
    # two strata: 1.0 and 0.0 average to 0.5
    assert stats.probability_of_improvement([[5, 6], [0, 0]], [[1, 2], [3, 3]]) == 0.5


def test_summary_rows_match_a_hand_case():
    rows = []
    for config, successes in (("baseline", [0.5, 0.6, 0.7]), ("no_discovery", [0.6, 0.9, 0.8])):
        for seed, success in enumerate(successes):
            rows.append(
                {
                    "scenario": 3,
                    "config": config,
                    "seed": seed,
                    "success_rate": success,
                    "fires_seen_mean": 8.0,
                    "cells_viewed_mean": 100.0 + seed,
                    "success_rate_without_random_crash": success,
                    "distance_to_fire_mean": {"baseline": 2.0, "no_discovery": 1.0 + seed}[config],
                }
            )
    summary = summarize(rows)
    assert [(row["config"], row["seeds"]) for row in summary] == [("baseline", 3), ("no_discovery", 3)]
    baseline, ablated = summary
    # n = 3: trim_mean cuts int(0.75) = 0 values, so the IQM is the mean
    assert baseline["success_rate_iqm"] == pytest.approx(0.6)
    assert ablated["success_rate_iqm"] == pytest.approx(0.7666666666)
    # ablated vs baseline: 0.6 ties 0.6 and beats 0.5 (1.5); 0.9 and 0.8 beat all three (6)
    assert ablated["success_rate_poi"] == pytest.approx(7.5 / 9)
    assert baseline["success_rate_poi"] == 0.5
    assert baseline["fires_seen_mean_ci_low"] == baseline["fires_seen_mean_ci_high"] == 8.0
    # closer is better: 1.0 beats the baseline's three 2.0, 2.0 ties them, 3.0 loses (1.5 of 3)
    assert ablated["distance_to_fire_mean_poi"] == pytest.approx(1.5 / 3)
    assert ablated["distance_to_fire_mean_iqm"] == pytest.approx(2.0)
    for row in summary:
        for metric in SUMMARY_METRICS:
            if metric.startswith("actor_alone_") or metric in TEAM_METRICS:  # not in these rows
                assert math.isnan(row[f"{metric}_iqm"])
                continue
            assert row[f"{metric}_ci_low"] <= row[f"{metric}_iqm"] <= row[f"{metric}_ci_high"]
    table = markdown_table(summary, {})
    assert "| 3 | no_discovery | 3 | 76.7 % [" in table and table.count("\n") == 4
    assert "| 101 [100, 102] | 2.00 [2.00, 2.00] | 0.50 | – |\n" in table  # the baseline's row
    # with the actor-alone evaluation of APE2 trials the table gains its column
    for row in rows:
        row.update(
            actor_alone_success_rate=0.1 * (row["seed"] + 1),
            actor_alone_no_avoidable_crash_rate=0.5,
            actor_alone_distance_to_fire=3.0,
        )
    summary = summarize(rows)
    for row in summary:
        for metric in measured_metrics(rows):
            assert row[f"{metric}_ci_low"] <= row[f"{metric}_iqm"] <= row[f"{metric}_ci_high"]
    assert summary[0]["actor_alone_success_rate_iqm"] == pytest.approx(0.2)
    table = markdown_table(summary, {})
    assert "| 101 [100, 102] | 2.00 [2.00, 2.00] | 0.50 | – | 20.0 %, 50.0 %, 3.00 |\n" in table
    assert measured_metrics(rows) == tuple(m for m in SUMMARY_METRICS if m not in TEAM_METRICS)
    # with the team metrics, their column (and their summary.csv columns) too
    for row in rows:
        row.update(watched_fraction_mean=0.8 + 0.05 * row["seed"], nearest_distance_to_fire_mean=1.25)
    summary = summarize(rows)
    assert summary[0]["watched_fraction_mean_iqm"] == pytest.approx(0.85)
    assert measured_metrics(rows) == SUMMARY_METRICS
    table = markdown_table(summary, {})
    assert "| 20.0 %, 50.0 %, 3.00 | 0.85, 1.25 |\n" in table and "watched fraction" in table


def test_a_zero_is_a_value_not_a_gap():
    # a trial that never succeeds, an actor that never does, a fire never watched: zeros
    # count in the IQMs and the tables, as any other value
    rows = [
        {
            "scenario": 6,
            "config": "baseline",
            "seed": seed,
            "success_rate": success,
            "fires_seen_mean": 1.0,
            "cells_viewed_mean": 80.0,
            "success_rate_without_random_crash": success,
            "distance_to_fire_mean": 2.0,
            "actor_alone_success_rate": 0.0,
            "actor_alone_no_avoidable_crash_rate": 0.0,
            "actor_alone_distance_to_fire": 4.0,
            "watched_fraction_mean": 0.0,
            "nearest_distance_to_fire_mean": 2.0,
            "crash_causes_fire": 0,
            "crash_causes_boundary": 0,
            "crash_causes_random": 0,
            "selected_episode": 0,
            "train_wall_s": 60.0,
        }
        for seed, success in enumerate((0.0, 1.0))
    ]
    assert measured_metrics(rows) == SUMMARY_METRICS
    (row,) = summarize(rows)
    assert row["success_rate_iqm"] == pytest.approx(0.5)  # n = 2: the mean of 0 and 1
    assert row["actor_alone_success_rate_iqm"] == 0.0 and row["watched_fraction_mean_iqm"] == 0.0
    assert "| 0.0 %, 0.0 %, 4.00 | 0.00, 2.00 |\n" in markdown_table([row], {})
    trial = trials_table(rows).splitlines()[2]
    assert trial.startswith("| 6 | baseline | 0 | 0 | 0.0 % |") and trial.endswith("| 0.0 %, 0.0 %, 4.00 |")


# ------------------------------------------------------------------ the spec
def test_grid_parsing_and_one_line_errors():
    assert parse_int_list("1-3,5", "scenarios") == (1, 2, 3, 5)
    assert parse_seeds(3) == (0, 1, 2) and parse_seeds("4,7") == (4, 7) and parse_seeds("2-3") == (2, 3)
    assert parse_configs("all") == CONFIGS and len(CONFIGS) == 11
    assert parse_configs("no_discovery,baseline") == ("baseline", "no_discovery")
    for call, message in (
        (lambda: parse_configs("no_wind"), "unknown configuration"),
        (lambda: parse_int_list("1-x", "scenarios"), "not an integer"),
        (lambda: parse_seeds(0), "at least 1"),
        (lambda: make_spec({"scenarios": "8"}), "scenarios must be among 1..7"),
        (lambda: make_spec({"train": {"seed": 3}}), "come from the sweep's grid"),
        (lambda: make_spec({"train": {"episodez": 3}}), "unknown config key"),
        (lambda: make_spec({"baselines": ["spiral"]}), "unknown baseline"),
        (lambda: make_spec({"train_by_scenario": [3]}), "train_by_scenario: expected a mapping"),
        (lambda: make_spec({"train_by_scenario": {9: {}}}), "9 is not a scenario"),
        (lambda: make_spec({"train_by_scenario": {3: 5000}}), "train_by_scenario 3: expected a mapping"),
        (lambda: make_spec({"train_by_scenario": {3: {"seed": 1}}}), "come from the sweep's grid"),
        (lambda: make_spec({"train_by_scenario": {5: {"episodez": 3}}}), "train_by_scenario 5: unknown"),
    ):
        with pytest.raises(ValueError, match=message) as error:
            call()
        assert "\n" not in str(error.value)


def test_the_shipped_specs_validate():
    sweep = make_spec(load_spec(REPO / "eval" / "sweep.yaml"))
    assert sweep.scenarios == (1, 2, 3, 4, 5, 6) and sweep.seeds == (0, 1, 2, 3, 4)
    assert len(sweep.jobs()) == 6 * 5 + 6 and sweep.eval_episodes == 500
    ablation = make_spec(load_spec(REPO / "eval" / "ablation.yaml"))
    assert ablation.configs == CONFIGS and len(ablation.jobs()) == 6 * 11 + 6
    config = ablation.trial_config(4, "no_regeneration", 0)
    assert config.scenario == 4 and config.env_overrides["disabled_rewards"] == ["regeneration"]
    assert config.video is False
    team = make_spec(load_spec(REPO / "eval" / "sweep-team.yaml"))
    assert team.scenarios == (1, 2, 3, 4, 5, 6) and team.seeds == (0, 1, 2)
    recipe = team.trial_config(2, "baseline", 1)
    assert recipe.scenario == 2 and recipe.seed == 1
    assert (recipe.episodes, recipe.episodes_per_level) == (300, 60)
    assert team.baselines == ("untrained",)
    # the warm-up of the scenarios whose random flights crash early is shortened (eval/warmup.py)
    starts = {s: team.trial_config(s, "baseline", 0).learning_starts for s in team.scenarios}
    assert starts == {1: 20_000, 2: 20_000, 3: 6_500, 4: 13_000, 5: 20_000, 6: 20_000}
    four = make_spec(load_spec(REPO / "eval" / "sweep-team4.yaml"))
    assert four.scenarios == (2, 6) and four.trial_config(6, "baseline", 0).num_drones == 4
    assert four.trial_config(6, "baseline", 0).replace(num_drones=2, seed=1, scenario=2) == recipe
    ppo = make_spec(load_spec(REPO / "eval" / "sweep-ppo.yaml"))
    assert ppo.learner == "ppo" and ppo.ppo_settings().minutes == 6 and ppo.baselines == ()
    assert ppo.trial_config(6, "baseline", 0).env_overrides == recipe.env_overrides
    assert recipe.env_overrides == {"team_roles": True, "observe_role": True, "observe_coverage": True}


def test_a_flag_sets_every_trials_value_over_the_specs_per_scenario_ones(tmp_path: Path):
    import argparse

    from uavfire.cli.sweep import add_arguments, resolve

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    path = REPO / "eval" / "sweep-team.yaml"
    own = resolve(parser.parse_args(["--spec", str(path), "--out", str(tmp_path / "o")]))
    assert own.trial_config(3, "baseline", 0).learning_starts == 6_500
    assert own.trial_config(3, "baseline", 0).episodes == 300
    flag = ["--learning-starts", "900", "--episodes", "20"]
    both = resolve(parser.parse_args(["--spec", str(path), "--out", str(tmp_path / "o"), *flag]))
    assert {both.trial_config(s, "baseline", 0).learning_starts for s in (2, 3, 4)} == {900}
    assert both.trial_config(3, "baseline", 0).episodes == 20


def test_the_warm_up_ends_where_its_rows_are_reached(tmp_path: Path, capsys):
    from uavfire.models.config import TrainConfig
    from uavfire.training.warmup import warmup_end

    # two drones, 8-step episodes: the 12th row is the 6th step of episode 0, unless it crashed
    config = TrainConfig(scenario=6, episodes=3, max_steps=8, learning_starts=12)
    end = warmup_end(config)
    assert (end.episode, end.rows, end.episodes_flown) == (0, 12, 1)
    never = warmup_end(config.replace(learning_starts=10**6))
    assert never.episode is None and never.episodes_flown == 3
    assert 6 <= never.rows <= 3 * 8 * 2 and never.rows % 2 == 0
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump({"scenarios": [6], "train": {"episodes": 2, "max_steps": 8}}))
    assert main(["sweep", "--spec", str(spec), "--check-warmup"]) == 0
    out = capsys.readouterr().out
    assert "scenario 6: learning_starts 20000 rows: the warm-up outlasts all 2 episodes" in out
    assert main(["sweep", "--spec", str(spec), "--check-warmup", "--learning-starts", "12"]) == 0
    out = capsys.readouterr().out
    assert "scenario 6: learning_starts 12 rows: the warm-up ends in episode 0 of 2" in out
    assert main(["sweep", "--spec", str(spec), "--check-warmup", "--out", str(tmp_path / "o")]) == 2
    assert main(["sweep", "--spec", str(spec)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and "drop --out" in err[0] and "--out is required" in err[1]
    assert not (tmp_path / "o").exists()


def test_spec_file_errors(tmp_path: Path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenarios: [6]\nwhatever: 1\n")
    assert main(["sweep", "--spec", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "unknown key(s) ['whatever']" in capsys.readouterr().err
    assert main(["sweep", "--configs", "no_wind", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown configuration" in err
    assert not (tmp_path / "o").exists()


def test_a_sweep_folder_is_locked(tmp_path: Path):
    lock = SweepLock(tmp_path)
    lock.acquire()
    try:
        with pytest.raises(UserError, match="in use by another uavfire sweep"):
            run_sweep(make_spec({"scenarios": [6], "seeds": 1}), tmp_path, progress=False)
    finally:
        lock.release()


def test_an_interrupted_trial_resumes_from_its_checkpoint(tmp_path: Path):
    from uavfire.training.trainer import Trainer

    spec = make_spec({**load_spec(tiny_spec(tmp_path)), "seeds": [0], "configs": ["baseline"]})
    job = Job("train", 6, "baseline", 0)
    payload = train_payload(spec, job, tmp_path / "sweep")
    config = spec.trial_config(6, "baseline", 0)
    run = Path(payload["run_dir"])
    Trainer(config.replace(episodes=1), run).train()  # stands for a trial killed after episode 1
    from uavfire.cli.train import finish_run

    metrics = run_payload(payload, after_training=finish_run)  # what uavfire sweep runs
    rows = read_csv(run / "metrics.csv")
    assert [row["episode"] for row in rows] == ["0", "1"]
    log = (run / "train.log").read_text()
    assert "resuming scenario 6 from episode 1 to 2" in log
    assert "best model: models/" in log and len(list((run / "figures").glob("*.png"))) == 4  # finish_run's
    summary = json.loads(Path(payload["eval_json"]).read_text())
    assert summary["episodes"] == 2 and summary["sweep"]["train_episodes"] == 2
    assert summary["sweep"]["trained"] is True
    assert metrics["success_rate"] == summary["success_rate"]


def test_a_trial_whose_warm_up_never_ends_says_so(tmp_path: Path):
    # scenario 6's own learning_starts (train_by_scenario) outlasts the 2-episode schedule
    from uavfire.cli.train import finish_run

    data = {**load_spec(tiny_spec(tmp_path)), "seeds": [0], "configs": ["baseline"]}
    spec = make_spec({**data, "train_by_scenario": {6: {"learning_starts": 10**6}}})
    assert spec.trial_config(6, "baseline", 0).learning_starts == 10**6
    payload = train_payload(spec, Job("train", 6, "baseline", 0), tmp_path / "sweep")
    run_payload(payload, after_training=finish_run)
    run = Path(payload["run_dir"])
    assert "no gradient step: the random warm-up never ended" in (run / "train.log").read_text()
    summary = json.loads(Path(payload["eval_json"]).read_text())
    assert summary["sweep"]["trained"] is False
    row = {"scenario": 6, "config": "baseline", "seed": 0, **flatten(summary)}
    row.update(selected_episode=summary["sweep"]["selected_episode"], never_trained=1)
    line = trials_table([row]).splitlines()[2]
    assert line.startswith(f"| 6 | baseline | 0 | {summary['sweep']['selected_episode']} (never trained) |")


def test_reselect_without_model_files_is_a_one_line_error(tmp_path: Path):
    # a trial from another checkout keeps its records but not its model files (.gitignore)
    run = tmp_path / "runs" / "s6" / "baseline" / "seed0"
    (run / "models").mkdir(parents=True)
    (run / "config.yaml").write_text("scenario: 6\n")
    (run / "models" / "best.json").write_text("{}")
    (tmp_path / "evals" / "s6" / "baseline").mkdir(parents=True)
    (tmp_path / "evals" / "s6" / "baseline" / "seed0.json").write_text("{}")
    script = Path(__file__).resolve().parents[1] / "eval" / "reselect.sh"
    done = subprocess.run(
        ["bash", str(script), str(tmp_path), "6", "baseline", "0", "3", str(tmp_path / "again")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and "no model files (models/ep-N.zip)" in done.stderr
    assert not (tmp_path / "again").exists()


# ------------------------------------------------------------------ tiny sweeps on a local Ray
@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    from ray import cloudpickle

    # the failing runner below is defined here, so workers get it by value
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ray.init(
        num_cpus=2,
        object_store_memory=200 * 1024**2,
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
    )
    yield ray
    ray.shutdown()


def test_tiny_sweep_writes_tables_and_figures_and_reruns_nothing(local_ray, tmp_path: Path, capsys):
    spec_path = tiny_spec(tmp_path)
    out = tmp_path / "sweep"
    report = run_sweep(make_spec(load_spec(spec_path)), out, progress=False)
    trials = [f"s6-{config}-seed{seed}" for config in ("baseline", "no_discovery") for seed in (0, 1)]
    assert sorted(report.ran) == sorted(["s6-baselines", *trials]) and not report.failed

    results = read_csv(out / "results.csv")
    assert [(r["scenario"], r["config"], r["seed"]) for r in results] == [
        ("6", config, str(seed)) for config in ("baseline", "no_discovery") for seed in (0, 1)
    ]
    for column in ("success_rate", "fires_seen_mean", "fires_seen_sd", "cells_viewed_mean"):
        assert column in results[0]
    assert "crash_causes_fire" in results[0] and "train_wall_s" in results[0]
    for row in results:
        summary = json.loads((out / "evals" / "s6" / row["config"] / f"seed{row['seed']}.json").read_text())
        assert float(row["success_rate"]) == summary["success_rate"]
        assert float(row["cells_viewed_mean"]) == summary["cells_viewed"]["mean"]
        assert summary["episodes"] == 2 and summary["seed"] == 100
    run_config = yaml.safe_load((out / "runs" / "s6" / "no_discovery" / "seed1" / "config.yaml").read_text())
    assert run_config["env_overrides"]["disabled_rewards"] == ["discovery"] and run_config["seed"] == 1

    summary = read_csv(out / "summary.csv")
    assert [(r["config"], r["seeds"]) for r in summary] == [("baseline", "2"), ("no_discovery", "2")]
    for row in summary:
        values = [float(r["cells_viewed_mean"]) for r in results if r["config"] == row["config"]]
        assert float(row["cells_viewed_mean_iqm"]) == pytest.approx(np.mean(values))  # n = 2: no cut
        assert float(row["cells_viewed_mean_ci_low"]) <= float(row["cells_viewed_mean_iqm"])
        assert float(row["cells_viewed_mean_iqm"]) <= float(row["cells_viewed_mean_ci_high"])
    assert float(summary[0]["success_rate_poi"]) == 0.5
    dots = read_seed_values(out, ("cells_viewed_mean", "success_rate"))  # the figures' seed dots
    assert dots == {
        (6, config): {
            metric: [float(r[metric]) for r in results if r["config"] == config]
            for metric in ("cells_viewed_mean", "success_rate")
        }
        for config in ("baseline", "no_discovery")
    }
    assert read_seed_values(tmp_path, ("success_rate",)) == {}  # no results.csv: no dots
    assert sorted(p.name for p in (out / "baselines" / "s6").iterdir()) == [
        "orbit.json",
        "random.json",
        "untrained.json",
    ]
    untrained = json.loads((out / "baselines" / "s6" / "untrained.json").read_text())
    assert untrained["policy"] == "untrained (seed 0)" and untrained["episodes"] == 2
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert figures == [
        "distance_s6.png",
        "distance_sheet.png",
        "fig6_s6.png",
        "fig6_sheet.png",
        "success_s6.png",
        "success_sheet.png",
        "tradeoff_sheet.png",
    ]
    table = (out / "results.md").read_text()
    header = (
        "| untrained network: success, fires, cells, m | actor alone: success, no avoidable crash, m (IQM) "
        "| watched fraction, nearest distance (m) (IQM) |"
    )
    assert header + "\n" + "| --- " * 13 + "|\n" in table
    distance = untrained["distance_to_fire"]["mean"]
    outcome = (
        f"{100 * untrained['success_rate']:.1f} %, {untrained['fires_seen']['mean']:.1f}, "
        f"{untrained['cells_viewed']['mean']:.0f}, {'–' if distance is None else f'{distance:.2f}'} | "
    )
    assert table.count(outcome) == 2  # the untrained column of both cells
    for row in results:  # APE2 trials are evaluated a second time, their actor alone
        summary = json.loads((out / "evals" / "s6" / row["config"] / f"seed{row['seed']}.json").read_text())
        assert summary["selection"] == "ape2" and abs(sum(summary["candidate_shares"].values()) - 1) < 1e-9
        alone = summary["actor_alone"]
        assert float(row["actor_alone_success_rate"]) == alone["success_rate"]
        assert 0.0 <= alone["no_avoidable_crash_rate"] <= 1.0 and "cells_viewed" in alone
        line = f"{100 * alone['success_rate']:.1f} %, {100 * alone['no_avoidable_crash_rate']:.1f} %, "
        assert line in table
    assert "| 6 | no_discovery | 2 |" in table and "\nPer trial:\n" in table
    assert table.count("\n| 6 | ") == 2 + 4  # the two cells, then the four trials
    for row in results:
        line = f"| 6 | {row['config']} | {row['seed']} | 2 | {100 * float(row['success_rate']):.1f} % |"
        assert line in table  # the model of episode 2 (of 2) chosen, then its evaluation
    assert json.loads((out / "failures.json").read_text()) == []

    finished = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "evals").rglob("*.json")}
    finished.update({p: (p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "baselines").rglob("*.json")})
    capsys.readouterr()
    assert main(["sweep", "--spec", str(spec_path), "--out", str(out)]) == 0
    assert "all 5 job(s) already done; nothing to run" in capsys.readouterr().err
    assert {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in finished} == finished
    # uavfire figures sweep rebuilds the tables from the evaluations (an older folder's
    # summary.csv, here one cut to three columns, gets this uavfire's columns back)
    tables = {name: (out / name).read_text() for name in ("results.csv", "summary.csv", "results.md")}
    (out / "summary.csv").write_text("scenario,config,seeds\n6,baseline,2\n")
    (out / "results.md").unlink()
    assert main(["figures", "sweep", str(out)]) == 0
    assert {name: (out / name).read_text() for name in tables} == tables
    # the grid may grow, but its settings may not change
    assert main(["sweep", "--spec", str(spec_path), "--out", str(out), "--eval-episodes", "3"]) == 2
    assert "holds a sweep with other settings (eval_episodes)" in capsys.readouterr().err

    # eval/reselect.sh chooses a trial's model again in a copy, and leaves the trial as it was
    trial = out / "runs" / "s6" / "baseline" / "seed0"
    kept = {p: p.read_bytes() for p in trial.rglob("*") if p.is_file()}
    again = tmp_path / "again"
    script = Path(__file__).resolve().parents[1] / "eval" / "reselect.sh"
    done = subprocess.run(
        ["bash", str(script), str(out), "6", "baseline", "0", "3", str(again)],
        env={**os.environ, "UAVFIRE": f"{sys.executable} -m uavfire.cli"},
        capture_output=True,
        text=True,
        check=True,
    )
    success = json.loads((out / "evals" / "s6" / "baseline" / "seed0.json").read_text())["success_rate"]
    # one kept model (episode 2 of 2): the same choice, so the sweep's evaluation stands
    assert done.stdout == f"s6 baseline seed0 sweep: ep2 {success} reselected over 3: ep2 {success}\n"
    validated = read_csv(again / "s6" / "baseline" / "seed0" / "validation.csv")
    assert [(r["model"], r["episodes"]) for r in validated] == [("ep-00002.zip", "3")]
    assert {p: p.read_bytes() for p in trial.rglob("*") if p.is_file()} == kept
    assert not (again / "s6" / "baseline" / "seed0" / "eval.json").exists()


class FailOn:
    """A trial runner that fails every attempt of one job (and notes each attempt)."""

    def __init__(self, job: str, marks: Path) -> None:
        self.job, self.marks = job, marks

    def __call__(self, payload):
        if payload["name"] == self.job:
            attempt = len(list(self.marks.glob("attempt-*"))) + 1
            (self.marks / f"attempt-{attempt}").touch()
            raise RuntimeError(f"injected failure, attempt {attempt}")
        return run_payload(payload)


TINY_PPO = {"iterations": 1, "train_batch_size": 48, "minibatch_size": 24, "num_epochs": 1}


def test_a_ppo_sweep_trains_rllib_and_evaluates_its_policy(local_ray, tmp_path: Path):
    spec_path = tiny_spec(tmp_path, learner="ppo", ppo=TINY_PPO, configs=["baseline"], seeds=1, baselines=[])
    out = tmp_path / "sweep"
    report = run_sweep(make_spec(load_spec(spec_path)), out, progress=False)
    assert report.ran == ["s6-baseline-seed0"] and not report.failed
    run = out / "runs" / "s6" / "baseline" / "seed0"
    stored = yaml.safe_load((run / "config.yaml").read_text())
    assert stored["learner"] == "rllib-ppo" and stored["ppo"]["train_batch_size"] == 48
    assert (run / "models" / "policy.pt").is_file() and not (run / "checkpoints").exists()
    summary = json.loads((out / "evals" / "s6" / "baseline" / "seed0.json").read_text())
    assert summary["episodes"] == 2 and summary["sweep"]["learner"] == "ppo"
    assert "actor_alone" not in summary and "candidate_shares" not in summary
    progress = read_csv(run / "progress.csv")
    assert summary["sweep"]["train_episodes"] == int(progress[-1]["episodes"])
    settings = json.loads((out / "sweep.json").read_text())
    assert settings["learner"] == "ppo" and settings["ppo"]["iterations"] == 1
    assert (out / "results.md").read_text().startswith("Learner: RLlib's PPO")
    again = run_sweep(make_spec(load_spec(spec_path)), out, progress=False)
    assert again.ran == [] and again.skipped == ["s6-baseline-seed0"]
    # the same folder refuses TD3 trials, and other PPO settings
    for changed in ({"learner": "td3", "ppo": {}}, {"ppo": {**TINY_PPO, "iterations": 2}}):
        with pytest.raises(UserError, match="holds a sweep with other settings"):
            run_sweep(make_spec({**load_spec(spec_path), **changed}), out, progress=False)


def test_a_ppo_trial_that_did_not_end_is_begun_again(tmp_path: Path):
    from uavfire.sweep.jobs import _run_ppo
    from uavfire.training.ppo import PPOSettings, finished_run

    spec = make_spec({**load_spec(tiny_spec(tmp_path)), "learner": "ppo", "ppo": TINY_PPO})
    config = spec.trial_config(6, "baseline", 0)
    run = tmp_path / "run"
    (run / "models").mkdir(parents=True)
    (run / "models" / "policy.pt").write_bytes(b"left by a killed run")
    (run / "progress.csv").write_text("iteration,wall_s,env_steps,episodes\n0,1.0,0,0\n")
    assert finished_run(run, config, PPOSettings(**TINY_PPO)) is None  # iteration 0 < 1
    payload = {
        "scenario": 6,
        "config": "baseline",
        "seed": 0,
        "eval_episodes": 1,
        "eval_seed": 5,
        "eval_json": str(tmp_path / "eval.json"),
        "ppo": PPOSettings(**TINY_PPO).to_dict(),
    }
    _run_ppo(payload, config, run)
    assert int(read_csv(run / "progress.csv")[-1]["iteration"]) == 1
    assert finished_run(run, config, PPOSettings(**TINY_PPO))["iteration"] == 1
    assert json.loads((tmp_path / "eval.json").read_text())["seed"] == 5


def test_ppo_settings_are_checked_in_one_line():
    for data, message in (
        ({"learner": "sac"}, "learner: expected one of td3, ppo, got 'sac'"),
        ({"ppo": {"iterations": 1}}, "ppo: settings are for learner: ppo only"),
        ({"learner": "ppo", "ppo": {"iterationz": 1}}, "ppo: unknown setting(s) ['iterationz']"),
        ({"learner": "ppo", "ppo": {"lr": -1}}, "ppo: lr must be a positive number"),
        ({"learner": "ppo", "ppo": [1]}, "ppo: expected a mapping"),
    ):
        with pytest.raises(ValueError) as error:
            make_spec({"scenarios": [6], "seeds": 1, **data})
        assert str(error.value).startswith(message) and "\n" not in str(error.value)


def test_a_failing_trial_is_retried_then_reported(local_ray, tmp_path: Path):
    marks = tmp_path / "marks"
    marks.mkdir()
    spec = make_spec({**load_spec(tiny_spec(tmp_path)), "configs": ["baseline"], "baselines": []})
    out = tmp_path / "sweep"
    lines = io.StringIO()
    report = run_sweep(spec, out, runner=FailOn("s6-baseline-seed1", marks), stream=lines)
    assert sorted(p.name for p in marks.iterdir()) == ["attempt-1", "attempt-2"]  # one retry
    assert report.ran == ["s6-baseline-seed0"]
    assert report.failed == {"s6-baseline-seed1": "RuntimeError: injected failure, attempt 2"}
    assert json.loads((out / "failures.json").read_text()) == [
        {"job": "s6-baseline-seed1", "error": "RuntimeError: injected failure, attempt 2"}
    ]
    assert [r["seed"] for r in read_csv(out / "results.csv")] == ["0"]
    assert read_csv(out / "summary.csv")[0]["seeds"] == "1"
    progress = lines.getvalue()
    assert "uavfire sweep: s6-baseline-seed1 failed; retrying" in progress
    assert "uavfire sweep: 1/2 done (0 before), 0 running, 1 failed, 1 retried, ETA 0s" in progress
    assert "FAILED s6-baseline-seed1: RuntimeError: injected failure, attempt 2" in progress


# ------------------------------------------------------------------ on a Ray cluster of its own
def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@dataclass
class Cluster:
    addresses: tuple[str, str]  # its GCS address, then its Ray Client address
    temp: Path

    def client_logs(self) -> str:
        """The tails of what Ray Client's servers on the head wrote: a failure shows why."""
        logs = sorted((self.temp / "session_latest" / "logs").glob("ray_client_server*"))
        return "".join(f"\n== {log.name}:\n{log.read_text(errors='replace')[-2000:]}" for log in logs)


@pytest.fixture
def ray_cluster():
    """A Ray cluster started as a user starts one (``ray start --head``), in other processes,
    as this machine's only Ray while the test runs."""
    ray = pytest.importorskip("ray")
    ray_cli = Path(sys.executable).with_name("ray")
    if not ray_cli.exists():
        pytest.skip("the ray command line is not installed beside this Python")
    ray.shutdown()  # this module's local Ray, if a test before started it
    gcs, client = _free_port(), _free_port()
    temp = Path(tempfile.mkdtemp(prefix="uavfire-ray-", dir="/tmp"))  # Ray's socket paths are short
    log = open(temp / "head.log", "w")
    head = subprocess.Popen(
        [ray_cli, "start", "--head", f"--port={gcs}", f"--ray-client-server-port={client}", "--num-cpus=2",
         f"--object-store-memory={200 * 1024**2}", f"--temp-dir={temp}", "--include-dashboard=false",
         "--disable-usage-stats", "--block"],
        stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while "will now block" not in (temp / "head.log").read_text():
            assert head.poll() is None and time.monotonic() < deadline, (temp / "head.log").read_text()
            time.sleep(0.5)
        yield Cluster((f"127.0.0.1:{gcs}", f"ray://127.0.0.1:{client}"), temp)
    finally:
        head.terminate()  # ray start --block stops the processes it started
        try:
            head.wait(90)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


def _sweep_cli(*args: str) -> subprocess.CompletedProcess:
    """``uavfire sweep`` in a process of its own: this one may hold a local Ray already."""
    return subprocess.run(
        [sys.executable, "-m", "uavfire.cli", "sweep", *args], capture_output=True, text=True, timeout=300
    )


def test_a_sweep_runs_unchanged_on_an_existing_cluster(ray_cluster: Cluster, tmp_path: Path):
    spec = tiny_spec(tmp_path, seeds=1, configs=["baseline"], baselines=["orbit"])
    outs = {}
    for address in ray_cluster.addresses:  # HOST:PORT, then through Ray Client
        out = tmp_path / address.replace("://", "-").replace(":", "-")
        done = _sweep_cli("--spec", str(spec), "--out", str(out), "--address", address)
        assert done.returncode == 0, done.stderr + ray_cluster.client_logs()
        assert "0/2 done (0 before), 0 running, 0 failed" in done.stderr  # progress lines reach us
        assert "2 ran, 0 skipped, 0 failed" in done.stderr
        outs[address] = out
    results = [read_csv(out / "results.csv") for out in outs.values()]
    assert [len(rows) for rows in results] == [1, 1]
    for column in ("success_rate", "fires_seen_mean", "cells_viewed_mean", "train_episodes"):
        assert results[0][0][column] == results[1][0][column]  # the same trial, wherever it ran
    client = ray_cluster.addresses[1]
    again = _sweep_cli("--spec", str(spec), "--out", str(outs[client]), "--address", client)
    assert again.returncode == 0, again.stderr + ray_cluster.client_logs()
    assert "all 2 job(s) already done; nothing to run" in again.stderr


def test_a_ray_client_server_that_dies_as_it_starts_is_tried_again(monkeypatch, capsys):
    ray = pytest.importorskip("ray")
    from uavfire.sweep import runner

    died = RuntimeError(
        "Starting Ray client server failed. See ray_client_server_23000.err for detailed logs."
    )
    calls = []

    def init(**kwargs):
        calls.append(kwargs["address"])
        if len(calls) < len(outcomes):
            raise outcomes[len(calls) - 1]

    monkeypatch.setattr(ray, "init", init)
    monkeypatch.setattr(ray, "shutdown", lambda: None)
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(runner, "check_address", lambda address: None)
    monkeypatch.setattr(runner, "CLIENT_RETRY_S", 0.0)
    address = "ray://127.0.0.1:10001"
    outcomes = [died, ConnectionAbortedError("Proxy failed to Connect to backend! Check ..."), None]
    assert runner.connect(address, None) is True and len(calls) == 3  # the third connection holds
    err = capsys.readouterr().err
    assert "failed to start a Ray Client server; connecting again (2/3)" in err and "(3/3)" in err
    calls.clear()
    zombie = ConnectionAbortedError(  # as CI saw it once: the new server exited as the proxy looked
        "Initialization failure from server: Traceback (most recent call last): ... raise "
        "ZombieProcess(self.pid, self._name, self._ppid) psutil.ZombieProcess: PID still exists "
        "but it's a zombie (pid=25211)"
    )
    outcomes = [zombie, None]
    assert runner.connect(address, None) is True and len(calls) == 2
    assert "connecting again (2/3)" in capsys.readouterr().err
    calls.clear()
    outcomes = [died, died, died, None]
    with pytest.raises(
        UserError, match=r"^cannot connect to the Ray cluster at 'ray://127.0.0.1:10001': Starting"
    ):
        runner.connect(address, None)
    assert len(calls) == runner.CLIENT_ATTEMPTS
    calls.clear()
    outcomes = [died, None]  # a GCS address does not go through Ray Client: no second try
    with pytest.raises(UserError):
        runner.connect("127.0.0.1:6379", None)
    calls.clear()
    outcomes = [RuntimeError("Version mismatch: the cluster runs Ray 2.9"), None]  # not a dying server
    with pytest.raises(UserError, match="Version mismatch"):
        runner.connect(address, None)
    assert len(calls) == 1


def test_an_address_without_a_cluster_is_a_one_line_error(tmp_path: Path, capsys):
    spec = tiny_spec(tmp_path)
    port = _free_port()  # nothing listens there
    for address, message in (
        (f"127.0.0.1:{port}", f"cannot connect to the Ray cluster at '127.0.0.1:{port}': "),
        (f"ray://127.0.0.1:{port}", f"cannot connect to the Ray cluster at 'ray://127.0.0.1:{port}': "),
        ("cluster-7", "--address 'cluster-7': expected auto, HOST:PORT or ray://HOST:PORT"),
    ):
        out = tmp_path / "sweep"
        assert main(["sweep", "--spec", str(spec), "--out", str(out), "--address", address]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1
        assert not out.exists()


class FakeProgress:
    """The sweep's progress callback on a clock the test sets (``now``, in seconds)."""

    def __init__(self, monkeypatch, total: int, skipped: int, training: set[str], **options) -> None:
        pytest.importorskip("ray")
        from uavfire.sweep import runner

        self.now = 0.0
        monkeypatch.setattr(runner.time, "perf_counter", lambda: self.now)
        self.lines = io.StringIO()
        self.callback = runner._progress(total, skipped, self.lines, training=training, **options)

    def event(self, name: str, job: str | None = None) -> str:
        """Call ``on_trial_<name>`` for ``job`` (or ``show`` with no job); the line it printed."""
        from types import SimpleNamespace

        if job is None:
            self.callback.show()
        else:
            getattr(self.callback, f"on_trial_{name}")(0, [], SimpleNamespace(config={"job": job}))
        return self.lines.getvalue().splitlines()[-1]


def test_the_eta_is_paced_by_the_trials_that_train(monkeypatch):
    eta = FakeProgress(monkeypatch, 5, 0, {"s6-baseline-seed0", "s6-baseline-seed1", "s5-baseline-seed0"})
    eta.event("complete", "s6-baselines")  # a minute's job says little
    eta.now = 60.0
    assert eta.event("complete", "s5-baselines").endswith(
        "2/5 done (0 before), 0 running, 0 failed, ETA 1m30s"
    )
    eta.now = 1260.0  # the first trial ends after 21 minutes: two trials are left
    line = eta.event("complete", "s6-baseline-seed0")
    assert line.endswith("3/5 done (0 before), 0 running, 0 failed, ETA 42m00s")
    eta.now = 1500.0
    line = eta.event("error", "s6-baseline-seed1")  # ends, but does not pace
    assert line.endswith("3/5 done (0 before), 0 running, 1 failed, ETA 21m00s")


def test_the_eta_counts_the_trials_that_run_side_by_side(monkeypatch):
    jobs = [f"s1-baseline-seed{seed}" for seed in range(4)]
    eta = FakeProgress(monkeypatch, 4, 0, set(jobs))
    eta.event("start", jobs[0])
    assert eta.event("start", jobs[1]).endswith("0/4 done (0 before), 2 running, 0 failed, ETA –")
    eta.now = 1800.0  # the first ends after 30 min; the second is as old: two more, side by side
    assert eta.event("complete", jobs[0]).endswith("1/4 done (0 before), 1 running, 0 failed, ETA 30m00s")
    eta.event("start", jobs[2])
    eta.now = 1900.0  # 31 min 40 s: the mean; the third has run 100 s, the fourth waits
    assert eta.event("complete", jobs[1]).endswith("2/4 done (0 before), 1 running, 0 failed, ETA 30m50s")
    eta.event("start", jobs[3])
    eta.now = 2500.0  # between events the ETA falls as the running trials age
    assert eta.event("show").endswith("2/4 done (0 before), 2 running, 0 failed, ETA 20m50s")
    eta.now = 9000.0  # older than the mean: the ETA does not go below nothing
    assert eta.event("show").endswith("2/4 done (0 before), 2 running, 0 failed, ETA 0s")


def test_a_grown_sweep_is_paced_by_the_folders_trials_until_one_of_its_own_ends(monkeypatch, tmp_path):
    from uavfire.sweep import jobs

    names = [f"s1-no_discovery-seed{seed}" for seed in range(3)]
    eta = FakeProgress(monkeypatch, 3, 2, set(names), earlier=[1200.0, 1800.0])
    eta.event("start", names[0])
    eta.event("start", names[1])
    eta.now = 300.0  # the earlier trials' mean is 25 min: two run 5 min old, one waits
    assert eta.event("show").endswith("2/5 done (2 before), 2 running, 0 failed, ETA 45m00s")
    eta.now = 1000.0  # this run's first trial took 16 min 40 s: it paces from now on
    assert eta.event("complete", names[0]).endswith("3/5 done (2 before), 1 running, 0 failed, ETA 16m40s")

    # where the earlier durations come from: every finished trial's evaluation JSON in the folder
    for n, (config, seed, record) in enumerate(
        [
            ("baseline", 0, {"train_wall_s": 1300.5, "eval_wall_s": 299.5}),
            ("no_energy", 3, {"train_wall_s": 1000.0, "eval_wall_s": 200.0}),
            ("baseline", 1, {"train_wall_s": 1300.5}),  # a record without its evaluation time
        ]
    ):
        path = tmp_path / "evals" / f"s{n + 1}" / config / f"seed{seed}.json"
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps({"sweep": record}))
    (tmp_path / "evals" / "s1" / "baseline" / "seed2.json").write_text("{")  # torn
    (tmp_path / "evals" / "s2" / "no_energy" / "seed4.json").write_text(json.dumps({"sweep": None}))
    assert jobs.finished_trial_seconds(tmp_path) == [1600.0, 1200.0]
    assert jobs.trial_seconds(tmp_path / "missing.json") is None
    assert jobs.finished_trial_seconds(tmp_path / "nowhere") == []


def test_paired_seed_values_leave_out_a_trial_missing_either_metric(tmp_path: Path):
    (tmp_path / "results.csv").write_text(
        "scenario,config,seed,distance_to_fire_mean,cells_viewed_mean\n"
        "6,baseline,0,1.5,80\n"
        "6,baseline,1,,90\n"  # no lit fire was ever near: no distance
        "6,baseline,2,1.25,70\n"
        "6,no_proximity,0,3.0,nan\n"
    )
    metrics = ("distance_to_fire_mean", "cells_viewed_mean")
    assert read_seed_values(tmp_path, metrics, paired=True) == {
        (6, "baseline"): {"distance_to_fire_mean": [1.5, 1.25], "cells_viewed_mean": [80.0, 70.0]},
        (6, "no_proximity"): {"distance_to_fire_mean": [], "cells_viewed_mean": []},
    }
    assert read_seed_values(tmp_path, metrics)[(6, "baseline")]["cells_viewed_mean"] == [80.0, 90.0, 70.0]


def test_a_folder_recorded_before_a_field_existed_holds_that_fields_legacy_value(tmp_path: Path):
    # An older sweep's record lacks the fields added since; its trials ran with their legacy
    # values (ADDED_LATER), so today's recipe (actor_distill 1) may not resume into it.
    from uavfire.errors import UserError
    from uavfire.models.config import ADDED_LATER
    from uavfire.sweep.runner import _check_settings

    spec = make_spec({"scenarios": "6", "seeds": 1})
    settings = spec.settings()
    for name in ("actor_distill", "actor_q_weight", "actor_episode_share"):
        del settings["train"]["6"][name]
    (tmp_path / "sweep.json").write_text(json.dumps(settings))
    with pytest.raises(UserError, match=r"scenario 6 training: actor_distill, actor_episode_share"):
        _check_settings(spec, tmp_path)
    # a missing field whose legacy value is today's is no change
    settings = spec.settings()
    assert settings["train"]["6"]["validation_seed"] == ADDED_LATER["validation_seed"]
    del settings["train"]["6"]["validation_seed"]
    (tmp_path / "sweep.json").write_text(json.dumps(settings))
    _check_settings(spec, tmp_path)
