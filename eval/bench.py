"""``uavfire bench``: physics time per step and env steps/s (more sections join as the
agent lands).  Timings on a shared machine vary: compare within one run."""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", type=int, default=5, help="scenario to time (default 5)")
    parser.add_argument("--num-drones", type=int, default=2)
    parser.add_argument("--steps", type=int, default=3000, help="env steps to time")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def bench_env(scenario: int, num_drones: int, steps: int) -> dict[str, float]:
    from uavfire.env import FireTeamEnv

    env = FireTeamEnv(scenario, num_drones=num_drones, seed=0, crash_probability=0.0)
    env.reset()
    physics = env.physics
    # Bare mj_step with hover thrust, no controller.
    started = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(physics.model, physics.data)
    mj_step_us = (time.perf_counter() - started) / steps * 1e6
    # Controller + mj_step, one physics step.
    env.reset()
    setpoints = np.zeros((num_drones, 3))
    started = time.perf_counter()
    for _ in range(steps):
        physics.dynamics.apply(physics.data, setpoints)
        mujoco.mj_step(physics.model, physics.data)
    physics_step_us = (time.perf_counter() - started) / steps * 1e6
    # Whole env steps under gentle random commands (resets included).
    rng = np.random.default_rng(0)
    env.reset()
    started = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-0.3, 0.3, (num_drones, 3)))
        if terminated or truncated:
            env.reset()
    env_steps_per_s = steps / (time.perf_counter() - started)
    return {
        "mj_step_us": mj_step_us,
        "physics_step_with_controller_us": physics_step_us,
        "substeps_per_env_step": env.task.n_substeps,
        "env_steps_per_s": env_steps_per_s,
    }


def run(args: argparse.Namespace) -> int:
    results = {"env": bench_env(args.scenario, args.num_drones, args.steps)}
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for section, values in results.items():
            for name, value in values.items():
                print(f"{section:>8}  {name:<34} {value:12.1f}")
    return 0
