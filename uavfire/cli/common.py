"""Arguments that several subcommands share: which policy flies (a saved model, a baseline,
or the untrained network of a recipe), and the ``TrainConfig`` fields that ``uavfire train``
and ``uavfire sweep`` both take as flags."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from uavfire.agents.policy import SELECTIONS
from uavfire.baselines import BASELINES, UNTRAINED
from uavfire.errors import UserError
from uavfire.models.config import DEVICES, TrainConfig

TRAIN_FLAGS: dict[str, str] = {
    "scenario": "scenario 1..7",
    "episodes": "training episodes",
    "episodes_per_level": "episodes per curriculum level",
    "max_steps": "episode step limit",
    "learning_starts": "random warm-up transitions",
    "seed": "seed",
    "device": "torch device",
    "num_envs": "simulators stepped together",
    "checkpoint_every": "episodes between checkpoints",
}
"""``TrainConfig`` fields a command may take as flags (``--max-steps`` for ``max_steps``), and
what each sets; the help adds the field's default."""


def add_train_flags(
    parser: argparse.ArgumentParser, fields: Iterable[str], notes: Mapping[str, str] | None = None
) -> None:
    """A flag for each of ``fields`` (:data:`TRAIN_FLAGS`), unset by default (the config then
    decides); its help is what it sets, ``notes``' words for it, and ``TrainConfig``'s default."""
    defaults = {field.name: field.default for field in dataclasses.fields(TrainConfig)}
    for name in fields:
        kind: dict[str, Any] = {"choices": DEVICES} if name == "device" else {"type": int}
        text = f"{TRAIN_FLAGS[name]}{(notes or {}).get(name, '')} (default {defaults[name]})"
        parser.add_argument("--" + name.replace("_", "-"), default=None, help=text, **kind)


def train_flag_values(args: argparse.Namespace, fields: Iterable[str]) -> dict[str, Any]:
    """The ``TrainConfig`` fields among ``fields`` whose flags were given, with their values."""
    return {name: getattr(args, name) for name in fields if getattr(args, name) is not None}


def add_policy_arguments(parser: argparse.ArgumentParser) -> None:
    """``--scenario``, ``--checkpoint PATH | --policy NAME``, ``--recipe`` and ``--trust-pickle``."""
    parser.add_argument("--scenario", type=int, required=True, help="scenario 1..7")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--checkpoint",
        type=Path,
        help="a model .zip saved by uavfire train (APE2-TD3 or TD3), or a .pt policy saved by uavfire ppo",
    )
    source.add_argument(
        "--policy",
        choices=(*BASELINES, UNTRAINED),
        help="a baseline (uavfire.baselines) instead of a checkpoint; untrained: the network "
        "a training run starts from, before its first gradient step",
    )
    parser.add_argument(
        "--recipe",
        type=Path,
        help="with --policy untrained: the TrainConfig YAML whose network flies, e.g. "
        "train/scenario5.yaml (default: the TrainConfig defaults, as uavfire train --scenario N)",
    )
    parser.add_argument(
        "--selection",
        choices=SELECTIONS,
        default=None,
        help="how a trained or untrained network acts: actor (its actor alone), ape2 (APE2's choice "
        "among all candidates), ape2-paper (APE2 with the paper's candidates only: the actor's "
        "action and its scaled copies); default ape2 for APE2 models, actor for plain TD3",
    )
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="load an SB3 zip without uavfire metadata with SB3's loader, which unpickles it "
        "(runs code from the file: only for files you trust)",
    )


def is_rllib_checkpoint(args: argparse.Namespace) -> bool:
    """Whether ``--checkpoint`` names an RLlib PPO policy file (``uavfire ppo``'s ``.pt``;
    ``uavfire.models.rllib``) rather than a model zip.  Such a policy has no APE2 candidates
    and flies as its actor: ``--selection`` other than ``actor``, or ``--trust-pickle``, is a
    ``UserError``."""
    from uavfire.models.rllib import is_policy_file

    if args.checkpoint is None or not is_policy_file(args.checkpoint):
        return False
    if args.selection not in (None, "actor"):
        raise UserError(
            f"--selection {args.selection}: an RLlib PPO policy ({str(args.checkpoint)!r}) has no APE2 "
            "candidates; it flies as its actor (leave --selection out, or pass actor)"
        )
    if args.trust_pickle:
        raise UserError("--trust-pickle goes with SB3 zips; an RLlib policy file holds no pickles")
    return True


def check_recipe_argument(args: argparse.Namespace) -> None:
    """``--recipe`` belongs to ``--policy untrained``, ``--selection`` to a network
    (``--checkpoint`` or ``--policy untrained``) (``UserError`` otherwise)."""
    if args.recipe is not None and args.policy != UNTRAINED:
        raise UserError("--recipe goes with --policy untrained only")
    if args.selection is not None and args.checkpoint is None and args.policy != UNTRAINED:
        raise UserError(
            f"--selection goes with --checkpoint or --policy untrained, not --policy {args.policy}"
        )
    if args.recipe is not None and not args.recipe.is_file():
        raise UserError(f"--recipe {str(args.recipe)!r} is not a file")


def untrained_from_args(
    args: argparse.Namespace, *, max_steps: int | None = None
) -> tuple[Callable, dict[str, Any], str]:
    """``--policy untrained``: the policy factory, env overrides and label of the recipe's
    initialised network (``uavfire.evaluation.untrained_policy``) for ``--scenario`` and
    ``--num-drones``.  A recipe of another scenario is a ``UserError``."""
    from uavfire.evaluation import untrained_label, untrained_policy

    config = untrained_config(args)
    try:
        factory, overrides = untrained_policy(config, max_steps=max_steps, selection=args.selection)
    except ValueError as error:
        raise UserError(str(error)) from None
    return factory, overrides, untrained_label(config)


def untrained_config(args: argparse.Namespace) -> Any:
    """The ``TrainConfig`` whose initialised network ``--policy untrained`` flies: ``--recipe``
    (or the defaults) for ``--scenario`` and ``--num-drones``.  A recipe of another scenario
    is a ``UserError``."""
    from uavfire.models.config import from_mapping, load_yaml

    team = {"scenario": args.scenario, "num_drones": args.num_drones}
    if args.recipe is None:
        config = from_mapping(team)
    else:
        try:
            recipe = load_yaml(args.recipe)
            if recipe.scenario != args.scenario:
                raise UserError(
                    f"--recipe {str(args.recipe)!r} is scenario {recipe.scenario}'s, not {args.scenario}'s"
                )
            config = from_mapping({"num_drones": args.num_drones}, recipe)
        except ValueError as error:
            raise UserError(str(error)) from None
    return config
