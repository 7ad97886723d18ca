"""Policy files of the comparison learner, RLlib's PPO (``uavfire ppo``): one RLModule that
every drone shares, stored without pickles and flown deterministically.

A policy file (``models/policy.pt`` in a ``uavfire ppo`` run folder) is ``torch.save`` of
plain data: ``format``, ``learner`` (``"rllib-ppo"``), ``config`` (the run's ``TrainConfig``
as a mapping: scenario, env settings, network widths), ``ppo`` (the PPO settings, a mapping)
and ``state`` (the module's tensors).  It loads with ``torch.load(weights_only=True)``, which
builds only tensors and plain containers; the module is rebuilt by :func:`module_spec` from
the config and given the tensors.  RLlib's own checkpoints pickle the algorithm and its config;
they are never read.

The deterministic action is the mean of RLlib's diagonal Gaussian (the first three entries of
``action_dist_inputs``), clipped to [-1, 1] as RLlib clips an action to the Box before the env
gets it.  RLlib ships in the ``ray`` wheel (the ``ray`` extra); its ``rllib`` extra is not
installed (it pins ``gymnasium==1.2.2``, below the gymnasium the rest of the stack uses).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavfire.fileio import InputFileError, atomic_write_bytes, read_input_bytes
from uavfire.models.config import TrainConfig, from_mapping, with_legacy_fields

LEARNER = "rllib-ppo"
FORMAT = 1
SUFFIX = ".pt"
"""How a policy file's name ends; ``uavfire eval --checkpoint`` tells it from a model zip by it."""
ACTIVATION = "tanh"
"""The hidden layers' activation: RLlib's default, and PPO's on MuJoCo (Schulman et al. 2017)."""
ACTION_SIZE = 3


def is_policy_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names an RLlib policy file (by its suffix, ``.pt``)."""
    return Path(path).suffix == SUFFIX


def quiet_rllib() -> None:
    """Keep RLlib's import-time and API-migration warnings (a missing ``lz4``, "the new API
    stack", a deprecated module constructor it calls itself) off stderr; errors still show."""
    import logging

    import ray  # noqa: F401 - its logging set-up first, which would reset the level below

    for name in ("ray.rllib", "ray._common.deprecation"):
        logging.getLogger(name).setLevel(logging.ERROR)


def module_spec(config: TrainConfig, observation_size: int) -> Any:
    """The ``RLModuleSpec`` of the shared drone module: RLlib's default PPO module (a policy
    and a value network of ``config.net_arch`` tanh layers each, as PPO's MuJoCo networks; the
    policy's output a diagonal Gaussian's mean and log standard deviation) on
    one drone's observation (``Box(0, 1, (observation_size,))``) and action (``Box(-1, 1, (3,))``)."""
    quiet_rllib()
    from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import DefaultPPOTorchRLModule
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from uavfire.agents.vec_env import row_spaces

    observation_space, action_space = row_spaces(observation_size)
    return RLModuleSpec(
        module_class=DefaultPPOTorchRLModule,
        observation_space=observation_space,
        action_space=action_space,
        model_config=DefaultModelConfig(
            fcnet_hiddens=list(config.net_arch), fcnet_activation=ACTIVATION, vf_share_layers=False
        ),
    )


def save_policy(path: str | Path, module: Any, config: TrainConfig, ppo: dict[str, Any]) -> Path:
    """Write ``module``'s tensors with ``config`` and the PPO settings ``ppo`` to ``path``
    through a temporary file and a rename (a reader sees the old file or the new one)."""
    import torch

    data = {
        "format": FORMAT,
        "learner": LEARNER,
        "config": config.to_dict(),
        "ppo": dict(ppo),
        "state": {name: tensor.detach().cpu().clone() for name, tensor in module.state_dict().items()},
    }
    buffer = io.BytesIO()
    torch.save(data, buffer)
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)


@dataclass(frozen=True)
class PolicyFile:
    """An RLlib policy file, read (:meth:`read`)."""

    path: Path
    recipe: TrainConfig
    """The config of the run that trained it (its env settings and network widths)."""
    ppo: dict[str, Any]
    """The PPO settings it was trained with (as stored; for the record)."""
    state: dict[str, Any]
    """The module's tensors."""

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> PolicyFile:
        """The policy file at ``path``; a missing one is ``FileNotFoundError``, one that is not
        a regular file, is too large or is not a policy file of this format ``InputFileError``."""
        import torch

        path = Path(path)
        if not os.path.lexists(path):
            raise FileNotFoundError(
                f"policy {str(path)!r} does not exist (expected a .pt saved by uavfire ppo)"
            )
        raw = read_input_bytes(path, "policy", limit="model")
        try:
            data = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
        except Exception as error:  # torch raises many kinds for a torn or foreign file
            raise InputFileError(
                f"policy {str(path)!r} is not a policy file saved by uavfire ppo ({type(error).__name__})"
            ) from None
        if not isinstance(data, dict) or data.get("learner") != LEARNER or data.get("format") != FORMAT:
            raise InputFileError(
                f"policy {str(path)!r} is not a {LEARNER} policy file of format {FORMAT} "
                "(expected a .pt saved by uavfire ppo)"
            )
        for key, kind in (("config", dict), ("ppo", dict), ("state", dict)):
            if not isinstance(data.get(key), kind):
                raise InputFileError(f"policy {str(path)!r}: its {key!r} entry is missing or not a mapping")
        try:
            config = from_mapping(with_legacy_fields(data["config"]))
        except ValueError as error:
            raise InputFileError(f"policy {str(path)!r}: its config: {error}") from None
        return cls(path, config, data["ppo"], data["state"])

    def module(self, observation_size: int) -> Any:
        """The RLModule rebuilt (:func:`module_spec`) with the stored tensors, in eval mode;
        tensors that do not fit the config's network are ``InputFileError``."""
        module = module_spec(self.recipe, observation_size).build()
        try:
            module.load_state_dict(self.state)
        except (RuntimeError, KeyError) as error:
            first = str(error).strip().splitlines()[0]
            raise InputFileError(
                f"policy {str(self.path)!r}: its tensors do not fit its config ({first})"
            ) from None
        module.eval()
        return module


class DeterministicPolicy:
    """A team policy (observations (N, D) → actions (N, 3)) from an RLlib PPO module: each
    drone's Gaussian mean, clipped to [-1, 1]."""

    def __init__(self, module: Any) -> None:
        self.module = module

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            obs = torch.as_tensor(np.asarray(observations, dtype=np.float32))
            inputs = self.module.forward_inference({"obs": obs})["action_dist_inputs"]
        return np.clip(inputs[:, :ACTION_SIZE].numpy().astype(np.float64), -1.0, 1.0)


def load_policy(
    path: str | os.PathLike[str], scenario: int | None = None
) -> tuple[DeterministicPolicy, PolicyFile]:
    """The deterministic team policy of the policy file at ``path`` and the file; a file
    trained on another scenario than ``scenario`` (when given) is ``ValueError``."""
    from uavfire.models.files import network_env

    policy_file = PolicyFile.read(path)
    if scenario is not None and policy_file.recipe.scenario != scenario:
        raise ValueError(
            f"policy {str(path)!r} was trained on scenario {policy_file.recipe.scenario}, not {scenario}"
        )
    size = network_env(policy_file.recipe).observation_space.shape[0]
    return DeterministicPolicy(policy_file.module(size)), policy_file
