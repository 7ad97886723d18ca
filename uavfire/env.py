"""Environments over the task: the array core, its PettingZoo and Gymnasium faces.

``FireTeamEnv`` — the core: arrays in, arrays out, one row per drone.  The SB3
VecEnv adapter (``uavfire.agents.vec_env``) uses it directly.

``FireParallelEnv`` — PettingZoo ``ParallelEnv``, one agent per drone
(``drone_0 … drone_{N-1}``); made by ``uavfire.parallel_env``.

``TeamEnv`` — Gymnasium, the whole team as one agent (observations and actions
concatenated, reward the team's sum); ids ``uavfire/Scenario1-v0`` … ``-7-v0``.

Spec (all faces)
----------------
Action, per drone: ``Box(-1, 1, (3,))``, a normalised velocity setpoint in the world
frame.  x–y is clipped to the unit disk and scaled to the plug-in's top horizontal
speed (2.5 m/s for the F450), z to its top vertical speed (1 m/s).  The cascaded
controller tracks it every 10 ms physics step; the policy acts every 0.4 s, so a full
command moves 1 m per step and a zero command stops the drone within the next step.  Under
the default geofence (``bounds="geofence"``) the controller also caps the setpoint so that
the drone stops short of every face of the arena.  Out-of-range
actions are clipped; NaN or inf raises ``ValueError``.

Observation, per drone: ``Box(0, 1, (10 + 4·12,))`` = 58 floats for the default 12
fire slots; table in ``uavfire.observation``.

Reward, per drone and control step: the sum of ten weighted terms, each reported in
``infos[agent]["reward_terms"]`` (they add up exactly to the reward)::

    R = 1.5·norm(proximity) + 1.2·norm(exploration) − 1e-6·norm(energy)
        − 0.5·edge + 0.1·movement − 0.1·stationary + 5·discovery
        + 0.2·lateral + 0.2·optimal − 100·collision

=============  ==========================================================  ============
term           raw value (d: horizontal distance, m, from the drone's       weight
               0.5 m box to the nearest lit fire surface)
=============  ==========================================================  ============
proximity      exp(−(d − 1)²/2) − (m − d)/m inside the safety margin m       1.5 (norm)
exploration    value in [0, 1] of the 1 m cell under the drone; reset on      1.2 (norm)
               visit, regrows 0.01 per step (``regeneration``)
energy         ‖aₜ − aₜ₋₁‖² above its moving average (normalised action)     −1e-6 (norm)
edge           1 − (box-to-nearest-face distance)/1 m, clipped to [0, 1]      −0.5
movement       1 if the drone moved more than 0.75 m this step              +0.1
stationary     1 if it moved less than 0.75 m                              −0.1
discovery      fires this drone is the first of the team to see            +5 each
lateral        tangential displacement around the nearest fire / 1 m,      +0.2
               within 3 m of its surface
optimal        1 if ``|d − 1 m|`` ≤ 0.5 m                                  +0.2
collision      1 if the box touched a fire or the arena's bounds           −100
=============  ==========================================================  ============

norm: division by Welford's running std of that term (``normalize_center=True`` also
subtracts the running mean), active after 2,000 drone transitions.  The safety margin is
the curriculum's: 0.5 + max(0, 5 − c)·0.1 m at level c.  Every number is a
``RewardConfig`` field (``uavfire.reward``), where each is defined once with its source;
``disabled_rewards`` switches components off for the ablation.

Start: drones level and at rest at the scenario's spawn points (jitter ≤ 0.5 m),
altitude 3 m; fires per the scenario.

Episode end: ``terminated`` when any drone's box touches a fire or, with
``bounds="solid"``, the arena's floor, walls or ceiling (the geofence keeps drones off
them), or a random crash hits (scenario 5); ``truncated`` after
``max_steps`` (300) steps.  The whole team ends together.

Info, per drone: ``distance_to_fire`` (m), ``crash`` (None, "fire", "boundary",
"random"; the team's cause), ``crashed`` (this drone), ``fires_seen`` and
``tiles_viewed`` (cells within any drone's sensor footprint), ``cells_visited`` (cells
flown over; team totals), ``reward_terms``, ``curriculum_level``, ``step``.

Arguments: ``scenario`` (1…7; 7 is the wind-driven front of ``uavfire.front``), ``num_drones``
(1…16), ``seed``, ``render_mode`` (``"rgb_array"`` or None), and overrides: any field of
``uavfire.scenarios.Scenario``, ``uavfire.task.TaskConfig`` or ``uavfire.reward.RewardConfig``
(e.g. ``max_steps``, ``spread_probability``, ``crash_probability``, ``disabled_rewards``).
Unknown names raise ``TypeError``.

Under ``spread="front"`` (scenario 7) every 1 m cell of the floor is a pool fire slot (200):
a burning cell is a lit fire, so the crash, the sensing, the observation and the reward see the
front's burning cells as fires; ``snapshot()["burnt_centers"]`` holds the burnt-out ones.

Version history: v0 — first release.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv

from uavfire import observation as obs_layout
from uavfire.dynamics import load_dynamics
from uavfire.front import FireFront
from uavfire.reward import ROLES_NEED_ROLE_INPUT, RewardConfig, reward_fields
from uavfire.scenarios import ARENA_SIZE, SCENARIOS, Scenario, get_scenario, scenario_fields
from uavfire.scene import ArenaPhysics, SceneSpec
from uavfire.task import FireMonitoringTask, TaskConfig, action_array, front_grid_shape, task_fields

RENDER_MODES = ("rgb_array",)


def split_overrides(overrides: dict[str, Any]) -> tuple[dict, dict, dict]:
    """Route flat overrides to (scenario, task, reward) fields; unknown names raise."""
    scenario, task, reward = {}, {}, {}
    owners = (
        (scenario_fields(), scenario),
        (task_fields(), task),
        (reward_fields(), reward),
    )
    unknown = []
    for name, value in overrides.items():
        for fields, target in owners:
            if name in fields:
                target[name] = value
                break
        else:
            unknown.append(name)
    if unknown:
        allowed = sorted(scenario_fields() + task_fields() + reward_fields())
        raise TypeError(f"unknown override(s) {sorted(unknown, key=str)}; allowed: {allowed}")
    return scenario, task, reward


def build_configs(scenario: int, overrides: dict[str, Any]) -> tuple[Scenario, TaskConfig, RewardConfig]:
    """The scenario, task and reward settings of ``scenario`` under flat ``overrides``, each
    value checked where its field is declared; nothing is simulated.  Unknown names raise
    ``TypeError``, bad values ``ValueError``."""
    scenario_overrides, task_overrides, reward_overrides = split_overrides(overrides)
    layout = get_scenario(scenario).with_overrides(**scenario_overrides)
    config = TaskConfig(**task_overrides)
    reward = RewardConfig(**reward_overrides)
    if reward.team_roles and not config.observe_role:
        raise ValueError(ROLES_NEED_ROLE_INPUT)
    if layout.spread == "front":
        cells = int(np.prod(front_grid_shape(ARENA_SIZE)))
        if "fire_pool_size" in task_overrides and config.fire_pool_size != cells:
            raise ValueError(
                f"spread='front' keeps one fire slot per 1 m cell: fire_pool_size is {cells}, "
                f"got {config.fire_pool_size}"
            )
        config = dataclasses.replace(config, fire_pool_size=cells)
    if layout.windy and "wind" in config.dynamics_params:
        raise ValueError(
            "the scenario sets the wind (wind_speed, wind_direction_deg) for the fire and the drones "
            "alike; leave dynamics_params 'wind' out (or set wind_speed=0)"
        )
    fires = layout.fires_at_reset()
    if fires is not None and fires > config.fire_pool_size:
        pool = config.fire_pool_size
        raise ValueError(f"the layout lights {fires} fires at reset, more than fire_pool_size {pool}")
    return layout, config, reward


class FireTeamEnv:
    """The array core: one row per drone."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 2.5}

    def __init__(
        self,
        scenario: int,
        *,
        num_drones: int = 2,
        seed: int | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        base = get_scenario(scenario)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
        if isinstance(num_drones, bool) or not isinstance(num_drones, (int, np.integer)):
            raise ValueError(f"num_drones must be an int in 1..16, got {num_drones!r}")
        self.scenario, self.config, self.reward_config = build_configs(base.number, overrides)
        self.num_drones = int(num_drones)
        self.render_mode = render_mode
        self.overrides = dict(overrides)
        cells = ()
        if self.scenario.spread == "front":
            cells = tuple(map(tuple, FireFront(front_grid_shape(ARENA_SIZE)).centres.tolist()))
        spec = SceneSpec(
            num_drones=self.num_drones,
            fire_pool_size=self.config.fire_pool_size,
            fire_radius=self.scenario.fire_radius,
            fire_height=self.scenario.fire_height,
            fire_cells=cells,
        )
        dynamics = load_dynamics(self.config.dynamics, self.config.dynamics_params, self.config.drone_xml)
        self.physics = ArenaPhysics(spec, dynamics)
        self.task = FireMonitoringTask(self.scenario, self.config, self.reward_config, self.physics)
        self.observation_size = self.task.spec.size
        self._rng = np.random.default_rng(seed)
        self._renderer = None
        self._needs_reset = True

    # ----------------------------------------------------------------- api
    def reset(self, seed: int | None = None) -> tuple[np.ndarray, list[dict]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.task.initialize_episode(self.physics, self._rng)
        self._needs_reset = False
        if self._renderer is not None:
            self._renderer.reset()
        positions = self.physics.drone_positions()
        surface = self.task.surface_distances(positions)
        obs = self.task.get_observation(self.physics, surface)
        distance, _ = self.task.fire_distances(positions, surface)
        return obs, self._infos(distance, {})

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, bool, list[dict]]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        setpoints = self.task.before_step(actions, self.physics)
        touched_fire, touched_boundary = self.physics.advance(
            setpoints, self.task.n_substeps, self.task.fence
        )
        outcome = self.task.after_step(self.physics, touched_fire, touched_boundary, self._rng)
        obs = self.task.get_observation(self.physics, outcome.surface_distances)
        terminated = outcome.crash is not None
        truncated = not terminated and self.task.step_count >= self.config.max_steps
        self._needs_reset = terminated or truncated
        if self._renderer is not None:
            self._renderer.record()
        infos = self._infos(outcome.distance_to_fire, outcome.terms)
        return obs, outcome.rewards.copy(), terminated, truncated, infos

    def _infos(self, distance: np.ndarray, terms: dict[str, np.ndarray]) -> list[dict]:
        task = self.task
        distances, crashed = distance.tolist(), task.crashed.tolist()
        fires_seen, tiles_viewed, cells_visited = task.fires_seen, task.tiles_viewed, task.cells_visited
        rows = {name: value.tolist() for name, value in terms.items()}  # Python floats, per drone
        return [
            {
                "distance_to_fire": distances[i],
                "crash": task.crash,
                "crashed": crashed[i],
                "fires_seen": fires_seen,
                "tiles_viewed": tiles_viewed,
                "cells_visited": cells_visited,
                "reward_terms": {name: values[i] for name, values in rows.items()},
                "curriculum_level": task.level,
                "step": task.step_count,
            }
            for i in range(self.num_drones)
        ]

    def snapshot(self) -> dict[str, Any]:
        """The state a figure or a test needs, as plain arrays."""
        fires = self.task.fires
        lit = fires.lit_centres().copy()
        return {
            "drone_positions": self.physics.drone_positions().copy(),
            "fire_centers": lit,
            "burnt_centers": self.task.burnt_centres().copy(),
            "fire_radii": np.full(len(lit), fires.radius),
            "fires_known": self.task.known[fires.lit].copy(),
            "step": self.task.step_count,
            "curriculum_level": self.task.level,
            "safety_margin": self.task.safety_margin,
        }

    def known_fire_distances(self) -> np.ndarray:
        """(N,) each drone's horizontal box-to-surface distance (m) to the nearest fire the team
        knows (``inf`` while it knows none): what ``uavfire eval``'s team metrics read."""
        task = self.task
        surface = task.surface_distances(self.physics.drone_positions())
        return np.where(task.known & task.fires.lit, surface, np.inf).min(axis=1)

    def front_metrics(self) -> dict[str, Any]:
        """The episode's front-watching figures (``uavfire.front.FrontWatch``); {} without a front."""
        return {} if self.task.front is None else self.task.watch.metrics()

    def set_curriculum_level(self, level: int) -> None:
        self.task.set_curriculum_level(level)

    @property
    def reward_predictor(self):
        """APE2's immediate-reward predictor: ``(obs (B, D), actions (B, 3)) → (B,)``."""
        return self.task.predictor

    @property
    def observation_spec(self) -> obs_layout.ObservationSpec:
        """What this env's observations mean (``uavfire.observation``); saved in model files."""
        return self.task.spec

    def state_dict(self) -> dict:
        """What a checkpoint must keep: the reward normaliser and the curriculum level."""
        return {"reward": self.task.reward.state_dict(), "curriculum_level": self.task.level}

    def load_state_dict(self, state: dict) -> None:
        self.task.reward.load_state_dict(state["reward"])
        self.set_curriculum_level(state["curriculum_level"])

    def overlay(self):
        """What a frame shows beyond the scene (``uavfire.rendering.Overlay``): scenario,
        step, the team's fires seen and tiles viewed, the crash cause; the lit fires."""
        from uavfire.rendering import Overlay

        task = self.task
        lit = int(task.fires.lit.sum())
        tiles_total = int(np.prod(task.reward.grid.shape))
        lines = [
            f"Scenario {self.scenario.number}: {self.scenario.name}",
            f"step {task.step_count}/{self.config.max_steps}",
            f"fires seen {task.fires_seen}/{lit}   tiles viewed {task.tiles_viewed}/{tiles_total}",
        ]
        if task.front is not None:
            speed = float(np.hypot(*task.wind))
            toward = float(np.degrees(np.arctan2(task.wind[1], task.wind[0]))) % 360.0
            burnt = len(task.burnt_centres())
            lines.append(f"wind {speed:.1f} m/s toward {toward:.0f} deg   burning {lit}  burnt {burnt} cells")
        if task.crash is not None:
            lines.append(f"crash: {task.crash}")
        # Scorched ground under the burning cells and the burnt-out ones.
        scorched = np.concatenate([task.fires.lit_centres(), task.burnt_centres()])
        return Overlay(tuple(lines), scorched, float(task.fires.radius))

    def render(self, camera: str = "overview", width: int = 640, height: int = 480) -> np.ndarray:
        from uavfire.rendering import SceneRenderer

        if self._renderer is None or self._renderer.size != (width, height):
            if self._renderer is not None:
                self._renderer.close()
            self._renderer = SceneRenderer(self.physics, width=width, height=height)
        return self._renderer.render(camera, self.overlay())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class FireParallelEnv(ParallelEnv):
    """PettingZoo face: one agent per drone.  See the module docstring for the spec."""

    metadata = {"name": "uavfire_v0", "render_modes": list(RENDER_MODES), "is_parallelizable": True}

    def __init__(
        self,
        scenario: int,
        *,
        num_drones: int = 2,
        seed: int | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self.core = FireTeamEnv(
            scenario, num_drones=num_drones, seed=seed, render_mode=render_mode, **overrides
        )
        self.render_mode = render_mode
        self.possible_agents = [f"drone_{i}" for i in range(self.core.num_drones)]
        self.agents: list[str] = []
        self._observation_space = gym.spaces.Box(0.0, 1.0, (self.core.observation_size,), np.float32)
        self._action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)

    @functools.cache  # noqa: B019 - spaces must be the same object per agent
    def observation_space(self, agent: str) -> gym.spaces.Box:
        return self._observation_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> gym.spaces.Box:
        return self._action_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.core.reset(seed)
        self.agents = list(self.possible_agents)
        return self._per_agent(obs), self._per_agent(infos)

    def step(self, actions: dict[str, np.ndarray]):
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict of agent name to action, got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self.possible_agents]
        if unknown:
            raise ValueError(f"actions for unknown agent(s) {unknown}; the agents are {self.possible_agents}")
        if not self.agents:
            raise RuntimeError("no live agents: call reset() before step(), and again after an episode ends")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions missing for agents {missing}")
        batch = np.stack(
            [action_array(actions[a], (3,), f"the action of agent {a!r}") for a in self.possible_agents]
        )
        obs, rewards, terminated, truncated, infos = self.core.step(batch)
        out = (
            self._per_agent(obs),
            {a: float(rewards[i]) for i, a in enumerate(self.possible_agents)},
            {a: terminated for a in self.possible_agents},
            {a: truncated for a in self.possible_agents},
            self._per_agent(infos),
        )
        if terminated or truncated:
            self.agents = []
        return out

    def _per_agent(self, rows) -> dict[str, Any]:
        return {a: rows[i] for i, a in enumerate(self.possible_agents)}

    def snapshot(self) -> dict[str, Any]:
        return self.core.snapshot()

    def set_curriculum_level(self, level: int) -> None:
        self.core.set_curriculum_level(level)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.core.render()

    def close(self) -> None:
        self.core.close()


