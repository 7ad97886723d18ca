"""``uavfire sweep``: train and evaluate every (scenario, configuration, seed) of a grid as
Ray Tune trials, then write ``results.csv``, ``summary.csv``, ``results.md`` and the figures.

    uavfire sweep --spec eval/sweep.yaml --out results/sweep                 # 6 scenarios × 5 seeds
    uavfire sweep --spec eval/ablation.yaml --out results/sweep              # + the 6 × 10 ablated cells
    uavfire sweep --scenarios 6 --seeds 2 --configs baseline,no_discovery --episodes 200 --out runs/s6
    uavfire sweep --spec eval/sweep.yaml --out results/sweep --address auto  # on a running Ray cluster
    uavfire sweep --spec eval/sweep-team.yaml --check-warmup              # where each warm-up ends

Precedence: built-in defaults < ``--spec FILE.yaml`` (its ``train``, then its
``train_by_scenario``) < flags.  Rerunning the same command
skips finished trials and resumes interrupted ones (``uavfire.sweep.runner``).
"""

from __future__ import annotations

import argparse
import functools
import signal
from pathlib import Path
from typing import Any

from uavfire.cli.common import add_train_flags, train_flag_values
from uavfire.errors import Interrupted, UserError
from uavfire.outputs import check_fresh_folder, out_folder_argument

TRAIN_FIELDS = ("episodes", "episodes_per_level", "max_steps", "learning_starts")
"""The ``TrainConfig`` fields ``uavfire sweep`` takes as flags, for every trial
(``uavfire.cli.common.TRAIN_FLAGS``)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--spec", type=Path, help="sweep YAML (eval/sweep.yaml); flags override it")
    parser.add_argument("--scenarios", help="scenarios, e.g. 1-6 or 1,3,5 (default 1-6)")
    parser.add_argument(
        "--seeds", help="a count N (seeds 0..N-1) or a list/range such as 5,6 or 0-4 (default 5)"
    )
    parser.add_argument(
        "--configs",
        help="baseline, all (the paper's 11) or names such as baseline,no_discovery (default baseline)",
    )
    add_train_flags(
        parser, TRAIN_FIELDS, notes={"episodes": " per trial", "max_steps": ", training and evaluation"}
    )
    parser.add_argument("--eval-episodes", type=int, help="evaluation episodes per trial (default 500)")
    parser.add_argument("--eval-seed", type=int, help="evaluation episode k uses seed S + k (default 1000)")
    parser.add_argument(
        "--out",
        type=out_folder_argument,
        help="sweep folder, new or empty or an earlier sweep's (rerun with it to resume); required",
    )
    parser.add_argument(
        "--address", help="an existing Ray cluster: auto or ray://HOST:PORT (default: local Ray)"
    )
    parser.add_argument(
        "--num-cpus", type=int, help="cores of the local Ray (default: all of this machine's)"
    )
    parser.add_argument("--cpus-per-trial", type=float, help="cores each trial reserves (default 1)")
    parser.add_argument("--max-failures", type=int, help="retries of a failed trial (default 1)")
    parser.add_argument(
        "--no-baselines", action="store_true", help="skip the heuristic baselines' evaluation"
    )
    parser.add_argument(
        "--check-warmup",
        action="store_true",
        help="train nothing: fly each scenario's random warm-up as its trials would and print the "
        "episode where it ends (no --out)",
    )


def resolve(args: argparse.Namespace):
    """The validated ``SweepSpec``; user mistakes raise ``UserError`` / ``ValueError``."""
    from uavfire.sweep.spec import load_spec, make_spec

    data: dict[str, Any] = load_spec(args.spec) if args.spec is not None else {}
    for flag in (
        "scenarios",
        "seeds",
        "configs",
        "eval_episodes",
        "eval_seed",
        "cpus_per_trial",
        "max_failures",
    ):
        value = getattr(args, flag)
        if value is not None:
            data[flag] = value
    flags = train_flag_values(args, TRAIN_FIELDS)
    data["train"] = {**(data.get("train") or {}), **flags}
    if flags and isinstance(data.get("train_by_scenario"), dict):  # a flag sets every trial's value
        data["train_by_scenario"] = {
            scenario: {k: v for k, v in own.items() if k not in flags} if isinstance(own, dict) else own
            for scenario, own in data["train_by_scenario"].items()
        }
    if args.no_baselines:
        data["baselines"] = []
    if args.num_cpus is not None and args.num_cpus < 1:
        raise UserError(f"--num-cpus must be at least 1, got {args.num_cpus}")
    if args.address is not None and args.num_cpus is not None:
        raise UserError("--num-cpus sizes a local Ray; a cluster (--address) has its own")
    return make_spec(data)


def check_warmup(spec) -> int:
    """Print where each scenario's warm-up ends under ``spec`` (its first seed's trial)."""
    from uavfire.sweep.spec import BASELINE_CONFIG
    from uavfire.training.warmup import describe, warmup_end

    for scenario in spec.scenarios:
        config = spec.trial_config(scenario, BASELINE_CONFIG, spec.seeds[0])
        print(describe(warmup_end(config, seed=spec.seeds[0]), config), flush=True)
    return 0


def run(args: argparse.Namespace) -> int:
    spec = resolve(args)
    if args.check_warmup:
        if args.out is not None:
            raise UserError("--check-warmup trains nothing and writes no folder: drop --out")
        return check_warmup(spec)
    if args.out is None:
        raise UserError("--out is required: the sweep folder (new, empty, or an earlier sweep's to resume)")
    check_fresh_folder(args.out, "--out", markers=("sweep.json",), command="uavfire sweep")
    try:
        import ray  # noqa: F401
        from ray import tune  # noqa: F401
    except ImportError:
        raise UserError("uavfire sweep needs Ray Tune: pip install -e '.[ray]' (or make setup)") from None
    from uavfire.cli.train import finish_run
    from uavfire.sweep.jobs import run_payload
    from uavfire.sweep.runner import run_sweep

    # a trial holds one core: its model choice runs in its own process
    runner = functools.partial(
        run_payload, after_training=functools.partial(finish_run, validation_workers=1)
    )
    report = run_sweep(spec, args.out, address=args.address, num_cpus=args.num_cpus, runner=runner)
    for path in report.written:
        print(path)
    if report.unfinished:  # Ray Tune stops its trials on Ctrl-C and returns: say so as a signal would
        raise Interrupted(
            f"interrupted: {len(report.unfinished)} job(s) unfinished; rerun the same command to resume",
            signal.SIGINT,
        )
    return 1 if report.failed else 0
