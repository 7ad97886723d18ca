"""Where a run's random warm-up ends: the episode in which ``learning_starts`` rows are reached.

TD3 takes no gradient step before ``learning_starts`` transitions (drone rows) of uniform
random actions.  On a scenario whose random flights crash early that can take most of a short
schedule, or all of it (the run then learns nothing).  :func:`warmup_end` flies the warm-up as
training does — the config's scenario, drones, curriculum and episode length, uniform random
actions in [-1, 1] — without a network.  Its draws are not a run's own, so a run's warm-up ends
a few episodes earlier or later (its ``metrics.csv``: the first row with ``share_actor``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavfire.models.config import TrainConfig


@dataclass(frozen=True)
class WarmupEnd:
    """Where one config's warm-up ends."""

    episode: int | None
    """The episode (0-based) in which the ``learning_starts``-th row is collected; None when
    the schedule ends first."""
    rows: int
    """Rows collected by then (all of the schedule's when it never ends)."""
    episodes_flown: int
    """Episodes begun by then."""

    @property
    def rows_per_episode(self) -> float:
        return self.rows / max(self.episodes_flown, 1)


def warmup_end(config: TrainConfig, *, seed: int = 0) -> WarmupEnd:
    """Fly ``config``'s random warm-up (draws seeded with ``seed``) until it ends."""
    from uavfire.models.files import make_vec_env

    env = make_vec_env(config, curriculum=config.level)
    rng = np.random.default_rng(seed)
    try:
        env.reset()
        rows = episodes = 0
        while episodes < config.episodes:
            env.step(rng.uniform(-1.0, 1.0, size=(env.num_envs, env.action_space.shape[0])))
            rows += env.num_envs
            episodes += len(env.pop_episode_summaries())
            if rows >= config.learning_starts:
                return WarmupEnd(episodes, rows, episodes + 1)
        return WarmupEnd(None, rows, episodes)
    finally:
        env.close()


def describe(end: WarmupEnd, config: TrainConfig) -> str:
    """One line: the config's scenario, ``learning_starts`` and where its warm-up ends."""
    where = (
        f"the warm-up ends in episode {end.episode} of {config.episodes}"
        if end.episode is not None
        else f"the warm-up outlasts all {config.episodes} episodes: no gradient step"
    )
    return (
        f"scenario {config.scenario}: learning_starts {config.learning_starts} rows: {where} "
        f"({end.rows_per_episode:.0f} rows per episode)"
    )