class TeamEnv(gym.Env):
    """Gymnasium face: the team as one agent.  See the module docstring for the spec."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 2.5}

    def __init__(
        self, scenario: int, *, num_drones: int = 2, render_mode: str | None = None, **overrides: Any
    ) -> None:
        self.core = FireTeamEnv(scenario, num_drones=num_drones, render_mode=render_mode, **overrides)
        self.render_mode = render_mode
        n = self.core.num_drones
        self.observation_space = gym.spaces.Box(0.0, 1.0, (n * self.core.observation_size,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n * 3,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None and not hasattr(self, "_seeded"):
            seed = int(self.np_random.integers(2**31))
        self._seeded = True
        obs, infos = self.core.reset(seed)
        return obs.reshape(-1), self._team_info(infos)

    def step(self, action: np.ndarray):
        shape = (self.core.num_drones * 3,)
        team = action_array(action, shape, f"TeamEnv's action (3 per drone, {self.core.num_drones} drones)")
        obs, rewards, terminated, truncated, infos = self.core.step(team.reshape(self.core.num_drones, 3))
        return obs.reshape(-1), float(rewards.sum()), terminated, truncated, self._team_info(infos)

    @staticmethod
    def _team_info(infos: list[dict]) -> dict[str, Any]:
        terms: dict[str, float] = {}
        for info in infos:
            for name, value in info["reward_terms"].items():
                terms[name] = terms.get(name, 0.0) + value
        first = infos[0]
        return {
            "crash": first["crash"],
            "fires_seen": first["fires_seen"],
            "tiles_viewed": first["tiles_viewed"],
            "distance_to_fire": min(info["distance_to_fire"] for info in infos),
            "reward_terms": terms,
            "drones": infos,
        }

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.core.render()

    def close(self) -> None:
        self.core.close()


def parallel_env(
    scenario: int,
    *,
    num_drones: int = 2,
    seed: int | None = None,
    render_mode: str | None = None,
    **overrides: Any,
) -> FireParallelEnv:
    """The PettingZoo ``ParallelEnv`` of a scenario (1…7).  See ``uavfire.env``."""
    return FireParallelEnv(scenario, num_drones=num_drones, seed=seed, render_mode=render_mode, **overrides)


def register_gymnasium_ids() -> None:
    for number in sorted(SCENARIOS):
        env_id = f"uavfire/Scenario{number}-v0"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="uavfire.env:TeamEnv", kwargs={"scenario": number})
