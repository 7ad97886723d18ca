"""A trained model as a team policy: observations (N, 58) float32 → actions (N, 3).

Handles what a bare ``model.predict`` does not: the model's observation spec (saved in its
file, ``uavfire.observation.ObservationSpec``) must match the env's — a model trained with
the env's ``observe_velocity`` needs that override in ``env_overrides``
(``uavfire.training.model_files.load_team_policy`` reads it from the model's config) — and
an APE2-trained model acts by deterministic APE2 selection (actor action, its shrunk copies
and the heuristics, scored by the scenario's reward predictor and the critics) when the
scenario is known.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

Policy = Callable[[np.ndarray], np.ndarray]


def team_policy(
    model: Any,
    scenario: int | None = None,
    *,
    num_drones: int = 2,
    env_overrides: dict[str, Any] | None = None,
    spec: Any = None,
) -> Policy:
    """The deterministic team policy of an ``APE2TD3`` (or SB3 ``TD3``) model.

    ``env_overrides`` are those of the env the policy will act in (the predictor follows
    its curriculum level, 5 unless given).  Without ``scenario`` the actor alone acts.
    ``spec`` is the model's observation spec (None: unknown, only the input width is
    checked); one that differs from the env's of ``scenario`` is ``ValueError`` naming the
    differences (without ``scenario`` only the width is checked)."""
    from uavfire.agents.ape2 import candidate_predictor
    from uavfire.env import FireTeamEnv

    overrides = {"curriculum_level": 5, **(env_overrides or {})}
    probe = FireTeamEnv(scenario or 1, num_drones=num_drones, **overrides)
    policy = model.policy
    if hasattr(policy, "selection"):
        policy.selection = "actor"
        if scenario is not None and getattr(model, "exploration", None) == "ape2":
            policy.candidate_scorer = candidate_predictor(probe.reward_predictor)
            policy.selection = "ape2"

    def act(obs: np.ndarray) -> np.ndarray:
        actions, _ = model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return np.asarray(actions, dtype=np.float32).reshape(len(obs), 3)

    inputs = int(model.observation_space.shape[0])
    if spec is not None and scenario is not None:
        differences = spec.differences(probe.observation_spec)
        if differences:
            raise ValueError(
                "the model was trained on other observations than this env gives (model vs env): "
                + "; ".join(differences)
            )
    if inputs != probe.observation_size:
        raise ValueError(f"the model takes {inputs} inputs; this env gives {probe.observation_size}")
    act.observation_spec = probe.observation_spec  # type: ignore[attr-defined]
    return act
