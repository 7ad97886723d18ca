"""``uavfire select RUN``: choose a run's best kept model on validation episodes.

``uavfire train`` does this at its end (``validation_every`` > 0); this command does it for
a run trained before, or again with other settings.  Models already measured with the same
settings are not run again.  Writes ``RUN/validation.csv``, ``RUN/models/best.zip`` and
``RUN/models/best.json`` (``uavfire.training.selection``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from uavfire.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", type=Path, metavar="RUN", help="a run folder of uavfire train")
    parser.add_argument(
        "--episodes", type=int, default=None, help="validation episodes per model (default: the run's, 20)"
    )
    parser.add_argument(
        "--seed", type=int, default=None, help="episode k is reset with seed + k (default: the run's, 10**6)"
    )
    parser.add_argument(
        "--every",
        type=int,
        default=None,
        help="compare the models of every this many episodes, and the last (default: the run's, 100)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes the models are measured in, with the same numbers (default: the cores, "
        "at most one per 20 validation episodes)",
    )


def run(args: argparse.Namespace) -> int:
    from uavfire.evaluation import MAX_WORKERS
    from uavfire.models.config import TrainConfig, load_yaml
    from uavfire.training.checkpoints import RunLock
    from uavfire.training.selection import select_best

    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise UserError(f"--workers must be in 1..{MAX_WORKERS}, got {args.workers}")
    folder = Path(args.run)
    if not (folder / "config.yaml").is_file() or not (folder / "models").is_dir():
        raise UserError(f"{str(folder)!r} is not a run folder with kept models (config.yaml and models/)")
    config = load_yaml(folder / "config.yaml", complete=True)
    # a run that did not choose (validation_every 0, or one older than the choice) gets the default
    every = config.validation_every or TrainConfig().validation_every
    every = args.every if args.every is not None else every
    lock = RunLock(folder)
    lock.acquire()
    try:
        best = select_best(
            folder,
            config,
            episodes=args.episodes,
            seed=args.seed,
            every=every,
            log=print,
            workers=args.workers,
        )
    finally:
        lock.release()
    chosen = folder / "models" / "best.zip"
    print(
        f"  evaluate: uavfire eval --scenario {config.scenario} --checkpoint {chosen} "
        f"--episodes 500 --seed 1000  (episode {best['episode']})"
    )
    return 0
