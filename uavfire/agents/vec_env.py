"""SB3 ``VecEnv`` over K ``FireTeamEnv`` simulators: every drone of every sim is one row.

``num_envs = K · N``; row ``k·N + i`` is drone ``i`` of sim ``k``.  One shared policy acts
for all rows (parameter sharing).  All drones of one sim end together: when a sim's
episode ends, each of its rows gets ``done``, ``terminal_observation`` (the last
observation, for bootstrapping) and ``TimeLimit.truncated`` (True when the step limit,
not a crash, ended it — SB3 then bootstraps from the terminal observation), and the sim
is reset at once.

Episode starts are seeded: the episode that is the ``j``-th to start gets the seed
``SeedSequence(seed, spawn_key=(j,))``, so a resumed run draws the same episodes as an
uninterrupted one.  The curriculum level of a starting episode is
``curriculum(episodes_completed)``, so it follows the trainer's episode counter.

Finished episodes are summarised (:class:`EpisodeSummary`) and queued; the trainer
drains them with :meth:`FireTeamVecEnv.pop_episode_summaries`.

:class:`SpacesVecEnv` has the rows' spaces and nothing else: what SB3 needs to build a
model's networks (a model that only acts, loaded from its file), without a simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from uavfire.env import FireTeamEnv
from uavfire.task import episode_success


def row_spaces(size: int) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """The observation space of a drone row, ``Box(0, 1, (size,))``, and its action space,
    ``Box(-1, 1, (3,))``, both float32."""
    low = np.zeros(size, dtype=np.float32)
    observation_space = gym.spaces.Box(low, np.ones(size, dtype=np.float32), dtype=np.float32)
    return observation_space, gym.spaces.Box(-1.0, 1.0, (3,), np.float32)


@dataclass
class EpisodeSummary:
    """One finished episode of one sim (the team's view)."""

    sim: int
    """Index of the sim (0…K−1)."""
    length: int
    """Control steps taken."""
    reward: float
    """Team reward: sum over drones and steps."""
    reward_terms: dict[str, float]
    """Each weighted reward term summed over drones and steps."""
    terminated: bool
    truncated: bool
    crash: str | None
    """The team's crash cause (None, "fire", "boundary", "random")."""
    fires_seen: int
    tiles_viewed: int
    curriculum_level: int
    distance_mean: float
    """Mean over drones and steps of the distance to the nearest fire surface (m)."""
    distance_std: float
    """Within-episode standard deviation of that distance (m)."""
    positions: np.ndarray = field(repr=False)
    """(length + 1, N, 3) drone positions in metres, spawn included."""
    fire_centers: np.ndarray = field(repr=False)
    """(F, 2) lit fire centres (m) at the episode's end."""
    fire_radius: float = 0.0
    """Fire radius (m)."""

    @property
    def success(self) -> bool:
        """Paper: the step limit is reached without a crash and the team saw a fire."""
        return episode_success(self.truncated, self.crash, self.fires_seen)


class _EpisodeRecord:
    """Running totals of one sim's current episode."""

    def __init__(self, positions: np.ndarray) -> None:
        self.reward = 0.0
        self.terms: dict[str, float] = {}
        self.distances: list[np.ndarray] = []
        self.positions = [positions.copy()]

    def add(self, rewards: np.ndarray, infos: list[dict], positions: np.ndarray) -> None:
        self.reward += float(np.sum(rewards))
        for info in infos:
            for name, value in info["reward_terms"].items():
                self.terms[name] = self.terms.get(name, 0.0) + value
        self.distances.append(np.array([info["distance_to_fire"] for info in infos]))
        self.positions.append(positions.copy())


class FireTeamVecEnv(VecEnv):
    """K simulators of one scenario as one SB3 ``VecEnv`` with K·N rows.

    :param scenario: scenario number (1…6).
    :param num_sims: K, the number of simulators stepped in lockstep.
    :param num_drones: N, drones per simulator.
    :param seed: base seed of the per-episode seeds (None: fresh entropy).
    :param curriculum: episodes completed → curriculum level (1…5) of the next episode;
        None leaves the level as the env was configured.
    :param overrides: env overrides (``uavfire.env``), e.g. ``max_steps``.
    """

    def __init__(
        self,
        scenario: int,
        *,
        num_sims: int = 1,
        num_drones: int = 2,
        seed: int | None = None,
        curriculum: Callable[[int], int] | None = None,
        **overrides: Any,
    ) -> None:
        if isinstance(num_sims, bool) or not isinstance(num_sims, (int, np.integer)) or num_sims < 1:
            raise ValueError(f"num_sims must be an int >= 1, got {num_sims!r}")
        self.sims = [FireTeamEnv(scenario, num_drones=num_drones, **overrides) for _ in range(num_sims)]
        self.num_sims = int(num_sims)
        self.num_drones = self.sims[0].num_drones
        size = self.sims[0].observation_size
        super().__init__(self.num_sims * self.num_drones, *row_spaces(size))
        self.base_seed = seed if seed is not None else int(np.random.SeedSequence().entropy % 2**63)
        self.curriculum = curriculum
        self.episodes_started = 0
        self.episodes_completed = 0
        self._finished: list[EpisodeSummary] = []
        self._records: list[_EpisodeRecord | None] = [None] * self.num_sims
        self._actions: np.ndarray | None = None
        self._obs = np.zeros((self.num_envs, size), dtype=np.float32)

    # ------------------------------------------------------------ helpers
    def _rows(self, sim: int) -> slice:
        return slice(sim * self.num_drones, (sim + 1) * self.num_drones)

    def _episode_seed(self, index: int) -> int:
        sequence = np.random.SeedSequence(self.base_seed, spawn_key=(index,))
        return int(sequence.generate_state(1, dtype=np.uint32)[0])

    def _reset_sim(self, sim: int) -> np.ndarray:
        env = self.sims[sim]
        if self.curriculum is not None:
            env.set_curriculum_level(int(self.curriculum(self.episodes_completed)))
        obs, _ = env.reset(seed=self._episode_seed(self.episodes_started))
        self.episodes_started += 1
        self._records[sim] = _EpisodeRecord(env.physics.drone_positions())
        return obs

    # ------------------------------------------------------------ VecEnv api
    def reset(self) -> VecEnvObs:
        for sim in range(self.num_sims):
            self._obs[self._rows(sim)] = self._reset_sim(sim)
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 3)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async() must come before step_wait()")
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for sim, env in enumerate(self.sims):
            rows = self._rows(sim)
            obs, reward, terminated, truncated, sim_infos = env.step(self._actions[rows])
            rewards[rows] = reward
            record = self._records[sim]
            assert record is not None
            record.add(reward, sim_infos, env.physics.drone_positions())
            for offset, info in enumerate(sim_infos):
                infos[rows.start + offset] = dict(info)
            if terminated or truncated:
                dones[rows] = True
                self._finish(sim, record, sim_infos, terminated, truncated)
                for offset in range(self.num_drones):
                    row = infos[rows.start + offset]
                    row["terminal_observation"] = obs[offset].copy()
                    row["TimeLimit.truncated"] = bool(truncated and not terminated)
                    row["episode"] = {"r": record.reward / self.num_drones, "l": len(record.distances)}
                obs = self._reset_sim(sim)
            self._obs[rows] = obs
        self._actions = None
        return self._obs.copy(), rewards, dones, infos

    def _finish(
        self, sim: int, record: _EpisodeRecord, infos: list[dict], terminated: bool, truncated: bool
    ) -> None:
        distances = np.concatenate(record.distances)
        finite = distances[np.isfinite(distances)]
        snapshot = self.sims[sim].snapshot()
        self._finished.append(
            EpisodeSummary(
                sim=sim,
                length=len(record.distances),
                reward=record.reward,
                reward_terms=dict(record.terms),
                terminated=terminated,
                truncated=truncated,
                crash=infos[0]["crash"],
                fires_seen=int(infos[0]["fires_seen"]),
                tiles_viewed=int(infos[0]["tiles_viewed"]),
                curriculum_level=int(infos[0]["curriculum_level"]),
                distance_mean=float(finite.mean()) if len(finite) else float("nan"),
                distance_std=float(finite.std()) if len(finite) else float("nan"),
                positions=np.stack(record.positions),
                fire_centers=np.asarray(snapshot["fire_centers"], dtype=np.float64).copy(),
                fire_radius=float(self.sims[sim].task.fires.radius),
            )
        )
        self.episodes_completed += 1

    def pop_episode_summaries(self) -> list[EpisodeSummary]:
        """The episodes finished since the last call, in the order they ended."""
        finished, self._finished = self._finished, []
        return finished

    # ------------------------------------------------------------ APE2 support
    def predict_immediate_reward(self, observations: np.ndarray, candidates: np.ndarray) -> np.ndarray:
        """Each row's sim predictor on its candidates: obs (K·N, D), candidates (K·N, C, 3) → (K·N, C)."""
        scores = np.empty(candidates.shape[:2])
        count = candidates.shape[1]
        for sim, env in enumerate(self.sims):
            rows = self._rows(sim)
            obs = np.repeat(observations[rows], count, axis=0)
            scores[rows] = env.reward_predictor(obs, candidates[rows].reshape(-1, 3)).reshape(-1, count)
        return scores

    @property
    def reward_predictor(self):
        """A representative predictor (sim 0): its fire radius, arena and safety margin."""
        return self.sims[0].reward_predictor

    @property
    def observation_spec(self):
        """The observation spec (``uavfire.observation.ObservationSpec``) every sim shares."""
        return self.sims[0].observation_spec

    # ------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Counters and per-sim env state (reward normaliser, curriculum level) for checkpoints."""
        return {
            "base_seed": self.base_seed,
            "episodes_started": self.episodes_started,
            "episodes_completed": self.episodes_completed,
            "sims": [env.state_dict() for env in self.sims],
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`; sims restart their episodes at the next ``reset()``.

        Episodes that were under way at the checkpoint are drawn again: the episode
        counter rewinds to the completed count, so the resumed run repeats their seeds."""
        if len(state["sims"]) != self.num_sims:
            raise ValueError(f"checkpoint has {len(state['sims'])} sims, this env {self.num_sims}")
        self.base_seed = int(state["base_seed"])
        self.episodes_completed = int(state["episodes_completed"])
        self.episodes_started = self.episodes_completed
        for env, sim_state in zip(self.sims, state["sims"]):
            env.load_state_dict(sim_state)
        self._finished = []

    # ------------------------------------------------------------ boilerplate
    def close(self) -> None:
        for env in self.sims:
            env.close()

    def _sim_indices(self, indices: VecEnvIndices) -> list[int]:
        rows = self._get_indices(indices)
        return sorted({row // self.num_drones for row in rows})

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        rows = self._get_indices(indices)
        return [getattr(self.sims[row // self.num_drones], attr_name) for row in rows]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for sim in self._sim_indices(indices):
            setattr(self.sims[sim], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        rows = self._get_indices(indices)
        return [
            getattr(self.sims[row // self.num_drones], method_name)(*method_args, **method_kwargs)
            for row in rows
        ]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        """Reseed the per-episode seed sequence (takes effect at the next episode start)."""
        if seed is not None:
            self.base_seed = int(seed)
        return [None] * self.num_envs


class SpacesVecEnv(VecEnv):
    """The spaces of a one-simulator :class:`FireTeamVecEnv` (``num_drones`` rows of
    ``observation_size`` observations) and nothing else: SB3 builds a model's networks on it
    without a simulator.  It cannot be reset or stepped."""

    def __init__(self, observation_size: int, num_drones: int) -> None:
        self.num_drones = int(num_drones)
        super().__init__(self.num_drones, *row_spaces(observation_size))

    def _no_simulator(self, *args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("a SpacesVecEnv has no simulator: it only gives a model its spaces")

    reset = step_async = step_wait = set_attr = env_method = _no_simulator

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name != "render_mode":  # what VecEnv asks as it starts: nothing renders here
            self._no_simulator()
        return [None] * len(self._get_indices(indices))

    def close(self) -> None:
        pass

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        return [None] * self.num_envs
