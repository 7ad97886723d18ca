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
- ``learn_steps_per_s_td3`` / ``learn_steps_per_s_ape2``: team steps/s of ``learn()`` with one
  gradient step per team step (env, action selection — Gaussian noise, or APE2's candidates —
  and the update); ``ape2_learn_time_over_td3`` their time ratio;
- ``render_fps``: 640 × 480 frames of ``uavfire.viz.SceneRenderer`` (off-screen, the GL backend
  that ``uavfire.viz.glbackend`` picks: EGL where it loads).

``scaling``: env step time for 1, 2, 4, 8, 16 drones (the bench scenario), 1, 8, 32 fires
(scenario 3, the line of fires, 2 drones) and K = 1, 2, 4, 8 simulators (``FireTeamVecEnv``,
2 drones each: ``step_us`` per VecEnv step, ``sim_steps_per_s`` = K × VecEnv steps/s).
``dynamics``: per model of ``uavfire.dynamics.available()``: env steps/s with 2 drones, hover
drift over 50 steps at zero command, step length at full command (steady state) and stopping
distance (metres travelled after a full-speed command turns to zero).
"""

from __future__ import annotations

import datetime
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np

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
    "render_fps",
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


def _time_env_steps(env: Any, steps: int, repeats: int, seed: int = 0) -> float:
    """Median seconds per ``env.step`` under gentle random commands; resets are not timed."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    actions = [_gentle(rng, env.num_drones) for _ in range(64)]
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

    from uavfire.training.config import TrainConfig
    from uavfire.training.model_files import build_model, make_vec_env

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
        env.close()
        ours_env.close()
    finally:
        th.set_num_threads(previous_threads)
    td3, ape2 = statistics.median(updates["td3"]), statistics.median(updates["ape2"])
    learn_td3, learn_ape2 = statistics.median(learn["td3"]), statistics.median(learn["ape2"])
    return {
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


# ---------------------------------------------------------------------------- render
def measure_render(scenario: int, sizes: BenchSizes) -> dict[str, float]:
    """Frames/s of the off-screen renderer at 640 × 480 (the env steps between frames)."""
    from uavfire.viz.render import SceneRenderer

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
    sizes: BenchSizes = FULL, *, scenario: int = 6, threads: int = 1, log: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Every section; the report described in the module docstring."""
    if scenario not in range(1, 7):
        raise ValueError(f"scenario must be 1..6, got {scenario!r}")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be an int >= 1, got {threads!r}")
    log = log or (lambda message: None)
    started = time.perf_counter()
    report: dict[str, Any] = {}
    sections: list[tuple[str, Callable[[], dict]]] = [
        ("physics and env", lambda: measure_physics_and_env(scenario, sizes)),
        ("learner", lambda: measure_learner(scenario, sizes, threads)),
        ("render", lambda: measure_render(scenario, sizes)),
        ("scaling", lambda: {"scaling": measure_scaling(scenario, sizes)}),
        ("dynamics", lambda: {"dynamics": measure_dynamics(scenario, sizes)}),
    ]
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
    return "\n".join(lines)
