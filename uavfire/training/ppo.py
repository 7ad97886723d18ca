"""The comparison learner: RLlib's multi-agent PPO (new API stack) on the PettingZoo env,
one module shared by every drone (parameter sharing, as APE2-TD3's shared actor), trained for
a wall-clock budget, an iteration count or the recipe's episodes, whichever ends first.

The env is ``uavfire.env.FireParallelEnv`` with the recipe's settings (``TrainConfig``:
scenario, drones, ``max_steps``, velocity observation, ``env_overrides``) and its curriculum
(:class:`CurriculumParallelEnv`: the level of the next episode from the episodes completed, as
``TrainConfig.level``), wrapped by RLlib's ``ParallelPettingZooEnv``.  Sampling and learning
run in this process (no env-runner or learner actors), on one torch thread; Ray starts a local
instance of one CPU for the algorithm's bookkeeping.

A run folder (``uavfire ppo --out DIR``, new or empty) gets ``config.yaml`` (the recipe and the
PPO settings), ``progress.csv`` (one row an iteration) and ``models/policy.pt``
(``uavfire.models.rllib``: rewritten atomically every ``save_every`` iterations and at the end).
A run is not resumable: RLlib's checkpoints pickle the algorithm; the last policy file stays.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from uavfire.env import FireParallelEnv
from uavfire.fileio import atomic_write_text
from uavfire.models.config import TrainConfig

ENV_NAME = "uavfire-ppo"
OBJECT_STORE_BYTES = 100 * 1024**2
"""The local Ray instance's object store: nothing but small bookkeeping passes through it."""
POLICY_ID = "shared"
POLICY_FILE = "models/policy.pt"
PROGRESS = "progress.csv"
PROGRESS_FIELDS = (
    "iteration",
    "wall_s",
    "env_steps",
    "episodes",
    "curriculum_level",
    "episode_return_mean",
    "episode_len_mean",
)


