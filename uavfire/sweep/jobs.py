"""What one sweep trial does, in any process (a Ray worker or this one): train, resuming
from the run folder's checkpoint when there is one, then evaluate the run's chosen model
(``models/best.zip``, ``uavfire.training.selection``) as ``uavfire eval`` does — or, for a
``ppo`` sweep, train RLlib's PPO and evaluate its policy file; or evaluate
a scenario's baselines (heuristics, and the untrained network of the scenario's recipe).
Results are written atomically and a
finished result is never rewritten.

A job is described by a *payload*, a plain mapping built on the driver
(:func:`train_payload`, :func:`baselines_payload`), so a worker on another machine needs
the package and the sweep folder (a shared file system), not the driver's files.
"""

from __future__ import annotations

import functools
import shutil
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from uavfire.baselines import UNTRAINED
from uavfire.evaluation import (
    CRASH_CAUSES,
    STATISTICS,
    TEAM_STATISTICS,
    checkpoint_policy,
    evaluate,
    rllib_policy,
    untrained_label,
    untrained_policy,
    write_json,
)
from uavfire.fileio import read_json
from uavfire.sweep.spec import Job, SweepSpec

SUMMARY_KEYS = ("scenario", "policy", "episodes", "seed", "success_rate", "no_avoidable_crash_rate")


def run_dir(out: Path, job: Job) -> Path:
    return Path(out) / "runs" / f"s{job.scenario}" / job.config / f"seed{job.seed}"


def eval_path(out: Path, job: Job) -> Path:
    return Path(out) / "evals" / f"s{job.scenario}" / job.config / f"seed{job.seed}.json"


def baseline_path(out: Path, scenario: int, name: str) -> Path:
    return Path(out) / "baselines" / f"s{scenario}" / f"{name}.json"


def read_complete(path: Path, *, scenario: int, episodes: int, seed: int) -> dict[str, Any] | None:
    """The evaluation summary at ``path`` if it is whole and of these settings, else None."""
    try:
        summary = read_json(path, "evaluation summary")
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or any(key not in summary for key in SUMMARY_KEYS):
        return None
    if (summary["scenario"], summary["episodes"], summary["seed"]) != (scenario, episodes, seed):
        return None
    causes = summary.get("crash_causes")
    if not isinstance(causes, dict) or set(causes) != set(CRASH_CAUSES):
        return None
    required = [key for key in STATISTICS if key not in TEAM_STATISTICS]  # older evaluations lack those
    if any(not isinstance(summary.get(key), dict) or "mean" not in summary[key] for key in required):
        return None
    return summary


