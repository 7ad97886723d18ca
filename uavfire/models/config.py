"""The training configuration: one typed, frozen dataclass; YAML and CLI override it.

Precedence: defaults < ``--config FILE.yaml`` < explicit command-line flags.  Unknown
YAML keys are an error that names them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from uavfire.fileio import atomic_write_text, read_yaml_file
from uavfire.observation import LAST_CURRICULUM_LEVEL
from uavfire.validation import (
    NON_NEGATIVE,
    POSITIVE,
    PROBABILITY,
    SEED,
    Choice,
    Flag,
    Integer,
    ListOf,
    Number,
    check_fields,
    shown,
)

DEVICES = ("auto", "cpu", "cuda")
VELOCITY_OBSERVATIONS = ("env", "none")


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on; written resolved to ``<run>/config.yaml``."""

    scenario: int = 5
    """Scenario number (1…6, ``uavfire.scenarios``)."""
    episodes: int = 1000
    """Paper, "Results": 1000 training episodes (5 curriculum levels × 200)."""
    episodes_per_level: int = 200
    """Paper: level = min(5, 1 + episode // episodes_per_level)."""
    max_steps: int = 300
    """Paper: 300-step episodes."""
    learning_starts: int = 20_000
    """Paper, "Replay and Normalization": replay warm-up of 20,000 transitions (drone rows),
    uniform random actions; no update before it."""
    seed: int = 0
    """Seeds the episode draws, the networks and the exploration noise."""
    num_envs: int = 1
    """K simulators stepped together (each drone of each is one batch row)."""
    num_drones: int = 2
    """Drones per simulator (paper: 2)."""
    ape2: bool = True
    """APE2 action selection; False: plain TD3 with Gaussian exploration noise."""
    velocity_observation: str = "env"
    """Beyond the paper: the drone's velocity in the observation.  Its drones are kinematic;
    ours lag their setpoint by ~0.5 s and need metres to brake, and from positions alone
    every learner we tried (APE2 and plain TD3) settled on dashing at the fire and crashing
    in ~15 steps.  "env": the env's ``observe_velocity`` (3 more entries, and APE2's reward
    predictor then models braking); "none": the paper's 58 numbers."""
    video: bool = True
    """Render ``videos/final.mp4`` with the final policy at the end."""
    device: str = "auto"
    """Torch device: auto, cpu or cuda."""
    overlap: bool = False
    """Gradient steps in a second process while this one collects (``uavfire.training.overlap``):
    the loop on two cores, at the price of bit-for-bit reproducibility (the collector acts with
    weights a few gradient steps old).  Off by default: a seeded run repeats exactly."""
    torch_threads: int = 1
    """Intra-op threads: batches are small, so one thread is as fast and shares the CPU."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layers of the actor and of each critic.  Measured (``uavfire bench``, 1 thread,
    batch 256): 64×64 ≈ 180 updates/s, 128×128 ≈ 115, 256×256 ≈ 45; 64×64 is what fits the
    30-minute budget of a 1000-episode run on 2 cores."""
    batch_size: int = 256
    """Minibatch of each gradient step."""
    learning_rate: float = 1e-3
    """Adam step size of actor and critics (SB3's TD3 default)."""
    gamma: float = 0.98
    """Discount: a ~50-step horizon, 5 s of flight."""
    tau: float = 0.005
    """Polyak factor of the target networks."""
    buffer_size: int = 400_000
    """Replay capacity in transitions (rows)."""
    train_freq: int = 1
    """Vector-env steps between updates."""
    gradient_steps: int = 1
    """Gradient steps per update: one per team step, i.e. 0.5 per drone transition with
    2 drones."""
    min_updates_per_episode: int = 300
    """After warm-up, gradient steps owed at each episode's end so that every episode gets
    at least this many (crashes make early episodes ~15 steps: a fixed per-step ratio would
    leave the critic almost untrained)."""
    policy_delay: int = 2
    """TD3's delayed actor: one actor update per this many critic updates."""
    target_policy_noise: float = 0.2
    target_noise_clip: float = 0.5
    exploration_noise: float = 0.1
    """Gaussian action-noise sigma of ``--no-ape2`` (normalised action units)."""
    ape2_sigmas: tuple[float, ...] = (0.1, 0.2, 0.4)
    """APE2's fixed noise levels (never annealed)."""
    ape2_draws: int = 2
    """Noisy candidates per level."""
    ape2_action_scales: tuple[float, ...] = (0.5, 0.25)
    """Candidates: the actor's action times these factors (beyond the paper; see
    ``APE2Settings.action_scales``).  () for the paper's candidate set."""
    ape2_energy_coef: float = 0.05
    """Weight of ‖a − a_prev‖² in the candidate score."""
    ape2_heuristics: bool = True
    """Fire-directed heuristic candidates."""
    ape2_search: bool = True
    """Search candidates while no fire is known (``APE2Settings.search``)."""
    actor_distill: float = 1.0
    """Beyond the paper: weight β of the actor's distillation of APE2's choice (``APE2TD3``'s
    ``distill``): the actor learns what the candidates and critics find instead of only climbing
    Q_1, so that it flies alone.  0: TD3's actor loss (the paper's)."""
    actor_q_weight: float = 0.0
    """α of the distilling actor loss, TD3+BC's weight of the normalised −Q_1 term
    (``APE2TD3``'s ``distill_q_weight``); 0: pure distillation."""
    actor_episode_share: float = 0.8
    """Beyond the paper: share of training episodes after the warm-up in which the actor flies
    alone and APE2 only labels the states it reaches (DAgger; ``APE2TD3``'s
    ``actor_episode_share``).  0: APE2 executes every step (the paper)."""
    checkpoint_every: int = 50
    """Episodes between checkpoints (one is also written at the end)."""
    validation_every: int = 100
    """At the end of training, the kept models of every this many episodes (and the last)
    are compared on validation episodes and the best becomes ``models/best.zip``
    (``uavfire.training.selection``); 0: no comparison."""
    validation_episodes: int = 20
    """Deterministic episodes per compared model."""
    validation_seed: int = 1_000_000
    """Validation episode k is reset with seed validation_seed + k (evaluations use 0 + k or
    1000 + k: no overlap below a million episodes)."""
    trajectory_every: int = 100
    """Paper, Figure 5: trajectories sampled every 100 episodes (and the last)."""
    env_overrides: dict[str, Any] = field(default_factory=dict)
    """Further env overrides (``uavfire.env``), e.g. ``{crash_probability: 0.0}``."""

    def __post_init__(self) -> None:
        if not isinstance(self.env_overrides, dict):
            raise ValueError(f"env_overrides must be a mapping, got {shown(self.env_overrides)}")
        object.__setattr__(self, "env_overrides", dict(self.env_overrides))
        from uavfire.scenarios import get_scenario

        get_scenario(self.scenario)
        check_fields(self, RULES)
        object.__setattr__(self, "net_arch", tuple(int(n) for n in self.net_arch))
        for name in ("ape2_sigmas", "ape2_action_scales"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        for name in ("max_steps", "observe_velocity"):
            if name in self.env_overrides:
                raise ValueError(f"set {name} through the config's own fields, not env_overrides")
        if not self.ape2 and (self.actor_distill or self.actor_episode_share):
            raise ValueError(
                "actor_distill and actor_episode_share need ape2: true (APE2's choice is the target); "
                "set both to 0 for plain TD3"
            )
        from uavfire.dynamics import load_dynamics
        from uavfire.env import build_configs

        try:  # every override checked now, not once the run folder exists
            _, task, _ = build_configs(self.scenario, self.env_overrides)
            load_dynamics(task.dynamics, task.dynamics_params, task.drone_xml)
        except (TypeError, ValueError) as error:
            raise ValueError(f"env_overrides: {error}") from None

    def level(self, episode: int) -> int:
        """Paper's curriculum: the level (1…5) of the episode with this 0-based index."""
        return min(LAST_CURRICULUM_LEVEL, 1 + episode // self.episodes_per_level)

    def env_kwargs(self) -> dict[str, Any]:
        """Overrides for ``FireTeamEnv``."""
        velocity = {"observe_velocity": True} if self.velocity_observation == "env" else {}
        return {"max_steps": self.max_steps, **velocity, **self.env_overrides}

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in data.items()}

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)


