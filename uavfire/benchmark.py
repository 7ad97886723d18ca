"""Speed measurements behind ``uavfire bench``.

Every figure is measured in this process, one section after another, so ratios (the lean
learner against stock SB3 TD3, the env against its raw physics) compare like with like on a
shared machine whose absolute speed drifts.  Rates are the median over ``repeats`` timed
chunks.

Keys of :func:`run_bench`'s report (``REQUIRED_KEYS``; all positive):

- ``physics_us_per_step``: one bare ``mj_step`` of the scenario's model with 2 drones (µs);
- ``controller_physics_us_per_step``: one physics step with the flight controller and the
  geofence (``ArenaPhysics.advance`` per substep, µs);
- ``env_step_us`` / ``env_steps_per_s``: whole ``FireTeamEnv.step`` calls, 2 drones, gentle
  random commands (resets not timed);
- ``env_time_over_physics``: an env step over its substeps of bare ``mj_step``;
- ``real_time_factor``: simulated seconds per wall-clock second (``env_steps_per_s`` ×
  control period);
- ``reset_ms``: one ``FireTeamEnv.reset``;
- ``learner_updates_per_s_td3``: gradient steps/s of stock SB3 ``TD3.train`` and
  ``learner_updates_per_s_ape2`` of uavfire's learner (``build_model``: APE2TD3 with the lean
  update), same nets, batch, hyperparameters, weights and replay buffer;
  ``ape2_time_over_td3``: time per update, ours over stock (``lean_speedup`` is its inverse);
- ``learn_time_over_parts``: a team step of APE2-TD3's ``learn()`` over its two parts, one step
  of the training vec env (``learn_vec_env_step_us``, random actions) plus the gradient steps
  the default schedule takes per team step (at ``learner_updates_per_s_ape2``); 1 would be a
  loop with no overhead of its own.
- ``learn_steps_per_s_td3`` / ``learn_steps_per_s_ape2``: team steps/s of ``learn()`` with one
  gradient step per team step (env, action selection — Gaussian noise, or APE2's candidates —
  and the update); ``ape2_learn_time_over_td3`` their time ratio;
- ``overlap_speedup``: team steps/s of ``learn()`` with the overlapped learner (gradient steps in
  a second process, ``uavfire train --overlap``) over the synchronous loop, chunks taking turns
  (``overlap_learn_steps_per_s``, ``sync_learn_steps_per_s``); it needs a second free core;
- ``render_fps``: 640 × 480 frames of ``uavfire.viz.SceneRenderer`` (off-screen, the GL backend
  that ``uavfire.glbackend`` picks: EGL where it loads);
- ``front_step_over_scenario2``: an env step of scenario 7 with its fire front at full size
  (every cell more than 2 m from a drone burning and known to the team: ``front_full_step_us``)
  or growing through the arena (those cells lighting one after another, so the lit set changes
  every few steps: ``front_growing_step_us``), whichever is slower, over a step of scenario 2
  (``front_scenario2_step_us``); 2 drones hovering in calm air, chunks interleaved;
  ``front_burning_cells`` the full front's size.  The issue's goal: at most 1.5;
- ``eval_workers_speedup``: wall time of ``uavfire eval`` (``evaluate_in_workers``, the orbit
  baseline, ``eval_episodes`` episodes of 300 steps) with 1 worker over 2 (this process and one
  started for it), start-up of the worker process included;
  ``eval_workers_identical``: 1.0 when both summaries are the same.

``scaling``: env step time for 1, 2, 4, 8, 16 drones (the bench scenario), 1, 8, 32 fires
(scenario 3, the line of fires, 2 drones) and K = 1, 2, 4, 8 simulators (``FireTeamVecEnv``,
2 drones each: ``step_us`` per VecEnv step, ``sim_steps_per_s`` = K × VecEnv steps/s).
``dynamics``: per model of ``uavfire.dynamics.available()``: env steps/s with 2 drones, hover
drift over 50 steps at zero command, step length at full command (steady state) and stopping
distance (metres travelled after a full-speed command turns to zero).

``peer`` (``run_bench(peer=True)``, ``uavfire bench --peer``): uavfire against
gym-pybullet-drones, where that package imports in this process
(:func:`peer_real_time_factors`).  For 2 and 8 drones its ``VelocityAviary`` (DIRECT mode, no
GUI, the class's default physics and control frequencies) and ``FireTeamEnv`` (the bench
scenario, its default control period) take turns, one timed chunk each, the order flipping
every repeat, under random gentle velocity commands; ``rtf`` (the peer's) and ``uavfire_rtf``
are medians of simulated seconds per wall-clock second, ``ratio`` is uavfire's over the peer's,
``paired_ratio`` the median of each round's ratio, ``goal`` the ratio the issue asks for
(``meets_goal``: ``ratio`` reaches it) and ``samples`` every chunk's real-time factor.  With
the peer missing, ``peer`` holds only its ``name`` and why it is ``missing``.
"""

from __future__ import annotations

import contextlib
import datetime
import functools
import json
import os
import platform
import statistics
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np

from uavfire.scenarios import SCENARIOS
from uavfire.validation import Integer, check_fields

