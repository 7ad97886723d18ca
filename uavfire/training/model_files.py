"""Model files that load without running code from them.

An SB3 ``.zip`` keeps the algorithm's attributes in a ``data`` entry whose classes and
schedules are cloudpickled (``":serialized:"``); ``BaseAlgorithm.load`` unpickles them, so a
crafted file runs whatever it carries.  uavfire's model files are SB3 zips with one more entry,
``uavfire.json`` (the run's ``TrainConfig`` as plain data).  Loading builds a fresh model from
that config and reads only the tensors, through ``set_parameters`` (``torch.load`` with
``weights_only=True``); ``data`` is never unpickled (:func:`gradient_updates` reads one plain
integer from it as JSON, where the pickled entries stay strings).

A zip without ``uavfire.json`` (saved by an older uavfire, or by SB3 itself) loads from its
run's ``config.yaml`` when it sits in a run folder, and otherwise only with
``trust_pickle=True`` (``--trust-pickle``): SB3's own loader, for files you trust.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from uavfire.training.config import TrainConfig, from_mapping, load_yaml, with_legacy_fields

METADATA = "uavfire.json"
FORMAT = 1


def build_model(config: TrainConfig, env: Any, *, buffer_size: int | None = None) -> Any:
    """A fresh ``APE2TD3`` of ``config`` on ``env`` (an SB3 VecEnv); ``buffer_size``
    overrides the replay capacity (a model that only acts needs none)."""
    from stable_baselines3.common.noise import NormalActionNoise

    from uavfire.agents.ape2 import APE2TD3, APE2Settings

    c = config
    noise = None
    if not c.ape2:
        noise = NormalActionNoise(np.zeros(3), np.full(3, c.exploration_noise))
    return APE2TD3(
        "MlpPolicy",
        env,
        exploration="ape2" if c.ape2 else "gaussian",
        ape2=APE2Settings(
            noise_sigmas=c.ape2_sigmas,
            draws_per_sigma=c.ape2_draws,
            action_scales=c.ape2_action_scales,
            energy_coef=c.ape2_energy_coef,
            heuristics=c.ape2_heuristics,
            search=c.ape2_search,
        ),
        distill=c.actor_distill,
        distill_q_weight=c.actor_q_weight,
        actor_episode_share=c.actor_episode_share,
        learning_rate=c.learning_rate,
        buffer_size=c.buffer_size if buffer_size is None else buffer_size,
        learning_starts=c.learning_starts,
        batch_size=c.batch_size,
        tau=c.tau,
        gamma=c.gamma,
        train_freq=(c.train_freq, "step"),
        gradient_steps=c.gradient_steps,
        action_noise=noise,
        policy_delay=c.policy_delay,
        target_policy_noise=c.target_policy_noise,
        target_noise_clip=c.target_noise_clip,
        policy_kwargs={"net_arch": list(c.net_arch)},
        seed=c.seed,
        device=c.device,
        verbose=0,
    )


def make_vec_env(config: TrainConfig, *, curriculum: Any = None) -> Any:
    """The ``FireTeamVecEnv`` a run of ``config`` trains on."""
    from uavfire.agents.vec_env import FireTeamVecEnv

    return FireTeamVecEnv(
        config.scenario,
        num_sims=config.num_envs,
        num_drones=config.num_drones,
        seed=config.seed,
        curriculum=curriculum,
        **config.env_kwargs(),
    )


def save_model(model: Any, path: Path, config: TrainConfig) -> None:
    """SB3's zip of ``model`` plus ``uavfire.json`` with ``config`` and the observation spec of
    the env it trains on (``uavfire.observation.ObservationSpec``)."""
    model.save(path)
    metadata: dict[str, Any] = {"format": FORMAT, "config": config.to_dict()}
    spec = getattr(model.get_env(), "observation_spec", None)
    if spec is not None:
        metadata["observation_spec"] = spec.to_dict()
    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr(METADATA, json.dumps(metadata))


def _read_metadata(path: Path) -> dict | None:
    try:
        with zipfile.ZipFile(path) as archive:
            if METADATA not in archive.namelist():
                return None
            data = json.loads(archive.read(METADATA))
    except (zipfile.BadZipFile, OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"cannot read model {str(path)!r}: {type(error).__name__}: {error}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("config"), dict):
        raise ValueError(f"model {str(path)!r}: {METADATA} is not a uavfire model description")
    return data


def gradient_updates(path: Path) -> int | None:
    """How many gradient steps the model at ``path`` had taken when it was saved (SB3's
    ``_n_updates``), or None when the file does not say; 0 is the initialised network."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    updates = data.get("_n_updates") if isinstance(data, dict) else None
    return updates if isinstance(updates, int) and not isinstance(updates, bool) and updates >= 0 else None


