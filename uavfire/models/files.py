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

A file's metadata is read once, into a :class:`ModelFile` (its config, the env overrides that
config needs, its observation spec); a model that only acts is built on its spaces alone
(``uavfire.agents.vec_env.SpacesVecEnv``), with no simulator unless the file stores no spec.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavfire.fileio import LIMITS, InputFileError, MiB, check_input_file, open_zip, read_zip_entry
from uavfire.models.config import TrainConfig, from_mapping, load_yaml, with_legacy_fields
from uavfire.observation import ObservationSpec, observation_size

METADATA = "uavfire.json"
FORMAT = 1
METADATA_LIMIT = 4 * MiB
"""Largest ``uavfire.json`` read (a config and an observation spec: ~3 kB)."""
DATA_LIMIT = 64 * MiB
"""Largest SB3 ``data`` entry read (~20 kB: plain values and pickles kept as strings)."""


def _model_zip(path: Path, entry_limit: int = LIMITS["model"]):
    """:func:`uavfire.fileio.open_zip` of a model file: ``uavfire.json`` and ``data`` capped
    as above, every other entry at ``entry_limit``."""
    limits = {METADATA: METADATA_LIMIT, "data": DATA_LIMIT}
    return open_zip(path, "model", limit="model", entry_limit=entry_limit, entry_limits=limits)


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


def network_env(config: TrainConfig, spec: ObservationSpec | None = None) -> Any:
    """What a model of ``config`` that only acts is built on: a ``SpacesVecEnv`` of
    ``config.num_drones`` rows of the observations of ``spec`` (default: those of
    ``config``'s env, their size found without simulating)."""
    from uavfire.agents.vec_env import SpacesVecEnv
    from uavfire.env import build_configs

    if spec is not None:
        return SpacesVecEnv(spec.size, config.num_drones)
    _, task, _ = build_configs(config.scenario, config.env_kwargs())
    size = observation_size(
        task.max_visible_fires,
        task.observe_velocity,
        task.observe_role,
        task.observe_coverage,
        task.coverage_rings,
    )
    return SpacesVecEnv(size, config.num_drones)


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
    import zipfile

    with zipfile.ZipFile(path, "a") as archive:
        archive.writestr(METADATA, json.dumps(metadata))