SCALING: dict[str, tuple[int, ...]] = {"drones": (1, 2, 4, 8, 16), "fires": (1, 8, 32), "sims": (1, 2, 4, 8)}
FIRE_SCALING_SCENARIO = 3
"""The line of fires: it places any number of fires (scenario 4's random ones need spacing)."""
REQUIRED_KEYS = (
    "physics_us_per_step",
    "controller_physics_us_per_step",
    "env_step_us",
    "env_steps_per_s",
    "env_time_over_physics",
    "real_time_factor",
    "reset_ms",
    "learner_updates_per_s_td3",
    "learner_updates_per_s_ape2",
    "ape2_time_over_td3",
    "lean_speedup",
    "learn_steps_per_s_td3",
    "learn_steps_per_s_ape2",
    "ape2_learn_time_over_td3",
    "learn_time_over_parts",
    "overlap_speedup",
    "render_fps",
    "eval_workers_speedup",
    "front_step_over_scenario2",
)
DYNAMICS_KEYS = ("env_steps_per_s", "hover_drift_m", "step_length_m", "stopping_distance_m")
HOVER_STEPS = 50
DASH_STEPS = 8
"""Full-command steps before the step length is read (the last three are averaged)."""
STOP_STEPS = 5
"""Zero-command steps summed for the stopping distance (the quadrotors stop within two; the
kinematic drone, the paper's, stops at once: 0 m)."""
CORRIDOR = {
    "spawn_x": (0.8, 0.8),
    "spawn_y_left": (1.0, 1.0),
    "spawn_y_right": (9.0, 9.0),
    "spawn_jitter": 0.0,
}
"""Scenario-1 spawns with room for a straight dash along x (both drones clear of the fire)."""
RENDER_SIZE = (640, 480)
PEER_NAME = "gym-pybullet-drones"
PEER_DRONES = (2, 8)
PEER_GOAL = {2: 15.0, 8: 20.0}
"""The issue's goal: uavfire's real-time factor at least this many times the peer's."""
PEER_GENTLE = 0.3
"""The peer's commanded speed, as a fraction of its speed limit, is drawn from [0, this]: the
same share of full command as uavfire's gentle commands (±0.3 per axis)."""
PEER_WARMUP_STEPS = 8
"""Steps each side takes first, timed only to size its chunks to ``peer_ms`` (and the fewest
steps a chunk takes)."""


@dataclass(frozen=True)
class BenchSizes:
    """How much each section times (``--quick`` shrinks every count)."""

    physics_steps: int = 20_000
    env_steps: int = 3000
    resets: int = 50
    scaling_steps: int = 200
    dynamics_steps: int = 600
    updates: int = 500
    learn_steps: int = 300
    repeats: int = 5
    frames: int = 60
    peer_ms: int = 500
    eval_episodes: int = 40

    def __post_init__(self) -> None:
        check_fields(self, {name: Integer(1) for name in asdict(self)})


FULL = BenchSizes()
QUICK = BenchSizes(
    physics_steps=2000,
    env_steps=300,
    resets=10,
    scaling_steps=60,
    dynamics_steps=90,
    updates=100,
    learn_steps=40,
    repeats=3,
    frames=10,
    peer_ms=200,
    eval_episodes=8,
)


def _chunks(total: int, repeats: int) -> list[int]:
    size = max(1, total // repeats)
    return [size] * repeats


def median_seconds_per_call(run: Callable[[int], None], total: int, repeats: int) -> float:
    """Median over ``repeats`` chunks of (wall time of ``run(n)``) / n, ``total`` calls in all."""
    per_call = []
    for count in _chunks(total, repeats):
        started = time.perf_counter()
        run(count)
        per_call.append((time.perf_counter() - started) / count)
    return statistics.median(per_call)


def _gentle(rng: np.random.Generator, rows: int) -> np.ndarray:
    return rng.uniform(-0.3, 0.3, (rows, 3))


def _env(scenario: int, **overrides: Any) -> Any:
    from uavfire.env import FireTeamEnv

    overrides.setdefault("crash_probability", 0.0)
    return FireTeamEnv(scenario, seed=0, **overrides)


def _time_env_steps(
    env: Any,
    steps: int,
    repeats: int,
    seed: int = 0,
    command: Callable[[np.random.Generator], np.ndarray] | None = None,
) -> float:
    """Median seconds per ``env.step`` under gentle random commands (``command(rng)`` draws
    one; default: uavfire's, ±0.3 per axis); resets are not timed."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    draw = command or (lambda rng: _gentle(rng, env.num_drones))
    actions = [draw(rng) for _ in range(64)]
    per_call = []
    for count in _chunks(steps, repeats):
        elapsed = 0.0
        for i in range(count):
            started = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(actions[i % len(actions)])
            elapsed += time.perf_counter() - started
            if terminated or truncated:
                env.reset()
        per_call.append(elapsed / count)
    return statistics.median(per_call)


# ---------------------------------------------------------------------------- physics and env
def measure_physics_and_env(scenario: int, sizes: BenchSizes) -> dict[str, float]:
    """Bare ``mj_step``, the controller's physics step, whole env steps and resets (2 drones)."""
    env = _env(scenario, num_drones=2)
    env.reset(seed=0)
    physics, task = env.physics, env.task
    model, data = physics.model, physics.data
    substeps = int(task.n_substeps)
    state_size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_PHYSICS)
    start = np.empty(state_size)
    mujoco.mj_getState(model, data, start, mujoco.mjtState.mjSTATE_PHYSICS)

    def bare(count: int) -> None:
        # From the reset state, one control period at a time (an uncontrolled drone drifts off).
        for done in range(0, count, substeps):
            mujoco.mj_setState(model, data, start, mujoco.mjtState.mjSTATE_PHYSICS)
            for _ in range(min(substeps, count - done)):
                mujoco.mj_step(model, data)

    setpoints = np.zeros((env.num_drones, 3))

    def controlled(count: int) -> None:
        for done in range(0, count, substeps):
            mujoco.mj_setState(model, data, start, mujoco.mjtState.mjSTATE_PHYSICS)
            physics.advance(setpoints, min(substeps, count - done), task.fence)

    bare(substeps)
    physics_s = median_seconds_per_call(bare, sizes.physics_steps, sizes.repeats)
    controlled(substeps)
    controller_s = median_seconds_per_call(controlled, sizes.physics_steps, sizes.repeats)
    env_s = _time_env_steps(env, sizes.env_steps, sizes.repeats)

    def resets(count: int) -> None:
        for _ in range(count):
            env.reset()

    reset_s = median_seconds_per_call(resets, sizes.resets, sizes.repeats)
    control_period = float(task.control_period)
    env.close()
    return {
        "physics_us_per_step": physics_s * 1e6,
        "controller_physics_us_per_step": controller_s * 1e6,
        "substeps_per_env_step": float(substeps),
        "env_step_us": env_s * 1e6,
        "env_steps_per_s": 1.0 / env_s,
        "env_time_over_physics": env_s / (substeps * physics_s),
        "controller_over_physics": controller_s / physics_s,
        "real_time_factor": control_period / env_s,
        "reset_ms": reset_s * 1e3,
    }