def _integers(low: int, high: int, *names: str) -> dict[str, Number]:
    return {name: Integer(low, high) for name in names}


MAX_COUNT = 10**9
RULES: dict[str, object] = {
    **_integers(1, MAX_COUNT, "episodes", "episodes_per_level", "checkpoint_every", "trajectory_every"),
    **_integers(1, MAX_COUNT, "train_freq", "policy_delay"),
    "max_steps": Integer(1, 10_000_000),
    "validation_every": Integer(0, MAX_COUNT),
    "validation_episodes": Integer(1, 1_000_000),
    "validation_seed": Integer(0, 2**31 - 1),
    **_integers(0, MAX_COUNT, "learning_starts", "gradient_steps", "min_updates_per_episode"),
    "seed": SEED,  # 0..2**32-1: numpy.random.seed, which SB3 calls, takes no more
    "num_envs": Integer(1, 64),
    "num_drones": Integer(1, 16),
    "torch_threads": Integer(1, 256),
    "batch_size": Integer(1, 65_536),
    "buffer_size": Integer(1, 100_000_000),
    "ape2_draws": Integer(0, 100),
    "ape2": Flag(),
    "video": Flag(),
    "overlap": Flag(),
    "ape2_heuristics": Flag(),
    "ape2_search": Flag(),
    "velocity_observation": Choice(VELOCITY_OBSERVATIONS),
    "device": Choice(DEVICES),
    "net_arch": ListOf(Integer(1, 4096), min_length=1, max_length=8),
    "learning_rate": Number(0.0, 1.0, low_open=True),
    "gamma": PROBABILITY,
    "tau": Number(0.0, 1.0, low_open=True),
    "target_policy_noise": NON_NEGATIVE,
    "target_noise_clip": NON_NEGATIVE,
    "exploration_noise": NON_NEGATIVE,
    "ape2_sigmas": ListOf(POSITIVE, max_length=16),
    "ape2_action_scales": ListOf(Number(0.0, 1.0), max_length=16),
    "ape2_energy_coef": NON_NEGATIVE,
    "actor_distill": Number(0.0, 1000.0),
    "actor_q_weight": Number(0.0, 1000.0),
    "actor_episode_share": PROBABILITY,
}
"""The rule of every field (``uavfire.validation``); sizes are capped where a typo would
allocate the machine away (``buffer_size``, ``net_arch``, ``batch_size``, ``num_envs``)."""