@dataclass(frozen=True)
class PPOSettings:
    """PPO's own settings; the env, discount and network widths come from the ``TrainConfig``.
    Defaults: PPO's MuJoCo settings (Schulman et al. 2017, "Proximal Policy Optimization
    Algorithms", Table 3: 2048 steps a batch, Adam 3e-4, 10 epochs, minibatches of 64,
    GAE λ 0.95; clip ε 0.2, their best in Table 1; separate policy and value networks)."""

    minutes: float | None = field(default=None, metadata={"help": "wall-clock budget of the training"})
    iterations: int | None = field(default=None, metadata={"help": "training iterations"})
    train_batch_size: int = field(
        default=2048, metadata={"help": "env steps sampled an iteration (a sample per drone each)"}
    )
    minibatch_size: int = field(default=64, metadata={"help": "samples a gradient step"})
    num_epochs: int = field(default=10, metadata={"help": "passes over each iteration's batch"})
    lr: float = field(default=3e-4, metadata={"help": "Adam's learning rate"})
    gae_lambda: float = field(default=0.95, metadata={"help": "GAE's lambda"})
    clip_param: float = field(default=0.2, metadata={"help": "PPO's clip epsilon"})
    entropy_coeff: float = field(default=0.0, metadata={"help": "entropy bonus coefficient"})
    vf_clip_param: float = field(
        default=1000.0,
        metadata={"help": "RLlib's clamp of each sample's squared value error (RLlib's default: 10)"},
    )
    save_every: int = field(default=10, metadata={"help": "iterations between rewrites of models/policy.pt"})

    def __post_init__(self) -> None:
        if self.minutes is not None and not (math.isfinite(self.minutes) and self.minutes > 0):
            raise ValueError(f"minutes must be a positive number, got {self.minutes!r}")
        for name in ("iterations", "train_batch_size", "minibatch_size", "num_epochs", "save_every"):
            value = getattr(self, name)
            if value is None and name == "iterations":
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an int of at least 1, got {value!r}")
        if self.minibatch_size > self.train_batch_size:
            raise ValueError(
                f"minibatch_size ({self.minibatch_size}) must be at most "
                f"train_batch_size ({self.train_batch_size})"
            )
        for name in ("lr", "gae_lambda", "clip_param", "vf_clip_param"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not (isinstance(self.entropy_coeff, (int, float)) and self.entropy_coeff >= 0):
            raise ValueError(f"entropy_coeff must be a number of at least 0, got {self.entropy_coeff!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class CurriculumParallelEnv(FireParallelEnv):
    """``FireParallelEnv`` of a recipe that sets each episode's curriculum level from the
    episodes it has completed (``TrainConfig.level``)."""

    def __init__(self, config: TrainConfig, seed: int | None = None) -> None:
        super().__init__(config.scenario, num_drones=config.num_drones, seed=seed, **config.env_kwargs())
        self.level_of = config.level
        self.episodes_completed = 0

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.set_curriculum_level(self.level_of(self.episodes_completed))
        return super().reset(seed, options)

    def step(self, actions: dict[str, Any]):
        out = super().step(actions)
        if not self.agents:
            self.episodes_completed += 1
        return out


def algorithm_config(config: TrainConfig, settings: PPOSettings) -> Any:
    """RLlib's ``PPOConfig`` of a run: the registered env, one shared module
    (``uavfire.models.rllib.module_spec``), sampling and learning in this process."""
    from uavfire.models.rllib import quiet_rllib

    quiet_rllib()
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    from ray.tune.registry import register_env

    from uavfire.models.files import network_env
    from uavfire.models.rllib import module_spec

    def make_env(env_config: dict[str, Any]) -> Any:
        return ParallelPettingZooEnv(CurriculumParallelEnv(config, seed=config.seed))

    register_env(ENV_NAME, make_env)
    size = network_env(config).observation_space.shape[0]
    spec = module_spec(config, size)
    return (
        PPOConfig()
        .environment(ENV_NAME)
        .env_runners(num_env_runners=0, rollout_fragment_length="auto")
        .learners(num_learners=0)
        .training(
            train_batch_size_per_learner=settings.train_batch_size,
            minibatch_size=settings.minibatch_size,
            num_epochs=settings.num_epochs,
            lr=settings.lr,
            gamma=config.gamma,
            lambda_=settings.gae_lambda,
            clip_param=settings.clip_param,
            entropy_coeff=settings.entropy_coeff,
            vf_clip_param=settings.vf_clip_param,
        )
        .multi_agent(policies={POLICY_ID}, policy_mapping_fn=lambda agent_id, *args, **kwargs: POLICY_ID)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={POLICY_ID: spec}))
        .debugging(seed=config.seed)
    )


def progress_row(
    iteration: int, wall_s: float, result: dict[str, Any], config: TrainConfig
) -> dict[str, Any]:
    """One ``progress.csv`` row from an RLlib result (``curriculum_level``: the next episode's)."""
    runners = result.get("env_runners", {})
    episodes = int(runners.get("num_episodes_lifetime", 0))
    return {
        "iteration": iteration,
        "wall_s": round(wall_s, 2),
        "env_steps": int(result.get("num_env_steps_sampled_lifetime", 0)),
        "episodes": episodes,
        "curriculum_level": config.level(episodes),
        "episode_return_mean": _number(runners.get("episode_return_mean")),
        "episode_len_mean": _number(runners.get("episode_len_mean")),
    }


def run_ends(row: dict[str, Any], config: TrainConfig, settings: PPOSettings) -> bool:
    """Whether the run stops after the iteration of ``progress.csv`` row ``row``: its
    ``config.episodes`` episodes, ``settings.iterations`` iterations or ``settings.minutes``
    of wall-clock time reached."""
    return (
        int(row["episodes"]) >= config.episodes
        or (settings.iterations is not None and int(row["iteration"]) >= settings.iterations)
        or (settings.minutes is not None and float(row["wall_s"]) >= settings.minutes * 60.0)
    )