def measure_scaling(scenario: int, sizes: BenchSizes) -> dict[str, list[dict[str, float]]]:
    """Env step time against drones, fires and simulators (see the module docstring)."""
    from uavfire.agents.vec_env import FireTeamVecEnv

    table: dict[str, list[dict[str, float]]] = {"drones": [], "fires": [], "sims": []}
    for drones in SCALING["drones"]:
        env = _env(scenario, num_drones=drones)
        seconds = _time_env_steps(env, sizes.scaling_steps, sizes.repeats)
        env.close()
        table["drones"].append({"drones": drones, "step_us": seconds * 1e6, "steps_per_s": 1 / seconds})
    for fires in SCALING["fires"]:
        env = _env(FIRE_SCALING_SCENARIO, num_drones=2, num_fires=fires)
        seconds = _time_env_steps(env, sizes.scaling_steps, sizes.repeats)
        env.close()
        table["fires"].append({"fires": fires, "step_us": seconds * 1e6, "steps_per_s": 1 / seconds})
    for sims in SCALING["sims"]:
        vec = FireTeamVecEnv(scenario, num_sims=sims, num_drones=2, seed=0, crash_probability=0.0)
        vec.reset()
        rng = np.random.default_rng(0)
        actions = [_gentle(rng, vec.num_envs) for _ in range(16)]

        def step(count: int, vec: Any = vec, actions: list = actions) -> None:
            for i in range(count):
                vec.step(actions[i % len(actions)])

        step(1)
        seconds = median_seconds_per_call(step, sizes.scaling_steps, sizes.repeats)
        vec.close()
        row = {"sims": sims, "step_us": seconds * 1e6, "steps_per_s": 1 / seconds}
        table["sims"].append({**row, "sim_steps_per_s": sims / seconds})
    return table


def measure_dynamics(scenario: int, sizes: BenchSizes) -> dict[str, dict[str, float]]:
    """Per drone model: env speed (2 drones), hover drift, full-command step, stopping distance."""
    from uavfire.dynamics import available

    table: dict[str, dict[str, float]] = {}
    for name in available():
        env = _env(scenario, num_drones=2, dynamics=name)
        seconds = _time_env_steps(env, sizes.dynamics_steps, sizes.repeats)
        env.close()
        env = _env(1, num_drones=2, dynamics=name, **CORRIDOR)
        env.reset(seed=0)
        start = env.physics.drone_positions().copy()
        for _ in range(HOVER_STEPS):
            env.step(np.zeros((2, 3)))
        drift = float(np.linalg.norm(env.physics.drone_positions() - start, axis=1).max())
        env.reset(seed=0)
        moved = []
        for _ in range(DASH_STEPS + STOP_STEPS):
            command = np.array([[1.0, 0.0, 0.0]] * 2) if len(moved) < DASH_STEPS else np.zeros((2, 3))
            before = env.physics.drone_positions().copy()
            _, _, terminated, truncated, _ = env.step(command)
            if terminated or truncated:
                raise RuntimeError(f"dynamics {name!r}: the benchmark dash ended its episode")
            moved.append(np.linalg.norm(env.physics.drone_positions() - before, axis=1))
        env.close()
        table[name] = {
            "env_steps_per_s": 1 / seconds,
            "hover_drift_m": drift,
            "step_length_m": float(np.mean(moved[DASH_STEPS - 3 : DASH_STEPS])),
            "stopping_distance_m": float(np.mean(np.sum(moved[DASH_STEPS:], axis=0))),
        }
    return table


