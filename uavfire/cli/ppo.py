"""``uavfire ppo``: the comparison learner, RLlib's multi-agent PPO on the PettingZoo env
(``uavfire.training.ppo``), into a run folder whose ``models/policy.pt`` ``uavfire eval``
and ``uavfire render`` fly.

::

    uavfire ppo --scenario 6 --minutes 30 --out runs/ppo-s6
    uavfire eval --scenario 6 --checkpoint runs/ppo-s6/models/policy.pt --seed 7000

The env, discount, curriculum and network widths come from the recipe (defaults <
``--config FILE.yaml`` < the flags); PPO's own settings from :class:`PPOSettings`, each a flag
(``--train-batch-size``).  It stops at ``--minutes``, ``--iterations`` or the recipe's
episodes, whichever comes first.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from uavfire.cli.common import add_train_flags, train_flag_values
from uavfire.errors import UserError
from uavfire.models.config import from_mapping, load_yaml
from uavfire.outputs import check_output_dir, out_folder_argument

FLAGS = ("scenario", "episodes", "episodes_per_level", "max_steps", "seed")
"""The ``TrainConfig`` fields ``uavfire ppo`` takes as flags."""


def _settings_fields() -> list[dataclasses.Field]:
    from uavfire.training.ppo import PPOSettings

    return list(dataclasses.fields(PPOSettings))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_train_flags(parser, FLAGS)
    parser.add_argument(
        "--config", type=Path, default=None, help="YAML file of TrainConfig overrides (the env)"
    )
    parser.add_argument("--out", type=out_folder_argument, required=True, help="run folder, new or empty")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    for field in _settings_fields():  # a flag for each PPOSettings field
        kind = float if "float" in str(field.type) else int
        parser.add_argument(
            "--" + field.name.replace("_", "-"),
            type=kind,
            default=None,
            help=f"{field.metadata['help']} (default {field.default})",
        )


def resolve(args: argparse.Namespace) -> tuple[Any, Any, Path]:
    """The recipe, the PPO settings and the run folder; user mistakes raise ``UserError``."""
    from uavfire.scenarios import get_scenario
    from uavfire.training.ppo import PPOSettings

    overrides = train_flag_values(args, FLAGS)
    try:
        config = (
            load_yaml(args.config, then=overrides) if args.config is not None else from_mapping(overrides)
        )
        given = {
            f.name: getattr(args, f.name) for f in _settings_fields() if getattr(args, f.name) is not None
        }
        settings = PPOSettings(**given)
    except ValueError as error:
        raise UserError(str(error)) from None
    get_scenario(config.scenario)
    check_output_dir(args.out, "--out")
    return config, settings, Path(args.out)


def run(args: argparse.Namespace) -> int:
    from uavfire.training.ppo import train_ppo

    config, settings, run_dir = resolve(args)
    try:
        last = train_ppo(config, settings, run_dir, progress=not args.quiet)
    except ValueError as error:  # a folder that holds other files
        raise UserError(str(error)) from None
    print(
        f"uavfire ppo: done: {run_dir} ({last['iteration']} iterations, {last['episodes']} episodes, "
        f"{last['wall_s']:.0f} s)\n"
        f"  evaluate: uavfire eval --scenario {config.scenario} --checkpoint {last['policy']} --episodes 500",
        file=sys.stderr,
    )
    return 0
