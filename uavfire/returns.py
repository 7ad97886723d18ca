"""Returns of fixed policies under the shaped reward: does surviving pay more than crashing?

A learner maximises the return it can reach; if a short dash over fresh cells into a fire
pays more than a long patrol, a team learns to crash.  This module measures both, with
the reward normalisers in the state a training run gives them (primed by the same random
warm-up the trainer starts with), so a test can show that the best heuristic baseline's
300-step return clearly beats the best dash-and-crash in every scenario and curriculum
level.

``dash_policies(env)`` are the crash-seekers: each drone first sweeps ``sweep`` steps
along y at full speed over fresh cells, then flies at full speed straight at the nearest
lit fire (it need not know it) or, with ``target="face"``, at the nearest arena face.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from uavfire.baselines import make_baseline
from uavfire.env import FireTeamEnv
from uavfire.observation import CURRICULUM_LEVELS

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Rollout:
    """One episode of a fixed policy."""

    length: int
    crash: str | None
    team_return: float
    """Sum of every drone's reward over the episode."""
    discounted: float
    """Per-drone discounted return (γ as given), summed over the team: what a critic with
    that discount values the start state at."""


def prime_normaliser(env: FireTeamEnv, transitions: int, seed: int = 0) -> None:
    """Feed the reward normaliser ``transitions`` drone transitions of uniformly random
    flight, as the trainer's warm-up does (episodes restart as they end)."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    episode = 0
    for _ in range(int(np.ceil(transitions / env.num_drones))):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1.0, 1.0, (env.num_drones, 3)))
        if terminated or truncated:
            episode += 1
            env.reset(seed=seed + episode)


def rollout(env: FireTeamEnv, policy: Policy, seed: int, gamma: float) -> Rollout:
    """One episode of ``policy`` from ``env.reset(seed)``."""
    obs, _ = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    total, discounted, weight = 0.0, 0.0, 1.0
    for step in range(env.config.max_steps):
        obs, rewards, terminated, truncated, infos = env.step(policy(obs))
        total += float(rewards.sum())
        discounted += weight * float(rewards.sum())
        weight *= gamma
        if terminated or truncated:
            return Rollout(step + 1, infos[0]["crash"], total, discounted)
    raise AssertionError("unreachable: the env truncates at max_steps")


class DashPolicy:
    """Sweep along y for ``sweep`` steps, then full speed at the nearest fire or face."""

    def __init__(self, env: FireTeamEnv, sweep: int, target: str = "fire") -> None:
        if target not in ("fire", "face"):
            raise ValueError(f"target must be 'fire' or 'face', got {target!r}")
        self.env, self.sweep, self.target = env, sweep, target
        self.reset()

    def reset(self) -> None:
        self.steps = 0

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        env = self.env
        positions = env.physics.drone_positions()
        actions = np.zeros((env.num_drones, 3))
        if self.steps < self.sweep:
            # Away from the nearer y face: the long way over fresh cells.
            actions[:, 1] = np.where(positions[:, 1] < env.physics.arena_size[1] / 2, 1.0, -1.0)
        elif self.target == "fire":
            _, nearest = env.task.fire_distances(positions)
            gap = nearest - positions[:, :2]
            actions[:, :2] = gap / np.maximum(np.linalg.norm(gap, axis=1, keepdims=True), 1e-9)
        else:
            size = env.physics.arena_size
            to_faces = np.concatenate([positions, size - positions], axis=1)
            face = np.argmin(to_faces, axis=1)
            actions[np.arange(env.num_drones), face % 3] = np.where(face < 3, -1.0, 1.0)
        self.steps += 1
        return actions


def dash_policies(env: FireTeamEnv, sweeps: tuple[int, ...] = (0, 3, 6, 12)) -> dict[str, Policy]:
    """Named crash-seeking policies: at the nearest fire and at the nearest face, after
    each sweep length."""
    return {
        f"dash-{target}-after-{sweep}": DashPolicy(env, sweep, target)
        for target in ("fire", "face")
        for sweep in sweeps
    }


def survival_margin(
    scenario: int,
    levels: tuple[int, ...] = CURRICULUM_LEVELS,
    *,
    seed: int = 0,
    gamma: float = 0.98,
    warmup: int = 3000,
    baselines: tuple[str, ...] = ("orbit", "lawnmower"),
    sweeps: tuple[int, ...] = (0, 3, 6, 12),
    **overrides,
) -> dict[int, dict[str, dict[str, Rollout]]]:
    """Per curriculum level: rollouts of the heuristic baselines (``"survive"``) and of the
    dash policies that crashed (``"crash"``), in one env whose normaliser was primed with
    ``warmup`` random transitions (the rollouts update it further, as training would).
    Scenario 5's random crash is switched off: it is luck, not a choice."""
    env = FireTeamEnv(scenario, seed=seed, crash_probability=0.0, **overrides)
    prime_normaliser(env, warmup, seed)
    results = {}
    for level in levels:
        env.set_curriculum_level(level)
        survive = {name: rollout(env, make_baseline(name, env, seed), seed, gamma) for name in baselines}
        dashes = {
            name: rollout(env, policy, seed, gamma) for name, policy in dash_policies(env, sweeps).items()
        }
        crash = {name: result for name, result in dashes.items() if result.crash is not None}
        results[level] = {"survive": survive, "crash": crash}
    env.close()
    return results