# ---------------------------------------------------------------------------- learner
def measure_learner(scenario: int, sizes: BenchSizes, threads: int = 1) -> dict[str, float]:
    """Stock SB3 TD3 against uavfire's learner (``build_model``: APE2TD3, lean update) on the
    default ``TrainConfig``'s nets, batch and hyperparameters, the same initial weights and the
    same replay buffer (real transitions: random actions in the bench scenario)."""
    import torch as th
    from stable_baselines3 import TD3
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.noise import NormalActionNoise

    from uavfire.models.config import TrainConfig
    from uavfire.models.files import build_model, make_vec_env

    previous_threads = th.get_num_threads()
    th.set_num_threads(threads)
    try:
        c = TrainConfig(scenario=scenario, device="cpu")
        env = make_vec_env(c)  # the env a default run trains on (its observation included)
        fill = max(4 * c.batch_size, 2 * env.num_envs)
        buffer_size = 4 * fill + 4 * sizes.learn_steps * env.num_envs
        stock = TD3(
            "MlpPolicy",
            env,
            learning_rate=c.learning_rate,
            buffer_size=buffer_size,
            learning_starts=10**9,  # the fill below takes random actions and trains nothing
            batch_size=c.batch_size,
            tau=c.tau,
            gamma=c.gamma,
            train_freq=(c.train_freq, "step"),
            gradient_steps=c.gradient_steps,
            action_noise=NormalActionNoise(np.zeros(3), np.full(3, c.exploration_noise)),
            policy_delay=c.policy_delay,
            target_policy_noise=c.target_policy_noise,
            target_noise_clip=c.target_noise_clip,
            policy_kwargs={"net_arch": list(c.net_arch)},
            seed=0,
            device="cpu",
        )
        stock.learn(fill)
        ours_env = make_vec_env(c)  # its own copy: learn() below steps each model's env
        ours = build_model(c, ours_env, buffer_size=buffer_size)
        ours.policy.load_state_dict(stock.policy.state_dict())
        for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            getattr(ours.replay_buffer, name)[:] = getattr(stock.replay_buffer, name)
        ours.replay_buffer.pos, ours.replay_buffer.full = stock.replay_buffer.pos, stock.replay_buffer.full
        models = {"td3": stock, "ape2": ours}
        for model in models.values():
            model.set_logger(configure(None, []))
            model.train(4, c.batch_size)  # first-call set-up out of the timing
        updates: dict[str, list[float]] = {name: [] for name in models}
        for repeat in range(sizes.repeats):
            order = list(models) if repeat % 2 == 0 else list(models)[::-1]
            for name in order:
                started = time.perf_counter()
                models[name].train(sizes.updates, c.batch_size)
                updates[name].append(sizes.updates / (time.perf_counter() - started))
        learn: dict[str, list[float]] = {name: [] for name in models}
        for model in models.values():
            model.learning_starts = 0
        for repeat in range(sizes.repeats):
            order = list(models) if repeat % 2 == 0 else list(models)[::-1]
            for name in order:
                model = models[name]
                before = model.num_timesteps
                started = time.perf_counter()
                model.learn(sizes.learn_steps * env.num_envs, reset_num_timesteps=False)
                team_steps = (model.num_timesteps - before) / env.num_envs
                learn[name].append(team_steps / (time.perf_counter() - started))
        # The env step of learn(): the training vec env (all drones of one team step) alone.
        rng = np.random.default_rng(0)
        env.reset()

        def vec_steps(count: int) -> None:
            for _ in range(count):
                env.step(rng.uniform(-1.0, 1.0, (env.num_envs, 3)).astype(np.float32))

        vec_step_s = median_seconds_per_call(vec_steps, sizes.learn_steps * sizes.repeats, sizes.repeats)
        env.close()
        ours_env.close()
    finally:
        th.set_num_threads(previous_threads)
    td3, ape2 = statistics.median(updates["td3"]), statistics.median(updates["ape2"])
    learn_td3, learn_ape2 = statistics.median(learn["td3"]), statistics.median(learn["ape2"])
    parts_s = vec_step_s + c.gradient_steps / c.train_freq / ape2
    return {
        "learn_time_over_parts": (1.0 / learn_ape2) / parts_s,
        "learn_vec_env_step_us": vec_step_s * 1e6,
        "learner_updates_per_s_td3": td3,
        "learner_updates_per_s_ape2": ape2,
        "ape2_time_over_td3": td3 / ape2,
        "lean_speedup": ape2 / td3,
        "learn_steps_per_s_td3": learn_td3,
        "learn_steps_per_s_ape2": learn_ape2,
        "ape2_learn_time_over_td3": learn_td3 / learn_ape2,
        "learner_net": float(c.net_arch[0]),
        "learner_batch_size": float(c.batch_size),
    }


