"""``uavfire train --scenario N``: the command line of a training run.

Precedence: defaults < ``--config FILE.yaml`` (``train/scenarioN.yaml`` hold the
defaults of each scenario) < explicit flags.  The run folder's layout is described in
``uavfire.training.trainer``; what follows the training (the choice of the best model, the
figures, the video) is :func:`finish_run`, which ``uavfire sweep`` runs after each trial's
training too.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path
from typing import Any

from uavfire.cli.common import add_train_flags, train_flag_values
from uavfire.errors import UserError
from uavfire.models.config import TrainConfig, from_mapping, load_yaml
from uavfire.observation import LAST_CURRICULUM_LEVEL
from uavfire.outputs import check_fresh_folder, check_output_dir, out_folder_argument
from uavfire.training.checkpoints import RunLock, latest_checkpoint
from uavfire.training.trainer import Trainer, log

FLAGS = (
    "scenario",
    "episodes",
    "episodes_per_level",
    "max_steps",
    "learning_starts",
    "seed",
    "device",
    "num_envs",
    "checkpoint_every",
)
"""The ``TrainConfig`` fields ``uavfire train`` takes as flags (``uavfire.cli.common.TRAIN_FLAGS``)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_train_flags(parser, FLAGS[:6])
    parser.add_argument(
        "--out",
        type=out_folder_argument,
        default=None,
        help="run folder, new or empty (default runs/<scenario>-<time>)",
    )
    parser.add_argument("--config", type=Path, default=None, help="YAML file of TrainConfig overrides")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    add_train_flags(parser, FLAGS[6:8])
    parser.add_argument("--no-ape2", action="store_true", help="plain TD3 with Gaussian exploration noise")
    parser.add_argument("--no-video", action="store_true", help="skip the final video")
    parser.add_argument(
        "--overlap",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="gradient steps in a second process while this one collects (two cores; a seeded "
        "run then does not repeat bit for bit) (default: the config's, off)",
    )
    add_train_flags(parser, FLAGS[8:])


def _cli_overrides(args: argparse.Namespace) -> dict[str, Any]:
    overrides = train_flag_values(args, FLAGS)
    if args.no_ape2:  # plain TD3: no APE2 choice to distil or label with
        overrides.update(ape2=False, actor_distill=0.0, actor_episode_share=0.0)
    if args.no_video:
        overrides["video"] = False
    if args.overlap is not None:
        overrides["overlap"] = args.overlap
    return overrides


def resolve(args: argparse.Namespace) -> tuple[TrainConfig, Path, bool]:
    """The config, the run folder and whether to resume; user mistakes raise ``UserError``."""
    from uavfire.scenarios import get_scenario

    overrides = _cli_overrides(args)
    if args.resume:
        if args.out is None:
            raise UserError("--resume needs --out DIR, the run folder to continue")
        run_dir = Path(args.out)
        if not run_dir.is_dir():
            raise UserError(f"--resume: {str(run_dir)!r} is not a run folder")
        check_output_dir(run_dir, "--out")
        _refuse_if_running(run_dir)
        if latest_checkpoint(run_dir) is None:
            raise UserError(f"no checkpoint to resume from in {run_dir / 'checkpoints'}")
        config = load_yaml(run_dir / "config.yaml", complete=True)
        if args.config is not None:
            config = load_yaml(args.config, config)
        # A resumed run keeps its settings; only the budget, checkpoints and video may change.
        changed = {k: v for k, v in overrides.items() if k not in RESUMABLE}
        changed = {k: v for k, v in changed.items() if getattr(config, k) != v}
        if changed:
            raise UserError(f"--resume keeps the run's config; these differ from it: {sorted(changed)}")
        config = from_mapping({k: v for k, v in overrides.items() if k in RESUMABLE}, config)
        return config, run_dir, True
    if args.config is not None:
        config = load_yaml(args.config, then=overrides)  # the flags win, and the whole is checked
    else:
        config = from_mapping(overrides)
    get_scenario(config.scenario)
    run_dir = args.out or Path("runs") / f"{config.scenario}-{time.strftime('%Y%m%d-%H%M%S')}"
    check_output_dir(run_dir, "--out")
    _refuse_if_running(Path(run_dir))
    if (run_dir / "metrics.csv").exists() or (run_dir / "checkpoints").exists():
        raise UserError(f"{run_dir} already holds a run: pass --resume to continue it, or another --out")
    check_fresh_folder(run_dir, "--out", markers=RUN_MARKERS, command="uavfire train")
    return config, Path(run_dir), False