def _read_metadata(path: Path) -> dict | None:
    try:
        with _model_zip(path) as archive:
            if METADATA not in archive.namelist():
                return None
            data = json.loads(read_zip_entry(archive, METADATA, f"model {str(path)!r}", limit=METADATA_LIMIT))
    except InputFileError:
        raise
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:
        raise ValueError(f"cannot read model {str(path)!r}: {type(error).__name__}: {error}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("config"), dict):
        raise ValueError(f"model {str(path)!r}: {METADATA} is not a uavfire model description")
    return data


def gradient_updates(path: Path) -> int | None:
    """How many gradient steps the model at ``path`` had taken when it was saved (SB3's
    ``_n_updates``), or None when the file does not say; 0 is the initialised network."""
    try:
        with _model_zip(path) as archive:
            data = json.loads(read_zip_entry(archive, "data", f"model {str(path)!r}", limit=DATA_LIMIT))
    except (KeyError, OSError, ValueError, RecursionError):  # InputFileError, JSONDecodeError
        return None
    updates = data.get("_n_updates") if isinstance(data, dict) else None
    return updates if isinstance(updates, int) and not isinstance(updates, bool) and updates >= 0 else None


def read_config(path: Path) -> TrainConfig | None:
    """The ``TrainConfig`` inside a model file, or None when it has none; a file that is not
    a zip, or whose metadata is malformed, is ``ValueError``."""
    data = _read_metadata(path)
    return None if data is None else _stored_config(data)


def _stored_config(metadata: dict) -> TrainConfig:
    """The ``TrainConfig`` of a file's ``uavfire.json`` (the fields it predates filled in)."""
    return from_mapping(with_legacy_fields(metadata["config"]))


def run_config_of(path: Path) -> Path:
    """Where a checkpoint's run keeps its ``config.yaml`` (``<run>/checkpoints/ep-N/model.zip``);
    a path that is a symbolic-link loop is ``InputFileError``."""
    try:
        resolved = Path(path).resolve()
    except (OSError, RuntimeError):  # a symbolic-link loop: check_input_file names it
        check_input_file(path, "model", limit="model")
        raise
    return resolved.parent.parent.parent / "config.yaml"


@dataclass(frozen=True)
class ModelFile:
    """A model file's metadata, read once (:meth:`read`)."""

    path: Path
    """The file (the path given, or that path with ``.zip`` where only that exists)."""
    config: TrainConfig | None
    """The config it was trained with: its own ``uavfire.json``'s, else its run's
    ``config.yaml``'s, else None (a bare SB3 zip)."""
    spec: ObservationSpec | None
    """The observation spec of the env it was trained in; None when the file stores none."""

    @classmethod
    def read(cls, path: str | Path) -> ModelFile:
        """The metadata of the model at ``path``.  A missing file is ``FileNotFoundError``; one
        that is not a regular file, is not a zip or has malformed metadata is ``ValueError``."""
        path = Path(path)
        if not os.path.lexists(path) and path.with_suffix(".zip").is_file():
            path = path.with_suffix(".zip")
        if not os.path.lexists(path):
            raise FileNotFoundError(
                f"model {str(path)!r} does not exist (expected a .zip saved by uavfire train)"
            )
        check_input_file(path, "model", limit="model")  # a regular file: not a pipe, a device, a loop
        data = _read_metadata(path)
        config = None if data is None else _stored_config(data)
        if config is None and run_config_of(path).is_file():
            config = load_yaml(run_config_of(path), complete=True)
        spec = None
        if data is not None and "observation_spec" in data:
            try:
                spec = ObservationSpec.from_dict(data["observation_spec"])
            except ValueError as error:
                raise ValueError(f"model {str(path)!r}: {error}") from None
        return cls(path, config, spec)

    @property
    def env_overrides(self) -> dict[str, Any]:
        """:func:`config_env_overrides` of its config; {} when unknown."""
        return {} if self.config is None else config_env_overrides(self.config)


def load_model(
    path: Path, config: TrainConfig, env: Any, *, device: str = "cpu", buffer_size: int | None = None
):
    """A model of ``config`` on ``env`` with the tensors of ``path`` (no unpickling).  Every
    entry of the file must declare a size that tensors of this model fit in (its weights,
    their targets and Adam's two moments: 4 × the policy's bytes, and 1 MB for headers),
    checked before SB3 inflates any."""
    model = build_model(config.replace(device=device), env, buffer_size=buffer_size)
    weights = sum(t.numel() * t.element_size() for t in model.policy.state_dict().values())
    with _model_zip(path, entry_limit=4 * weights + MiB):
        pass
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


def load_team_policy(
    model: str | Path | ModelFile,
    scenario: int | None = None,
    *,
    num_drones: int = 2,
    env_overrides: dict[str, Any] | None = None,
    device: str = "cpu",
    trust_pickle: bool = False,
    selection: str | None = None,
):
    """The deterministic team policy (``uavfire.agents.policy.team_policy``, with its
    ``selection``) of the model at ``model`` (a path, or its :class:`ModelFile` already read),
    acting in an env with ``env_overrides`` (default: the :attr:`ModelFile.env_overrides` of
    its config).  Its networks are built on its stored spec's spaces; a file that stores none
    is held to the spec of its config's env, which is then built.

    A missing file is ``FileNotFoundError``; an unreadable one, or one that could only be
    loaded by unpickling (no ``uavfire.json``, no run folder) without ``trust_pickle``, is
    ``ValueError``."""
    from uavfire.agents.policy import team_policy

    model_file = model if isinstance(model, ModelFile) else ModelFile.read(model)
    path, config, spec = model_file.path, model_file.config, model_file.spec
    if config is not None:
        if spec is None:  # saved before specs were, or loaded through its run's config.yaml
            env = make_vec_env(config.replace(num_envs=1))
            spec = env.observation_spec  # the check is never skipped
        else:
            env = network_env(config, spec)
        loaded = load_model(path, config, env, device=device, buffer_size=1)
    elif trust_pickle:
        loaded = load_trusted_sb3(path, device)
    else:
        raise ValueError(
            f"model {str(path)!r} carries no {METADATA} and has no run config.yaml beside it; loading "
            "it would unpickle code from the file: pass --trust-pickle if you trust where it came from"
        )
    # --trust-pickle: an SB3 file says nothing of its observations (spec None): only the width is checked
    overrides = model_file.env_overrides if env_overrides is None else dict(env_overrides)
    try:
        return team_policy(
            loaded, scenario, num_drones=num_drones, env_overrides=overrides, spec=spec, selection=selection
        )
    except ValueError as error:
        raise ValueError(f"model {str(path)!r}: {error}") from None
