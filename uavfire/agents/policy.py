"""A trained model as a team policy: observations (N, 58) float32 → actions (N, 3).

Handles what a bare ``model.predict`` does not: the model's observation spec (saved in its
file, ``uavfire.observation.ObservationSpec``) must match the env's — a model trained with
the env's ``observe_velocity`` needs that override in ``env_overrides``
(``uavfire.models.files.load_team_policy`` reads it from the model's config) — and
an APE2-trained model acts by deterministic APE2 selection (actor action, its shrunk copies
and the heuristics, scored by the scenario's reward predictor and the critics) when the
scenario is known.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from uavfire.observation import LAST_CURRICULUM_LEVEL

Policy = Callable[[np.ndarray], np.ndarray]
SELECTIONS = ("actor", "ape2", "ape2-paper")
"""How a trained model's team policy acts (:func:`team_policy`)."""


def team_policy(
    model: Any,
    scenario: int | None = None,
    *,
    num_drones: int = 2,
    env_overrides: dict[str, Any] | None = None,
    spec: Any = None,
    selection: str | None = None,
) -> Policy:
    """The deterministic team policy of an ``APE2TD3`` (or SB3 ``TD3``) model.

    ``env_overrides`` are those of the env the policy will act in (the predictor follows
    its curriculum level, the last unless given).  ``selection`` (:data:`SELECTIONS`): ``"actor"``
    the actor's action alone; ``"ape2"`` APE2's choice among all the model's candidates
    (``scenario`` needed, for the reward predictor); ``"ape2-paper"`` APE2 with the paper's
    candidates only (the actor's action and its scaled copies: no heuristic or search
    candidates).  None: ``"ape2"`` for an APE2-trained model when ``scenario`` is given,
    else ``"actor"``.  An unknown value, or an APE2 selection for a model without APE2, is
    ``ValueError``.  Under APE2 selection ``model.policy.family_counts`` counts the executed
    actions per candidate family.
    ``spec`` is the model's observation spec (None: unknown, only the input width is
    checked); one that differs from the env's of ``scenario`` is ``ValueError`` naming the
    differences (without ``scenario`` only the width is checked)."""
    from dataclasses import replace

    from uavfire.agents.ape2 import candidate_predictor
    from uavfire.env import FireTeamEnv

    ape2_model = hasattr(model.policy, "selection") and getattr(model, "exploration", None) == "ape2"
    if selection is None:
        selection = "ape2" if ape2_model and scenario is not None else "actor"
    if selection not in SELECTIONS:
        raise ValueError(f"selection must be one of {', '.join(SELECTIONS)}; got {selection!r}")
    if selection != "actor":
        if not ape2_model:
            raise ValueError(f"selection {selection!r} needs a model trained with APE2; use 'actor'")
        if scenario is None:
            raise ValueError(f"selection {selection!r} needs the scenario (its reward predictor)")
    overrides = {"curriculum_level": LAST_CURRICULUM_LEVEL, **(env_overrides or {})}
    probe = FireTeamEnv(scenario or 1, num_drones=num_drones, **overrides)
    policy = model.policy
    if hasattr(policy, "selection"):
        policy.selection = "actor"
        if selection != "actor":
            policy.candidate_scorer = candidate_predictor(probe.reward_predictor)
            policy.geometry = probe.reward_predictor
            policy.selection = "ape2"
            policy.ape2_settings = model.ape2
            if selection == "ape2-paper":
                policy.ape2_settings = replace(model.ape2, heuristics=False, search=False)
            policy.family_counts[:] = 0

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
    return TeamPolicy(model, selection, probe.observation_spec)


class TeamPolicy:
    """A trained model's deterministic team policy (:func:`team_policy`): observations
    (N, D) → actions (N, 3), with how it selects (``selection``) and the observation spec of
    the env it was built for (``observation_spec``)."""

    def __init__(self, model: Any, selection: str, observation_spec: Any) -> None:
        self.model = model
        self.selection = selection
        self.observation_spec = observation_spec

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        actions, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return np.asarray(actions, dtype=np.float32).reshape(len(obs), 3)

    def family_counts(self) -> np.ndarray | None:
        """Executed drone actions so far per APE2 candidate family (``FAMILIES``); None when
        the actor acts alone."""
        if self.selection == "actor":
            return None
        return self.model.policy.family_counts.copy()