def finished_run(run_dir: str | Path, config: TrainConfig, settings: PPOSettings) -> dict[str, Any] | None:
    """The last ``progress.csv`` row of the run in ``run_dir`` if that run ended
    (:func:`run_ends`; its policy file was saved before the row was written), else None."""
    run_dir = Path(run_dir)
    try:
        with (run_dir / PROGRESS).open(newline="") as stream:
            rows = list(csv.DictReader(stream))
    except OSError:
        return None
    if not rows or not (run_dir / POLICY_FILE).is_file():
        return None
    try:
        last = {**rows[-1], "iteration": int(rows[-1]["iteration"]), "wall_s": float(rows[-1]["wall_s"])}
        last["episodes"] = int(last["episodes"])
        return last if run_ends(last, config, settings) else None
    except (KeyError, TypeError, ValueError):  # a torn or foreign file: the run did not end
        return None


def _number(value: Any) -> float | str:
    return "" if value is None or not math.isfinite(float(value)) else round(float(value), 4)


def _write_progress(path: Path, rows: list[dict[str, Any]]) -> None:
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=PROGRESS_FIELDS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, text.getvalue())


def write_run_config(run_dir: Path, config: TrainConfig, settings: PPOSettings) -> None:
    """``config.yaml`` of a ``uavfire ppo`` run: the recipe and, under ``ppo:``, the settings."""
    text = yaml.safe_dump({"learner": "rllib-ppo", "recipe": config.to_dict(), "ppo": settings.to_dict()})
    atomic_write_text(run_dir / "config.yaml", text)


def train_ppo(
    config: TrainConfig, settings: PPOSettings, run_dir: str | Path, *, progress: bool = True
) -> dict[str, Any]:
    """Train RLlib's PPO on ``config``'s env into ``run_dir`` (which must be new or empty and is
    locked meanwhile); return the last ``progress.csv`` row with ``policy`` (the file's path).
    Stops at ``settings.minutes``, ``settings.iterations`` or ``config.episodes`` episodes."""
    import ray
    import torch
    from tqdm import tqdm

    from uavfire.models.rllib import save_policy
    from uavfire.outputs import check_fresh_folder
    from uavfire.training.checkpoints import RunLock

    run_dir = Path(run_dir)
    check_fresh_folder(run_dir, "run folder", markers=(), command="uavfire ppo")  # before any write
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = RunLock(run_dir)
    lock.acquire()
    try:
        check_fresh_folder(run_dir, "run folder", markers=(), command="uavfire ppo")  # another run's
        write_run_config(run_dir, config, settings)
        torch.set_num_threads(config.torch_threads)
        started_ray = not ray.is_initialized()
        if started_ray:
            ray.init(
                address="local",  # a fresh instance, never a cluster this machine happens to run
                num_cpus=1,
                object_store_memory=OBJECT_STORE_BYTES,
                include_dashboard=False,
                log_to_driver=False,
                logging_level="error",
            )
        algo = algorithm_config(config, settings).build_algo()
        rows: list[dict[str, Any]] = []
        policy = run_dir / POLICY_FILE
        bar = tqdm(total=config.episodes, unit="ep", disable=not progress, desc="ppo")
        start = time.perf_counter()
        try:
            while True:
                result = algo.train()
                wall = time.perf_counter() - start
                row = progress_row(len(rows) + 1, wall, result, config)
                done = run_ends(row, config, settings)
                if done or row["iteration"] % settings.save_every == 0:
                    save_policy(policy, algo.get_module(POLICY_ID), config, settings.to_dict())
                rows.append(row)  # after the policy: a row that ends the run has its policy saved
                _write_progress(run_dir / PROGRESS, rows)
                bar.n = min(row["episodes"], config.episodes)
                bar.set_postfix(it=row["iteration"], ret=row["episode_return_mean"], refresh=False)
                bar.refresh()
                if done:
                    break
        finally:
            bar.close()
            algo.stop()
            if started_ray:
                ray.shutdown()
        return {**rows[-1], "policy": str(policy)}
    finally:
        lock.release()