RUN_MARKERS = ("metrics.csv", "checkpoints", "config.yaml")
"""What a run folder holds from its start on (a folder without them is not a run)."""
RESUMABLE = ("episodes", "video", "checkpoint_every", "overlap")
"""Config fields a resumed run may change."""


def _refuse_if_running(run_dir: Path) -> None:
    lock = RunLock(run_dir)
    pid = lock.holder()
    if pid is not None:
        raise lock.busy(pid)


def run(args: argparse.Namespace) -> int:
    config, run_dir, resume = resolve(args)
    Trainer(config, run_dir, resume=resume).train(then=functools.partial(finish_run, config, run_dir))
    best = run_dir / "models" / "best.zip"
    if config.validation_every == 0 or not best.is_file():
        best = latest_checkpoint(run_dir) / "model.zip"
    model = best
    print(
        f"uavfire train: done: {run_dir}\n"
        f"  evaluate: uavfire eval --scenario {config.scenario} --checkpoint {model} --episodes 500\n"
        f"  render:   uavfire render --scenario {config.scenario} --checkpoint {model} "
        f"--out {run_dir}/videos/eval.mp4",
        file=sys.stderr,
    )
    return 0


def finish_run(
    config: TrainConfig, run_dir: Path, model: Any, *, validation_workers: int | None = None
) -> None:
    """What follows the training of the run of ``config`` in ``run_dir`` (``Trainer.train``'s
    ``then``, in the run's lock and log): the choice of its best kept model (with
    ``validation_every`` > 0, ``uavfire.training.selection``, over ``validation_workers``
    processes; None: the cores), its figures (``uavfire.viz.figures``) and, with ``video``,
    ``videos/final.mp4`` of the chosen model (else of ``model``, the trained one).  A failure
    of any of them is logged and the run kept."""
    from uavfire.viz.figures import make_figures

    best = None
    if config.validation_every > 0:
        from uavfire.training.selection import select_best

        try:
            best = select_best(run_dir, config, log=log.info, workers=validation_workers)
        except Exception as error:  # the trained run is kept; the choice can be redone
            log.warning(
                "choosing the best model failed (%s: %s); the run is kept: uavfire select %s chooses again",
                type(error).__name__,
                error,
                run_dir,
            )
    try:
        paths = make_figures(run_dir)
        log.info("figures: %s", ", ".join(str(p) for p in paths))
    except Exception as error:  # a figure failure must not lose the run
        log.warning("figures failed: %s: %s", type(error).__name__, error)
    if config.video:
        _video(config, run_dir, model, best is not None)


def _video(config: TrainConfig, run_dir: Path, model: Any, chosen: bool) -> None:
    """``videos/final.mp4``: ``models/best.zip`` when ``chosen``, else ``model``, flying one
    episode at the last curriculum level."""
    c = config
    try:
        from uavfire.viz.video import record_episodes
    except ImportError as error:
        log.warning("no video: uavfire.viz.video.record_episodes is unavailable (%s)", error)
        return
    overrides = {**c.env_kwargs(), "curriculum_level": LAST_CURRICULUM_LEVEL}
    try:
        if chosen:
            from uavfire.models.files import load_team_policy

            policy = load_team_policy(
                run_dir / "models" / "best.zip", c.scenario, num_drones=c.num_drones, env_overrides=overrides
            )
        else:
            policy = final_policy(model, c)
        path = record_episodes(
            c.scenario,
            policy,
            run_dir / "videos" / "final.mp4",
            episodes=1,
            steps=c.max_steps,
            seed=c.seed,
            env_overrides=overrides,
            num_drones=c.num_drones,
        )
        log.info("video: %s", path)
    except Exception as error:  # a rendering failure must not lose the run
        log.warning("video failed (the run is kept): %s: %s", type(error).__name__, error)


def final_policy(model: Any, config: TrainConfig) -> Any:
    """The trained team policy, obs (N, D) float32 → actions (N, 3): deterministic APE2
    selection when the run used APE2, the actor alone otherwise (``uavfire.agents.policy``)."""
    from uavfire.agents.policy import team_policy

    return team_policy(
        model,
        config.scenario if config.ape2 else None,
        num_drones=config.num_drones,
        env_overrides={**config.env_kwargs(), "curriculum_level": LAST_CURRICULUM_LEVEL},
    )
