"""``uavfire render``: an MP4 of a policy flying one scenario, rendered off-screen.

    uavfire render --scenario 5 --policy random --out runs/demo/s5_random.mp4
    uavfire render --scenario 5 --checkpoint runs/s5/checkpoints/final.zip --out s5.mp4 --camera top
    uavfire render --scenario 3 --policy untrained --out runs/demo/s3_untrained.mp4

One frame at each reset and one per control step (0.4 s of simulated time): ``--fps 2.5``
plays in real time, the default 10 at four times real time.  ``--steps N`` control steps are
rendered per ``--episodes`` take: an episode that ends sooner (a crash, or the step limit)
is logged with its reason and step and the next episode continues the video, unless
``--stop-at-episode-end``.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from uavfire.baselines import UNTRAINED
from uavfire.cli.common import (
    add_policy_arguments,
    check_recipe_argument,
    is_rllib_checkpoint,
    untrained_from_args,
)
from uavfire.rendering import RenderOptions
from uavfire.viz.video import FRAMES

log = logging.getLogger(__name__)

CAMERAS = ("overview", "top", "chase")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_policy_arguments(parser)
    parser.add_argument("--out", type=Path, required=True, help="the MP4 to write")
    parser.add_argument(
        "--steps",
        type=int,
        default=300,
        help="control steps per take (default 300); an episode that ends sooner is followed by the next",
    )
    parser.add_argument("--episodes", type=int, default=1, help="takes, one after another (default 1)")
    parser.add_argument(
        "--stop-at-episode-end",
        action="store_true",
        help="end a take when its episode ends (a crash) instead of starting the next episode",
    )
    parser.add_argument("--seed", type=int, default=0, help="episode k is reset with seed + k (default 0)")
    parser.add_argument("--num-drones", type=int, default=2, help="drones in the team (default 2)")
    parser.add_argument(
        "--width",
        type=int,
        default=FRAMES.width,
        help=f"frame width in pixels, even (default {FRAMES.width})",
    )
    parser.add_argument(
        "--height",
        type=int,
        default=FRAMES.height,
        help=f"frame height in pixels, even (default {FRAMES.height})",
    )
    parser.add_argument("--fps", type=int, default=10, help="frames per second of the video (default 10)")
    parser.add_argument(
        "--camera",
        default=FRAMES.camera,
        help=f"one of {', '.join(CAMERAS)} (chase follows drone 0), or a model camera such as "
        f"drone_1/chase (default {FRAMES.camera})",
    )
    parser.add_argument("--shadows", action="store_true", help="cast shadows (slower on a CPU)")


def run(args: argparse.Namespace) -> int:
    from uavfire.errors import UserError
    from uavfire.rendering import GLBackendError
    from uavfire.viz.video import make_policy

    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)  # absl installs its own
    check_arguments(args)
    overrides: dict = {}
    if is_rllib_checkpoint(args):
        from uavfire.evaluation import rllib_policy

        factory, overrides = rllib_policy(args.checkpoint, args.scenario)
        policy = factory(None, args.seed)
    elif args.checkpoint is not None:
        from uavfire.models.files import ModelFile, load_team_policy

        model = ModelFile.read(args.checkpoint)
        overrides = model.env_overrides
        policy = load_team_policy(
            model,
            args.scenario,
            num_drones=args.num_drones,
            env_overrides=overrides,
            trust_pickle=args.trust_pickle,
            selection=args.selection,
        )
    elif args.policy == UNTRAINED:
        factory, overrides, _ = untrained_from_args(args)
        policy = factory(None, args.seed)
    else:
        policy = make_policy(args.policy, scenario=args.scenario, num_drones=args.num_drones, seed=args.seed)
    started = time.perf_counter()
    try:
        path = _record(args, policy, overrides)
    except GLBackendError as error:
        raise UserError(str(error)) from error
    log.info("uavfire render: %s (%.1f s)", path, time.perf_counter() - started)
    return 0


def check_arguments(args: argparse.Namespace) -> None:
    """Every flag checked before a policy loads or a frame is drawn (``UserError``)."""
    from uavfire.errors import UserError
    from uavfire.outputs import check_output_file
    from uavfire.scenarios import get_scenario
    from uavfire.validation import check_seed

    get_scenario(args.scenario)
    if args.out.suffix.lower() != ".mp4":
        raise UserError(f"--out must end in .mp4, got {str(args.out)!r}")
    for flag, value, low, high in (
        ("--steps", args.steps, 1, MAX_STEPS),
        ("--episodes", args.episodes, 1, MAX_TAKES),
        ("--num-drones", args.num_drones, 1, 16),
        ("--width", args.width, 16, MAX_WIDTH),
        ("--height", args.height, 16, MAX_HEIGHT),
        ("--fps", args.fps, 1, 240),
    ):
        if not low <= value <= high:
            raise UserError(f"{flag} must be in {low}..{high}, got {value}")
    if args.width % 2 or args.height % 2:
        size = f"{args.width} x {args.height}"
        raise UserError(f"--width and --height must be even (H.264 yuv420p), got {size}")
    check_seed("--seed", args.seed)  # 0..2**32-1, as train's (uavfire.validation.SEED)
    check_recipe_argument(args)
    check_output_file(args.out, "--out")


MAX_STEPS = 100_000
"""Control steps of one take: 11 hours of simulated flight, 2.8 hours of video at 10 fps."""
MAX_TAKES = 1000
MAX_WIDTH, MAX_HEIGHT = 1920, 1080
"""Largest frame, pixels: the off-screen buffer of ``uavfire/assets/arena.xml``."""


def _record(args: argparse.Namespace, policy, env_overrides: dict) -> Path:
    from uavfire.viz.video import record_episodes

    return record_episodes(
        args.scenario,
        policy,
        args.out,
        episodes=args.episodes,
        steps=args.steps,
        seed=args.seed,
        fps=args.fps,
        options=RenderOptions(width=args.width, height=args.height, camera=args.camera, shadows=args.shadows),
        num_drones=args.num_drones,
        env_overrides=env_overrides or None,
        stop_at_episode_end=args.stop_at_episode_end,
    )
