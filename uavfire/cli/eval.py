"""``uavfire eval``: a checkpoint or a baseline over many deterministic episodes.

::

    uavfire eval --scenario 5 --policy lawnmower
    uavfire eval --scenario 5 --policy random --episodes 100 --seed 7 --json runs/eval/s5_random.json
    uavfire eval --scenario 5 --checkpoint runs/s5/checkpoints/ep-01000/model.zip \\
        --json runs/eval/s5.json --csv runs/eval/s5.csv
    uavfire eval --scenario 3 --policy untrained --recipe train/scenario3.yaml --seed 1000
    uavfire eval --scenario 6 --checkpoint runs/ppo-s6/models/policy.pt --seed 7000

A ``.pt`` checkpoint is a policy of the comparison learner, RLlib's PPO (``uavfire ppo``).

``--policy untrained`` flies the network a run of the recipe (``--recipe``, default the
TrainConfig defaults) starts from, before its first gradient step: the control that says
what training adds.

Every episode runs at the last curriculum level (5); episode ``k`` is reset with seed
``S + k`` (``--seed S``), so the same arguments give the same numbers.  A short table goes
to stdout, a progress bar to stderr; ``--json`` writes the summary, ``--csv`` one row per
episode.  The evaluation itself (``evaluate``, re-exported here), what counts as a success
and the summary's keys live in ``uavfire.evaluation``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uavfire.baselines import UNTRAINED
from uavfire.cli.common import (
    add_policy_arguments,
    check_recipe_argument,
    is_rllib_checkpoint,
    untrained_config,
)
from uavfire.errors import UserError
from uavfire.evaluation import (
    EPISODES_PER_WORKER,
    MAX_WORKERS,
    baseline_source,
    checkpoint_policy,
    default_workers,
    evaluate,
    evaluate_in_workers,
    format_table,
    rllib_policy,
    untrained_label,
    untrained_policy,
    write_csv,
    write_json,
)
from uavfire.validation import check_seed

if TYPE_CHECKING:
    from uavfire.models.files import ModelFile

__all__ = ["add_arguments", "checkpoint_of_scenario", "evaluate", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_policy_arguments(parser)
    parser.add_argument("--episodes", type=int, default=500, help="episodes to run (default 500)")
    parser.add_argument("--seed", type=int, default=0, help="episode k is reset with seed + k (default 0)")
    parser.add_argument("--num-drones", type=int, default=2, help="drones in the team (default 2)")
    parser.add_argument(
        "--max-steps", type=int, default=None, help="control steps per episode (default: the env's, 300)"
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes the episodes are split over, with the same per-episode seeds (the numbers "
        f"do not depend on it; the random baseline runs in one); default: the cores, at most one "
        f"per {EPISODES_PER_WORKER} episodes",
    )
    parser.add_argument("--json", type=Path, help="write the summary to this JSON file")
    parser.add_argument("--csv", type=Path, help="write one row per episode to this CSV file")


def run(args: argparse.Namespace) -> int:
    from uavfire.scenarios import get_scenario

    get_scenario(args.scenario)
    if args.episodes < 1:
        raise UserError(f"--episodes must be at least 1, got {args.episodes}")
    if args.max_steps is not None and args.max_steps < 1:
        raise UserError(f"--max-steps must be at least 1, got {args.max_steps}")
    if not 1 <= args.num_drones <= 16:
        raise UserError(f"--num-drones must be in 1..16, got {args.num_drones}")
    check_seed("--seed", args.seed)  # 0..2**32-1, as train's (uavfire.validation.SEED)
    check_recipe_argument(args)
    from uavfire.outputs import check_output_file

    for flag, path in (("--json", args.json), ("--csv", args.csv)):
        if path is not None:
            check_output_file(path, flag)  # before the episodes run, not after
    if args.json is not None and args.csv is not None and args.json.resolve() == args.csv.resolve():
        raise UserError(f"--json and --csv name the same file {str(args.json)!r}")
    overrides: dict[str, Any] = {}
    if args.max_steps is not None:
        overrides["max_steps"] = args.max_steps

    workers = default_workers(args.episodes) if args.workers is None else args.workers
    if not 1 <= workers <= MAX_WORKERS:
        raise UserError(f"--workers must be in 1..{MAX_WORKERS}, got {workers}")
    build: Callable
    if is_rllib_checkpoint(args):
        build = partial(rllib_policy, args.checkpoint, args.scenario, max_steps=args.max_steps)
        label = str(args.checkpoint)
    elif args.checkpoint is not None:
        build = partial(
            checkpoint_policy,
            checkpoint_of_scenario(args.checkpoint, args.scenario),
            args.scenario,
            num_drones=args.num_drones,
            max_steps=args.max_steps,
            trust_pickle=args.trust_pickle,
            selection=args.selection,
        )
        label = str(args.checkpoint)
    elif args.policy == UNTRAINED:
        config = untrained_config(args)
        build = partial(untrained_policy, config, max_steps=args.max_steps, selection=args.selection)
        label = untrained_label(config)
    else:
        build = partial(baseline_source, args.policy, overrides)
        label = args.policy

    summary, rows = evaluate_in_workers(
        args.scenario,
        build,
        workers=workers,
        episodes=args.episodes,
        seed=args.seed,
        num_drones=args.num_drones,
        label=label,
    )
    print(format_table(summary))
    if args.json is not None:
        write_json(args.json, summary)
        print(f"wrote {args.json}")
    if args.csv is not None:
        write_csv(args.csv, rows)
        print(f"wrote {args.csv}")
    return 0


def checkpoint_of_scenario(path: str | Path, scenario: int) -> ModelFile | str | Path:
    """The ``ModelFile`` of the checkpoint at ``path`` (``uavfire.models.files``), its metadata
    read once for the loader; a model trained on another scenario (its ``uavfire.json``, else
    its run's ``config.yaml``) is a ``UserError``.  A file that cannot be read is returned as
    its path, for the loader to report (after the scenario its run's ``config.yaml`` names,
    if any, is checked)."""
    from uavfire.models.config import load_yaml
    from uavfire.models.files import ModelFile, run_config_of

    try:
        model = ModelFile.read(path)
    except (ValueError, FileNotFoundError):
        model = None
    config = None if model is None else model.config
    if model is None and run_config_of(path).is_file():
        config = load_yaml(run_config_of(path))
    if config is not None and config.scenario != scenario:
        raise UserError(f"checkpoint {str(path)!r} was trained on scenario {config.scenario}, not {scenario}")
    return path if model is None else model