def flatten(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics of an evaluation summary as one flat row: ``episodes``, ``eval_seed``,
    the rates, ``crash_causes_<cause>``, and ``<statistic>_mean`` / ``_sd``."""
    row: dict[str, Any] = {"episodes": summary["episodes"], "eval_seed": summary["seed"]}
    for key, value in summary.items():
        if key in ("scenario", "policy", "episodes", "seed", "sweep"):
            continue
        if isinstance(value, dict):
            row.update({f"{key}_{inner}": item for inner, item in value.items()})
        else:
            row[key] = value
    return row


# ---------------------------------------------------------------- payloads (built on the driver)
def train_payload(spec: SweepSpec, job: Job, out: Path) -> dict[str, Any]:
    config = spec.trial_config(job.scenario, job.config, job.seed)
    return {
        "kind": "train",
        "name": job.name,
        "scenario": job.scenario,
        "config": job.config,
        "seed": job.seed,
        "train": config.to_dict(),
        "run_dir": str(run_dir(out, job).resolve()),
        "eval_json": str(eval_path(out, job).resolve()),
        "eval_episodes": spec.eval_episodes,
        "eval_seed": spec.eval_seed,
        "learner": spec.learner,
        "ppo": spec.ppo_settings().to_dict() if spec.learner == "ppo" else {},
    }


def baselines_payload(spec: SweepSpec, job: Job, out: Path) -> dict[str, Any]:
    config = spec.trial_config(job.scenario, "baseline", 0)
    return {
        "kind": "baselines",
        "name": job.name,
        "scenario": job.scenario,
        "baselines": list(spec.baselines),
        "paths": {name: str(baseline_path(out, job.scenario, name).resolve()) for name in spec.baselines},
        "env_overrides": {**config.env_overrides, "max_steps": config.max_steps},
        "num_drones": config.num_drones,
        "train": config.to_dict(),  # the untrained baseline's recipe (seed 0)
        "eval_episodes": spec.eval_episodes,
        "eval_seed": spec.eval_seed,
    }


def payload_done(payload: Mapping[str, Any]) -> bool:
    """Whether everything the job would write is already there and whole."""
    settings = {
        "scenario": payload["scenario"],
        "episodes": payload["eval_episodes"],
        "seed": payload["eval_seed"],
    }
    if payload["kind"] == "baselines":
        return all(read_complete(Path(path), **settings) is not None for path in payload["paths"].values())
    return read_complete(Path(payload["eval_json"]), **settings) is not None


def trial_seconds(path: Path) -> float | None:
    """How long the finished training trial whose evaluation JSON is ``path`` took (its
    training and its evaluation, from the file's ``sweep`` record), or None when unknown."""
    try:
        record = read_json(path, "evaluation summary")["sweep"]
        seconds = float(record["train_wall_s"]) + float(record["eval_wall_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return seconds if 0 < seconds < float("inf") else None


def finished_trial_seconds(out: Path) -> list[float]:
    """:func:`trial_seconds` of every finished trial in the sweep folder ``out``, whichever
    grid ran it (a grown grid's new cells are paced by the trials before them)."""
    found = (trial_seconds(path) for path in sorted(Path(out).glob("evals/s*/*/seed*.json")))
    return [seconds for seconds in found if seconds is not None]


# ---------------------------------------------------------------- running (in a worker)
def run_payload(payload: Mapping[str, Any], after_training: Callable | None = None) -> dict[str, Any]:
    """Run one job; returns its metrics (numbers) for Ray Tune.  ``after_training(config,
    run_dir, model)`` runs after a trial's training, in its run folder's lock and log (``uavfire
    sweep``'s is ``uavfire train``'s: the model choice, the run's figures, its video)."""
    if payload["kind"] == "baselines":
        return _run_baselines(payload)
    if payload["kind"] == "train":
        return _run_train(payload, after_training)
    raise ValueError(f"unknown job kind {payload['kind']!r}")


def trained_episodes(folder: Path) -> tuple[int, float] | None:
    """(episodes, training seconds) of the run's latest checkpoint, or None without one."""
    from uavfire.training.checkpoints import STATE, latest_checkpoint

    checkpoint = latest_checkpoint(folder)
    if checkpoint is None:
        return None
    state = read_json(checkpoint / STATE, "checkpoint state")
    return int(state["episode"]), float(state["elapsed_s"])


def _run_train(payload: Mapping[str, Any], after_training: Callable | None = None) -> dict[str, Any]:
    from uavfire.models.config import from_mapping
    from uavfire.models.files import gradient_updates
    from uavfire.training.checkpoints import latest_checkpoint
    from uavfire.training.selection import BEST_MODEL, select_best
    from uavfire.training.trainer import Trainer

    scenario = int(payload["scenario"])
    settings = {"scenario": scenario, "episodes": payload["eval_episodes"], "seed": payload["eval_seed"]}
    out_json = Path(payload["eval_json"])
    done = read_complete(out_json, **settings)
    if done is not None:  # a retry after the evaluation was written: nothing to redo
        return flatten(done)
    config = from_mapping(dict(payload["train"]))
    folder = Path(payload["run_dir"])
    if payload.get("learner", "td3") == "ppo":
        return _run_ppo(payload, config, folder)
    then = None if after_training is None else functools.partial(after_training, config, folder)
    progress = trained_episodes(folder)
    if progress is None:
        if folder.exists():  # an attempt killed before its first checkpoint: start afresh
            shutil.rmtree(folder)
        Trainer(config, folder, resume=False).train(then=then)
    elif progress[0] < config.episodes:
        Trainer(config, folder, resume=True).train(then=then)
    episodes, wall = trained_episodes(folder)
    model, selected = latest_checkpoint(folder) / "model.zip", episodes
    if config.validation_every > 0:
        # ``after_training`` chose; a retry after a kill during the choice finishes it
        # (models already measured are not run again)
        best = select_best(folder, config, progress=False, workers=1)  # a trial holds one core
        model, selected = folder / "models" / BEST_MODEL, int(best["episode"])
    updates = gradient_updates(model)

    started = time.perf_counter()
    summary = _evaluate_model(model, config, payload)
    summary["sweep"] = _sweep_record(payload, folder, episodes, selected, wall, started)
    if updates is not None:
        summary["sweep"]["trained"] = updates > 0
    write_json(out_json, summary)
    return flatten(summary)


def _run_ppo(payload: Mapping[str, Any], config, folder: Path) -> dict[str, Any]:
    """A ``ppo`` trial: ``uavfire ppo`` into the run folder (a run that did not end is begun
    again: PPO runs do not resume), then ``uavfire eval`` of its policy file."""
    from uavfire.training.ppo import POLICY_FILE, PPOSettings, finished_run, train_ppo

    settings = PPOSettings(**payload["ppo"])
    last = finished_run(folder, config, settings)
    if last is None:
        if folder.exists():
            shutil.rmtree(folder)
        last = train_ppo(config, settings, folder, progress=False)
    started = time.perf_counter()
    factory, overrides = rllib_policy(
        folder / POLICY_FILE, int(payload["scenario"]), max_steps=config.max_steps
    )
    summary = _evaluate_policy(factory, overrides, config, payload, f"ppo {payload['config']}")
    episodes = int(last["episodes"])
    summary["sweep"] = _sweep_record(payload, folder, episodes, episodes, float(last["wall_s"]), started)
    summary["sweep"]["learner"] = "ppo"
    write_json(Path(payload["eval_json"]), summary)
    return flatten(summary)


def _sweep_record(
    payload: Mapping[str, Any], folder: Path, episodes: int, selected: int, wall: float, started: float
) -> dict[str, Any]:
    """An evaluation's ``sweep`` record: the trial, its training and the time since ``started``."""
    return {
        "config": payload["config"],
        "seed": int(payload["seed"]),
        "train_episodes": episodes,
        "selected_episode": selected,
        "train_wall_s": wall,
        "eval_wall_s": time.perf_counter() - started,
        "run_dir": str(folder),
    }


def _evaluate_policy(factory, overrides, config, payload: Mapping[str, Any], label: str) -> dict[str, Any]:
    """``uavfire.evaluation.evaluate`` of a policy factory on the trial's held-out episodes."""
    summary, _ = evaluate(
        int(payload["scenario"]),
        factory,
        episodes=int(payload["eval_episodes"]),
        seed=int(payload["eval_seed"]),
        num_drones=config.num_drones,
        overrides=overrides,
        progress=False,
        label=f"{label} seed {payload['seed']}",
    )
    return summary


ACTOR_ALONE = "actor_alone"
"""Key of an APE2 trial's second evaluation, its actor alone (``--selection actor``)."""
ACTOR_ALONE_KEYS = ("success_rate", "no_avoidable_crash_rate", *STATISTICS)


def _evaluate_model(model: Path, config, payload: Mapping[str, Any]) -> dict[str, Any]:
    """``uavfire eval --checkpoint MODEL``: the trained env, the run's episode length, the
    model's default selection; an APE2 model is also evaluated with its actor alone on the
    same episodes, kept under :data:`ACTOR_ALONE` (rates, and each statistic's mean)."""
    from uavfire.models.files import ModelFile

    scenario = int(payload["scenario"])
    summaries = {}
    model_file = ModelFile.read(model)
    for selection in (None, "actor") if config.ape2 else (None,):
        factory, overrides = checkpoint_policy(
            model_file,
            scenario,
            num_drones=config.num_drones,
            max_steps=config.max_steps,
            selection=selection,
        )
        summaries[selection] = _evaluate_policy(factory, overrides, config, payload, payload["config"])
    summary = summaries[None]
    if "actor" in summaries:
        alone = summaries["actor"]
        summary[ACTOR_ALONE] = {
            key: alone[key]["mean"] if key in STATISTICS else alone[key] for key in ACTOR_ALONE_KEYS
        }
    return summary


def _run_baselines(payload: Mapping[str, Any]) -> dict[str, Any]:
    from uavfire.models.config import from_mapping

    scenario = int(payload["scenario"])
    settings = {"scenario": scenario, "episodes": payload["eval_episodes"], "seed": payload["eval_seed"]}
    metrics: dict[str, Any] = {}
    for name in payload["baselines"]:
        path = Path(payload["paths"][name])
        summary = read_complete(path, **settings)
        if summary is None:
            policy, overrides, label = name, dict(payload["env_overrides"]), None
            if name == UNTRAINED:
                config = from_mapping(dict(payload["train"]))
                policy, overrides = untrained_policy(config, max_steps=config.max_steps)
                label = untrained_label(config)
            summary, _ = evaluate(
                scenario,
                policy,
                episodes=int(payload["eval_episodes"]),
                seed=int(payload["eval_seed"]),
                num_drones=int(payload["num_drones"]),
                overrides=overrides,
                progress=False,
                label=label,
            )
            write_json(path, summary)
        metrics[f"{name}_success_rate"] = summary["success_rate"]
    return metrics