def read_observation_spec(path: Path) -> Any:
    """The observation spec a model file was trained on, or None when it carries none (saved
    before specs were stored); a malformed one is ``ValueError``."""
    from uavfire.observation import ObservationSpec

    data = _read_metadata(path)
    if data is None or "observation_spec" not in data:
        return None
    try:
        return ObservationSpec.from_dict(data["observation_spec"])
    except ValueError as error:
        raise ValueError(f"model {str(path)!r}: {error}") from None


def read_config(path: Path) -> TrainConfig | None:
    """The ``TrainConfig`` inside a model file, or None when it has none; a file that is not
    a zip, or whose metadata is malformed, is ``ValueError``."""
    data = _read_metadata(path)
    return None if data is None else from_mapping(with_legacy_fields(data["config"]))


def run_config_of(path: Path) -> Path:
    """Where a checkpoint's run keeps its ``config.yaml`` (``<run>/checkpoints/ep-N/model.zip``)."""
    return Path(path).resolve().parent.parent.parent / "config.yaml"


def model_config(path: Path) -> TrainConfig | None:
    """The config a model file was trained with: its own ``uavfire.json``, else its run's
    ``config.yaml``, else None."""
    config = read_config(path)
    if config is None and run_config_of(path).is_file():
        config = load_yaml(run_config_of(path), complete=True)
    return config


def load_model(
    path: Path, config: TrainConfig, env: Any, *, device: str = "cpu", buffer_size: int | None = None
):
    """A model of ``config`` on ``env`` with the tensors of ``path`` (no unpickling)."""
    model = build_model(config.replace(device=device), env, buffer_size=buffer_size)
    try:
        model.set_parameters(str(path), exact_match=True, device=device)
    except Exception as error:  # noqa: BLE001 - any failure is the file's: report it in one line
        raise ValueError(f"cannot load model {str(path)!r}: {type(error).__name__}: {error}") from None
    return model


def load_trusted_sb3(path: Path, device: str = "cpu") -> Any:
    """SB3's own loader, which unpickles the file's ``data``: only for files you trust."""
    from stable_baselines3 import TD3

    from uavfire.agents.ape2 import APE2TD3

    try:
        return APE2TD3.load(str(path), device=device)
    except Exception:  # noqa: BLE001 - a plain SB3 TD3 zip; anything else fails below with its reason
        try:
            return TD3.load(str(path), device=device)
        except Exception as error:
            raise ValueError(f"cannot load model {str(path)!r}: {type(error).__name__}: {error}") from error


def config_env_overrides(config: TrainConfig) -> dict[str, Any]:
    """Env overrides a policy of ``config`` needs to see the env it trains in (its
    ``env_overrides`` and velocity observation; not ``max_steps``)."""
    return {k: v for k, v in config.env_kwargs().items() if k != "max_steps"}


def trained_env_overrides(path: str | Path) -> dict[str, Any]:
    """:func:`config_env_overrides` of the config a saved model was trained with; {} when
    unknown."""
    config = model_config(Path(path)) if Path(path).is_file() else None
    return {} if config is None else config_env_overrides(config)


def load_team_policy(
    path: str | Path,
    scenario: int | None = None,
    *,
    num_drones: int = 2,
    env_overrides: dict[str, Any] | None = None,
    device: str = "cpu",
    trust_pickle: bool = False,
    selection: str | None = None,
):
    """The deterministic team policy (``uavfire.agents.policy.team_policy``, with its
    ``selection``) of the model at ``path``, acting in an env with ``env_overrides``
    (default: :func:`trained_env_overrides`).

    A missing file is ``FileNotFoundError``; an unreadable one, or one that could only be
    loaded by unpickling (no ``uavfire.json``, no run folder) without ``trust_pickle``, is
    ``ValueError``."""
    from uavfire.agents.policy import team_policy

    path = Path(path)
    if not path.is_file() and path.with_suffix(".zip").is_file():
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(
            f"model {str(path)!r} does not exist (expected a .zip saved by uavfire train)"
        )
    config = model_config(path)
    if config is not None:
        env = make_vec_env(config.replace(num_envs=1))
        model = load_model(path, config, env, device=device, buffer_size=1)
    elif trust_pickle:
        model = load_trusted_sb3(path, device)
    else:
        raise ValueError(
            f"model {str(path)!r} carries no {METADATA} and has no run config.yaml beside it; loading "
            "it would unpickle code from the file: pass --trust-pickle if you trust where it came from"
        )
    overrides = trained_env_overrides(path) if env_overrides is None else dict(env_overrides)
    spec = read_observation_spec(path) if config is not None else None
    try:
        return team_policy(
            model, scenario, num_drones=num_drones, env_overrides=overrides, spec=spec, selection=selection
        )
    except ValueError as error:
        raise ValueError(f"model {str(path)!r}: {error}") from None