def measure_overlap(scenario: int, sizes: BenchSizes, threads: int = 1) -> dict[str, float]:
    """``learn()`` with the overlapped learner (``uavfire.training.overlap``) against the
    synchronous loop: the default ``TrainConfig``'s model, APE2 selection, one gradient step per
    team step; chunks of ``2 × learn_steps`` team steps taking turns, each overlapped chunk
    timed until the learner has run every step it was handed.  Timing only: the learner is not
    told of the synchronous chunks' updates."""
    import torch as th
    from stable_baselines3.common.logger import configure

    from uavfire.models.config import TrainConfig
    from uavfire.models.files import build_model, make_vec_env
    from uavfire.training.overlap import OverlappedLearner

    previous_threads = th.get_num_threads()
    th.set_num_threads(threads)
    c = TrainConfig(scenario=scenario, device="cpu", learning_starts=4 * TrainConfig().batch_size)
    env = make_vec_env(c)
    chunk = 2 * sizes.learn_steps * env.num_envs
    model = build_model(c, env, buffer_size=c.learning_starts + 2 * sizes.repeats * chunk + 4 * chunk)
    model.set_logger(configure(None, []))
    learner = None
    try:
        model.learn(c.learning_starts + chunk)  # the warm-up, then the first updates out of the timing
        learner = OverlappedLearner(model, c)
        rates: dict[str, list[float]] = {"sync": [], "overlap": []}
        for repeat in range(sizes.repeats):
            for mode in ("sync", "overlap") if repeat % 2 == 0 else ("overlap", "sync"):
                model.overlap = learner if mode == "overlap" else None
                before = model.num_timesteps
                started = time.perf_counter()
                model.learn(chunk, reset_num_timesteps=False)
                if mode == "overlap":
                    learner.sync()
                team_steps = (model.num_timesteps - before) / env.num_envs
                rates[mode].append(team_steps / (time.perf_counter() - started))
    finally:
        model.overlap = None
        if learner is not None:
            learner.close(sync=False)
        env.close()
        th.set_num_threads(previous_threads)
    sync, overlapped = statistics.median(rates["sync"]), statistics.median(rates["overlap"])
    return {
        "overlap_speedup": overlapped / sync,
        "overlap_learn_steps_per_s": overlapped,
        "sync_learn_steps_per_s": sync,
    }


# ---------------------------------------------------------------------------- render
EVAL_WORKERS = 2
EVAL_STEPS = 300
"""Episode length of the evaluation section (the orbit baseline, which never crashes): the
default 300, so that the ratio is that of an evaluation a user runs (a worker's start-up, ~3 s
here, is then a small share of it)."""


def measure_eval_workers(scenario: int, sizes: BenchSizes) -> dict[str, float]:
    """``uavfire eval --workers 2`` against ``--workers 1``, the orbit baseline over
    ``eval_episodes`` episodes of :data:`EVAL_STEPS` steps: the wall-time ratio (process
    start-up included, as a user pays it) and whether the summaries are identical."""
    from functools import partial

    from uavfire.evaluation import baseline_source, evaluate_in_workers

    build = partial(baseline_source, "orbit", {"max_steps": EVAL_STEPS})
    seconds, summaries = [], []
    for workers in (1, EVAL_WORKERS):
        started = time.perf_counter()
        summary, _ = evaluate_in_workers(
            scenario, build, workers=workers, episodes=sizes.eval_episodes, progress=False
        )
        seconds.append(time.perf_counter() - started)
        summaries.append(summary)
    return {
        "eval_workers_speedup": seconds[0] / seconds[1],
        "eval_workers_identical": float(summaries[0] == summaries[1]),
    }


FRONT_SCENARIO = 7
FRONT_CLEARANCE = 2.0
"""Metres around each drone's spawn left unburnt by the bench's full front."""