ADDED_LATER: dict[str, Any] = {
    "validation_every": 0,
    "validation_episodes": 20,
    "validation_seed": 1_000_000,
    "ape2_search": False,
    "actor_distill": 0.0,
    "actor_q_weight": 0.0,
    "actor_episode_share": 0.0,
    "overlap": False,
}
"""Fields added after the first stored configs, with the value a stored config (a run's
``config.yaml``, a model file's ``uavfire.json``) written before them takes: what that run
did (no model comparison, no search candidates, the actor trained by TD3's loss alone)."""


def with_legacy_fields(data: dict[str, Any]) -> dict[str, Any]:
    """A stored config's mapping with the fields it predates filled in (:data:`ADDED_LATER`)."""
    return {**ADDED_LATER, **data}


def field_names() -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(TrainConfig))


def from_mapping(data: dict[str, Any], base: TrainConfig | None = None) -> TrainConfig:
    """Override ``base`` (default: the defaults) with ``data``; unknown keys raise ``ValueError``."""
    if not isinstance(data, dict):
        raise ValueError(f"a config must be a mapping of field names to values, got {type(data).__name__}")
    unknown = sorted(set(data) - set(field_names()), key=str)
    if unknown:
        raise ValueError(f"unknown config key(s) {unknown}; allowed: {sorted(field_names())}")
    return dataclasses.replace(base or TrainConfig(), **data)


def read_yaml(path: str | Path, *, complete: bool = False) -> dict[str, Any]:
    """The mapping of a YAML file of overrides, unchecked; a missing file raises
    ``FileNotFoundError``, a file that is not YAML (or not a mapping) ``ValueError``.
    ``complete``: the file must name every field (a run's own ``config.yaml``)."""
    path = Path(path)
    data = read_yaml_file(path, "config file", limit="config")  # a regular file, capped, no duplicate keys
    data = {} if data is None else data
    required = set(field_names()) - set(ADDED_LATER)
    if complete and (not isinstance(data, dict) or required - set(data)):
        missing = sorted(required - set(data)) if isinstance(data, dict) else ["all"]
        raise ValueError(f"{path} is not a complete run config (missing {missing}); was it emptied or cut?")
    if complete:
        data = with_legacy_fields(data)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a config must be a mapping of field names to values, got {shown(data)}")
    return data


def load_yaml(
    path: str | Path,
    base: TrainConfig | None = None,
    *,
    complete: bool = False,
    then: dict[str, Any] | None = None,
) -> TrainConfig:
    """``base`` (default: the defaults) overridden by a YAML file (:func:`read_yaml`) and then by
    ``then`` (command-line flags); the result is checked once, as a whole, and a bad value is a
    ``ValueError`` that names the file."""
    data = {**read_yaml(path, complete=complete), **(then or {})}
    try:
        return from_mapping(data, base)
    except (ValueError, TypeError) as error:
        raise ValueError(f"{path}: {error}") from None


def save_yaml(config: TrainConfig, path: Path) -> None:
    """Write the resolved config atomically (a temporary beside it, then a rename)."""
    atomic_write_text(path, yaml.safe_dump(config.to_dict(), sort_keys=False))
