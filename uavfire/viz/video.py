"""Videos of a policy: the rollout-and-video loop, above the env and the renderer.

``record_episodes`` flies a team policy in a ``FireTeamEnv`` and writes what a
``SceneRenderer`` of its physics sees, with the env's overlay, to an MP4 (H.264, yuv420p,
through ``imageio-ffmpeg``): so many control steps per take, the next episode following one
that ends early (a crash), with the reason logged.  ``make_policy`` builds a baseline by name.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from uavfire.outputs import check_output_file, make_parent
from uavfire.rendering import RenderOptions, resolve_camera

log = logging.getLogger(__name__)

Policy = Callable[[np.ndarray], np.ndarray]
"""obs (N, D) float32 → actions (N, 3) in [-1, 1]."""
FRAMES = RenderOptions()
"""A video's frames unless told otherwise: 640 × 480, the overview camera, no shadows."""


def make_policy(
    name: str,
    *,
    scenario: int,
    num_drones: int = 2,
    seed: int = 0,
    env_overrides: dict[str, Any] | None = None,
) -> Policy:
    """A baseline policy of ``uavfire.baselines`` by name (random, lawnmower, orbit).

    The geometric baselines read the arena, fire radius and speed limits of the
    scenario from an env built once here."""
    from uavfire.baselines import BASELINES, make_baseline
    from uavfire.env import FireTeamEnv

    if name not in BASELINES:
        raise ValueError(f"unknown policy {name!r}; allowed: {list(BASELINES)}")
    env = FireTeamEnv(scenario, num_drones=num_drones, seed=seed, **(env_overrides or {}))
    try:
        return make_baseline(name, env, seed=seed)
    finally:
        env.close()


def end_reason(terminated: bool, crash: str | None, step: int, max_steps: int) -> str:
    """Why an episode ended, in words: its crash cause and step, or its step limit."""
    if terminated:
        return f"crash ({crash}) at step {step}"
    return f"step limit ({max_steps}) reached at step {step}"


def record_episodes(
    scenario: int,
    policy: Policy,
    out_path: str | os.PathLike[str],
    *,
    episodes: int = 1,
    steps: int = 300,
    seed: int = 0,
    fps: int = 10,
    options: RenderOptions = FRAMES,
    env_overrides: dict[str, Any] | None = None,
    num_drones: int = 2,
    stop_at_episode_end: bool = False,
) -> Path:
    """Render ``episodes`` takes of ``steps`` control steps each of ``policy`` in ``scenario``
    to an MP4 at ``out_path``.

    Each take starts an episode; one frame is written at every reset and one after every
    control step.  An episode that ends before its take has ``steps`` steps (a crash, or the
    env's ``max_steps``) is logged with its reason and step, and the next episode continues
    the take; ``stop_at_episode_end`` ends the take there instead.  The ``k``-th episode
    (counting from 0 over the whole video) is reset with seed ``seed + k``.  ``options``: the
    frames' size (width and height even, for yuv420p), camera and effects.  Returns the path.
    """
    import imageio.v2 as imageio

    from uavfire.env import FireTeamEnv

    width, height = options.width, options.height
    if episodes < 1 or steps < 0:
        raise ValueError(f"episodes must be >= 1 and steps >= 0, got {episodes} and {steps}")
    if width % 2 or height % 2:
        raise ValueError(f"width and height must be even for H.264 yuv420p, got {width} x {height}")
    if fps < 1:
        raise ValueError(f"fps must be >= 1, got {fps}")
    out_path = make_parent(check_output_file(out_path, "video"))
    env = FireTeamEnv(scenario, num_drones=num_drones, seed=seed, **(env_overrides or {}))
    renderer = options.renderer(env.physics)
    camera = resolve_camera(env.physics.model, options.camera)
    writer = imageio.get_writer(
        str(out_path),
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=2,
        ffmpeg_log_level="error",
    )
    frames = 0
    started_episodes = 0
    failed = False
    started = time.perf_counter()

    def start_episode() -> np.ndarray:
        nonlocal started_episodes
        obs, _ = env.reset(seed=seed + started_episodes)
        started_episodes += 1
        renderer.reset()
        if callable(getattr(policy, "reset", None)):
            policy.reset()  # a stateful policy (a lawnmower's waypoint) starts over
        frame(obs)
        return obs

    def frame(obs: np.ndarray) -> None:
        nonlocal frames
        header = (f"episode {started_episodes}",) if episodes > 1 or started_episodes > 1 else ()
        overlay = env.overlay()
        writer.append_data(renderer.render(camera, replace(overlay, lines=overlay.lines + header)))
        frames += 1

    try:
        for _ in range(episodes):
            obs = start_episode()
            for taken in range(steps):
                actions = np.asarray(policy(obs), dtype=np.float64).reshape(env.num_drones, 3)
                obs, _, terminated, truncated, infos = env.step(actions)
                renderer.record()
                frame(obs)
                if not (terminated or truncated):
                    continue
                reason = end_reason(terminated, infos[0]["crash"], infos[0]["step"], env.config.max_steps)
                if stop_at_episode_end or taken == steps - 1:
                    log.info("episode %d ended: %s", started_episodes, reason)
                    break
                log.info(
                    "episode %d ended: %s; episode %d continues the video (%d of %d steps left)",
                    started_episodes,
                    reason,
                    started_episodes + 1,
                    steps - taken - 1,
                    steps,
                )
                obs = start_episode()
    except BrokenPipeError:
        failed = True
        raise ValueError(f"ffmpeg stopped writing {str(out_path)!r} (disk full, or removed?)") from None
    finally:
        renderer.close()
        env.close()
        try:
            writer.close()
        except Exception:  # ffmpeg's own complaint about the pipe that broke above
            if not failed:
                raise
    elapsed = time.perf_counter() - started
    log.info(
        "wrote %s: %d frames %d x %d in %.1f s (%.1f frames/s)",
        out_path,
        frames,
        width,
        height,
        elapsed,
        frames / max(elapsed, 1e-9),
    )
    return out_path