def measure_front(sizes: BenchSizes) -> dict[str, float]:
    """Scenario 7's step with a full (or growing) front against scenario 2's, in turn."""
    front_env = _env(FRONT_SCENARIO, num_drones=2, wind_speed=0.0)
    reference = _env(2, num_drones=2)
    hold = np.zeros((2, 3))

    def full(growing: bool) -> None:
        task = front_env.task
        front, positions = task.front, front_env.physics.drone_positions()[:, :2]
        gap = front.centres[:, None, :] - positions[None, :, :]
        far = np.sqrt((gap * gap).sum(axis=2)).min(axis=1) > FRONT_CLEARANCE
        rng = np.random.default_rng(0)
        start = task.fire_time
        span = count * task.control_period  # a growing front is full by the chunk's end
        front.arrival[far] = start + (rng.uniform(0.0, span, int(far.sum())) if growing else 0.0)
        front.duration[far] = np.inf
        task.fires.lit[:] = front.burning(start)
        task.known[far] = True
        front_env.physics.set_fires(task.fires.centres, task.fires.lit)
        burning.append(int(far.sum()))

    def chunk(env, count: int, setup=None) -> float:
        env.reset(seed=0)
        if setup is not None:
            setup()
        started = time.perf_counter()
        for _ in range(count):
            _, _, terminated, truncated, _ = env.step(hold)
            if terminated or truncated:
                raise RuntimeError("a bench episode ended: the hovering team touched a fire")
        return (time.perf_counter() - started) / count

    count = max(1, min(sizes.env_steps // sizes.repeats, 299))
    burning: list[int] = []
    timings: dict[str, list[float]] = {"scenario2": [], "full": [], "growing": []}
    chunk(reference, 2)
    chunk(front_env, 2, lambda: full(False))
    for _ in range(sizes.repeats):
        timings["scenario2"].append(chunk(reference, count))
        timings["full"].append(chunk(front_env, count, lambda: full(False)))
        timings["growing"].append(chunk(front_env, count, lambda: full(True)))
    front_env.close()
    reference.close()
    median = {name: statistics.median(values) for name, values in timings.items()}
    return {
        "front_full_step_us": median["full"] * 1e6,
        "front_growing_step_us": median["growing"] * 1e6,
        "front_scenario2_step_us": median["scenario2"] * 1e6,
        "front_step_over_scenario2": max(median["full"], median["growing"]) / median["scenario2"],
        "front_burning_cells": float(max(burning)),
    }


def measure_render(scenario: int, sizes: BenchSizes) -> dict[str, float]:
    """Frames/s of the off-screen renderer at 640 × 480 (the env steps between frames)."""
    from uavfire.rendering import SceneRenderer

    env = _env(scenario, num_drones=2)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    width, height = RENDER_SIZE
    with SceneRenderer(env.physics, width=width, height=height) as renderer:
        renderer.render("overview", env.overlay())  # context and first upload out of the timing
        elapsed = 0.0
        for _ in range(sizes.frames):
            _, _, terminated, truncated, _ = env.step(_gentle(rng, env.num_drones))
            if terminated or truncated:
                env.reset()
            started = time.perf_counter()
            frame = renderer.render("overview", env.overlay())
            elapsed += time.perf_counter() - started
        if frame.shape[:2] != (height, width):
            drawn = f"{frame.shape[1]} x {frame.shape[0]}"
            raise RuntimeError(f"the renderer drew {drawn}, not {width} x {height}")
    env.close()
    return {"render_fps": sizes.frames / elapsed}


# ---------------------------------------------------------------------------- peer
def _flush_stdio() -> None:
    """Python's and the C library's stdout and stderr buffers, written out."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


@contextlib.contextmanager
def _peer_quiet(fds: tuple[int, ...] = (1,)) -> Iterator[None]:
    """The peer's chatter dropped: what this block writes to the file descriptors ``fds``
    (stdout: ``BaseAviary``'s drone parameters for each env, and ``uavfire bench --json -``
    keeps stdout for the JSON; stderr too at import: pybullet's build time), Python's stdout,
    and warnings (gymnasium's about float64 space bounds, the peer's ``pkg_resources``).
    Exceptions still raise."""
    _flush_stdio()
    saved: dict[int, int] = {}
    try:
        sink = os.open(os.devnull, os.O_WRONLY)
    except OSError:  # no devnull: Python's stdout and warnings only
        sink = -1
    try:
        for fd in fds if sink >= 0 else ():
            with contextlib.suppress(OSError):  # no such descriptor: nothing to drop
                saved[fd] = os.dup(fd)
                os.dup2(sink, fd)
        with open(os.devnull, "w") as drop, contextlib.redirect_stdout(drop), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        if saved:
            _flush_stdio()  # what the block left in C's buffers goes into the sink
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        if sink >= 0:
            os.close(sink)


def load_peer() -> tuple[Any, str]:
    """gym-pybullet-drones' ``VelocityAviary`` class and ``""``, or ``None`` and why it does not
    import in this process."""
    try:
        with _peer_quiet((1, 2)):
            from gym_pybullet_drones.envs import VelocityAviary
    except Exception as error:  # ImportError, or a dependency that breaks at import
        reason = f"{type(error).__name__}: {error}".splitlines()[0]
        return None, f"{PEER_NAME} does not import here: {reason}"
    return VelocityAviary, ""


def peer_provenance() -> dict[str, Any]:
    """The installed peer: name, version and, where pip recorded it, the commit and source."""
    from importlib import metadata

    info: dict[str, Any] = {"name": PEER_NAME, "version": None, "commit": None, "source": None}
    try:
        dist = metadata.distribution(PEER_NAME)
    except metadata.PackageNotFoundError:
        return info
    info["version"] = dist.version
    try:
        direct = json.loads(dist.read_text("direct_url.json") or "{}")
    except ValueError:
        direct = {}
    info["source"] = direct.get("url")
    info["commit"] = direct.get("vcs_info", {}).get("commit_id")
    return info


def peer_ratios(uavfire_rtf: dict[str, float], peer_rtf: dict[str, float]) -> dict[str, float]:
    """uavfire's real-time factor over the peer's, per drone count (the keys both share)."""
    return {key: uavfire_rtf[key] / peer_rtf[key] for key in peer_rtf if key in uavfire_rtf}


def paired_ratio(uavfire_samples: list[float], peer_samples: list[float]) -> float:
    """The median over rounds of uavfire's real-time factor over the peer's in that round (two
    neighbouring chunks: less exposed to the machine's drift than a ratio of medians)."""
    if len(uavfire_samples) != len(peer_samples) or not peer_samples:
        raise ValueError("one sample per round and side, at least one round")
    return statistics.median(ours / theirs for ours, theirs in zip(uavfire_samples, peer_samples))


def _peer_gentle(rng: np.random.Generator, space: Any) -> np.ndarray:
    """A random command in ``VelocityAviary``'s action space (per drone: a direction in
    [-1, 1]³ and the speed as a fraction of its limit), the speed at most ``PEER_GENTLE``."""
    action = rng.uniform(space.low, space.high).astype(space.dtype)
    action[:, 3] *= PEER_GENTLE
    return action


def peer_real_time_factors(
    drones: tuple[int, ...] = PEER_DRONES,
    *,
    scenario: int = 6,
    repeats: int = 5,
    chunk_s: float = 0.5,
    physics_hz: int | None = None,
    ctrl_hz: int | None = None,
    log: Callable[[str], None] | None = None,
) -> tuple[dict[str, Any] | None, str]:
    """uavfire against gym-pybullet-drones (see the module docstring): the ``peer`` report
    and ``""``, or ``None`` and why not where the peer does not import.  ``physics_hz`` and
    ``ctrl_hz`` replace ``VelocityAviary``'s own defaults (``pyb_freq``, ``ctrl_freq``: 240 and
    240 Hz in its 2.1.0; its velocity example flies at 48 Hz control); ``None``: its default.

    For each drone count both envs are built and warmed up, and each side's chunk is sized to
    about ``chunk_s`` wall seconds; then ``repeats`` rounds time one chunk of each, uavfire
    first in even rounds and the peer first in odd ones, so the machine's drift falls on both.
    """
    if not drones or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in drones):
        raise ValueError(f"drones must be counts >= 1, got {drones!r}")
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"repeats must be an int >= 1, got {repeats!r}")
    if not chunk_s > 0:
        raise ValueError(f"chunk_s must be > 0, got {chunk_s!r}")
    for name, value in (("physics_hz", physics_hz), ("ctrl_hz", ctrl_hz)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ValueError(f"{name} must be None or an int >= 1, got {value!r}")
    given = (("pyb_freq", physics_hz), ("ctrl_freq", ctrl_hz))
    frequencies = {name: value for name, value in given if value is not None}
    aviary, reason = load_peer()
    if aviary is None:
        return None, reason
    log = log or (lambda message: None)
    report = peer_provenance()
    rtf: dict[str, float] = {}
    ours: dict[str, float] = {}
    samples: dict[str, dict[str, list[float]]] = {"uavfire": {}, "peer": {}}
    for count in drones:
        log(f"  {count} drones: uavfire and {PEER_NAME} in turn ...")
        env = _env(scenario, num_drones=count)
        control_period = float(env.task.control_period)
        with _peer_quiet(), contextlib.ExitStack() as closing:
            closing.callback(env.close)
            peer = aviary(num_drones=count, **frequencies)  # gui=False: DIRECT mode
            closing.callback(peer.close)
            peer_command = functools.partial(_peer_gentle, space=peer.action_space)
            sides: dict[str, tuple[Any, Any, float]] = {
                "uavfire": (env, None, control_period),
                "peer": (peer, peer_command, 1.0 / peer.CTRL_FREQ),
            }
            steps = {}
            for name, (side, command, _) in sides.items():
                seconds = _time_env_steps(side, PEER_WARMUP_STEPS, 1, command=command)
                steps[name] = max(PEER_WARMUP_STEPS, round(chunk_s / seconds))
            timed: dict[str, list[float]] = {name: [] for name in sides}
            for repeat in range(repeats):
                for name in list(sides) if repeat % 2 == 0 else list(sides)[::-1]:
                    side, command, period = sides[name]
                    timed[name].append(period / _time_env_steps(side, steps[name], 1, command=command))
            report.update(
                env=type(peer).__name__,
                mode="GUI" if peer.GUI else "DIRECT",
                drone_model=peer.DRONE_MODEL.value,
                physics=peer.PHYSICS.value,
                physics_hz=int(peer.PYB_FREQ),
                ctrl_hz=int(peer.CTRL_FREQ),
                speed_limit_m_s=float(peer.SPEED_LIMIT),
            )
        key = str(count)
        rtf[key], ours[key] = statistics.median(timed["peer"]), statistics.median(timed["uavfire"])
        samples["peer"][key], samples["uavfire"][key] = timed["peer"], timed["uavfire"]
    ratio = peer_ratios(ours, rtf)
    goal = {str(count): PEER_GOAL[count] for count in drones if count in PEER_GOAL}
    report.update(
        command=f"uniform in its action space, speed at most {PEER_GENTLE} of its limit",
        scenario=scenario,
        uavfire_control_period_s=control_period,
        repeats=repeats,
        chunk_s=chunk_s,
        rtf=rtf,
        uavfire_rtf=ours,
        ratio=ratio,
        paired_ratio={key: paired_ratio(samples["uavfire"][key], samples["peer"][key]) for key in ratio},
        goal=goal,
        meets_goal={key: ratio[key] >= value for key, value in goal.items()},
        samples=samples,
    )
    return report, ""


def measure_peer(
    scenario: int, sizes: BenchSizes, log: Callable[[str], None], ctrl_hz: int | None = None
) -> dict[str, Any]:
    """The ``peer`` section: the comparison, or the peer's name and why it is missing."""
    report, reason = peer_real_time_factors(
        scenario=scenario, repeats=sizes.repeats, chunk_s=sizes.peer_ms / 1000, ctrl_hz=ctrl_hz, log=log
    )
    if report is None:
        log(f"peer not measured: {reason}")
        return {"peer": {"name": PEER_NAME, "missing": reason}}
    return {"peer": report}


# ---------------------------------------------------------------------------- all
def machine() -> dict[str, Any]:
    """What the numbers were measured on."""
    import torch as th

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            names = [line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_average_1min": load[0],
        "python": platform.python_version(),
        "torch": th.__version__,
        "mujoco": mujoco.__version__,
    }


def run_bench(
    sizes: BenchSizes = FULL,
    *,
    scenario: int = 6,
    threads: int = 1,
    peer: bool = False,
    peer_ctrl_hz: int | None = None,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every section (``peer``: and the comparison with gym-pybullet-drones, at its control
    rate ``peer_ctrl_hz``, None: its class default); the report described in the module
    docstring."""
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, got {scenario!r}")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be an int >= 1, got {threads!r}")
    log = log or (lambda message: None)
    started = time.perf_counter()
    report: dict[str, Any] = {}
    sections: list[tuple[str, Callable[[], dict]]] = [
        ("physics and env", lambda: measure_physics_and_env(scenario, sizes)),
        ("learner", lambda: measure_learner(scenario, sizes, threads)),
        ("overlapped learner", lambda: measure_overlap(scenario, sizes, threads)),
        ("render", lambda: measure_render(scenario, sizes)),
        ("evaluation workers", lambda: measure_eval_workers(scenario, sizes)),
        ("fire front", lambda: measure_front(sizes)),
        ("scaling", lambda: {"scaling": measure_scaling(scenario, sizes)}),
        ("dynamics", lambda: {"dynamics": measure_dynamics(scenario, sizes)}),
    ]
    if peer:
        sections.append((f"peer ({PEER_NAME})", lambda: measure_peer(scenario, sizes, log, peer_ctrl_hz)))
    for name, section in sections:
        log(f"timing {name} ...")
        report.update(section())
    meta = machine()
    meta.update(scenario=scenario, torch_threads=threads, sizes=asdict(sizes))
    meta["seconds"] = time.perf_counter() - started
    report["meta"] = meta
    return report


def format_report(report: dict[str, Any]) -> str:
    """The report as plain-text tables."""
    meta = report.get("meta", {})
    lines = [
        f"uavfire bench  {meta.get('date', '')}  {meta.get('cpu', '')}, {meta.get('cores', '?')} cores, "
        f"load {meta.get('load_average_1min', float('nan')):.2f}  (scenario {meta.get('scenario', '?')}, "
        f"torch threads {meta.get('torch_threads', '?')}, {meta.get('seconds', 0.0):.0f} s)",
        "",
    ]
    for key, value in report.items():
        if isinstance(value, (int, float)):
            lines.append(f"  {key:<34} {value:14.3f}")
    scaling = report.get("scaling", {})
    for axis, rows in scaling.items():
        lines += ["", f"  scaling by {axis}:", f"    {axis:>6}  {'step µs':>10}  {'steps/s':>10}"]
        for row in rows:
            extra = f"  {row['sim_steps_per_s']:10.1f} sim steps/s" if "sim_steps_per_s" in row else ""
            lines.append(f"    {row[axis]:>6}  {row['step_us']:10.1f}  {row['steps_per_s']:10.1f}{extra}")
    dynamics = report.get("dynamics", {})
    if dynamics:
        lines += [
            "",
            "  dynamics models (2 drones):",
            f"    {'model':<10} {'steps/s':>9} {'hover drift m':>14} {'step m':>8} {'stop m':>8}",
        ]
        for name, row in dynamics.items():
            lines.append(
                f"    {name:<10} {row['env_steps_per_s']:9.1f} {row['hover_drift_m']:14.4f} "
                f"{row['step_length_m']:8.3f} {row['stopping_distance_m']:8.3f}"
            )
    lines += _format_peer(report.get("peer"))
    return "\n".join(lines)


def _format_peer(peer: dict[str, Any] | None) -> list[str]:
    if not peer:
        return []
    if "missing" in peer:
        return ["", f"  peer: not measured ({peer['missing']})"]
    version = peer.get("version") or "?"
    commit = f" {peer['commit'][:12]}" if peer.get("commit") else ""
    lines = [
        "",
        f"  against {peer['name']} {version}{commit}: {peer['env']} ({peer['mode']}, {peer['drone_model']}, "
        f"physics {peer['physics']} {peer['physics_hz']} Hz, control {peer['ctrl_hz']} Hz) and uavfire "
        f"(scenario {peer['scenario']}, control period {peer['uavfire_control_period_s']:g} s),",
        f"  in turn, median of {peer['repeats']} chunks of {peer['chunk_s']:g} s each; real-time factors:",
        f"    {'drones':>6}  {'uavfire':>10}  {'peer':>10}  {'ratio':>8}  {'paired':>8}  goal",
    ]
    for key, ratio in peer["ratio"].items():
        goal = peer["goal"].get(key)
        verdict = f">= {goal:g}: {'met' if peer['meets_goal'][key] else 'NOT met'}" if goal else ""
        ours, theirs = peer["uavfire_rtf"][key], peer["rtf"][key]
        paired = peer.get("paired_ratio", {}).get(key, float("nan"))
        lines.append(f"    {key:>6}  {ours:10.1f}  {theirs:10.2f}  {ratio:8.1f}  {paired:8.1f}  {verdict}")
    return lines
