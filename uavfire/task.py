"""Episode logic of the wildfire-monitoring task, in dm_control's shape:
``initialize_episode``, ``before_step``, ``after_step`` (which returns the step's
:class:`StepOutcome`: rewards, their terms, crash cause, distances) and
``get_observation``.  The task owns no physics constants: the
airframe and its controller are the dynamics plug-in's, the layouts the scenario's,
the reward terms ``reward.py``'s.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

import numpy as np

from uavfire import observation as obs_layout
from uavfire.fire import FireField
from uavfire.front import FireFront, FrontWatch, spread_rules
from uavfire.reward import ImmediateRewardPredictor, RewardConfig, RewardModel, StepInputs, row_norms
from uavfire.scenarios import MAX_FIRES, Scenario
from uavfire.scene import ArenaPhysics
from uavfire.validation import LENGTH, Choice, Flag, Integer, Number, check_fields, shown


def action_array(value, shape: tuple[int, ...], who: str) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` (any array of as many numbers is reshaped,
    as numpy would); else a ``ValueError`` naming ``who`` (the agent or the env) and the
    shape it needs, instead of numpy's reshape message."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"{who} must be numbers of shape {shape} (vx, vy, vz in [-1, 1]), got {shown(value)}"
        ) from None
    if array.size != int(np.prod(shape)):
        raise ValueError(f"{who} must have shape {shape} (vx, vy, vz in [-1, 1]), got shape {array.shape}")
    return array.reshape(shape)


CURRICULUM_LEVELS = obs_layout.CURRICULUM_LEVELS
BOUNDS = ("geofence", "solid")
MAX_EPISODE_STEPS = 10_000_000


@dataclass(frozen=True)
class TaskConfig:
    """Episode-level settings (every field is an env override)."""

    max_steps: int = 300
    """Paper: 300-step episodes; reaching it truncates."""
    control_period: float = 0.4
    """Seconds per policy step (40 physics steps of 10 ms).  With the F450 plug-in's 2.5 m/s
    a full command moves 1.0 m per step and a zero command stops the drone within the next
    step, as the paper's drones do (``tests/test_physics.py``; why: ``docs/physics.md``, "The
    control timescale")."""
    bounds: str = "geofence"
    """The arena's faces: ``"geofence"`` — the flight controller limits each drone's
    velocity setpoint so that it stops short of every face, floor and ceiling included (as an
    autopilot's fence does; the edge penalty still shapes the policy and only a fire or a
    random crash ends an episode); ``"solid"`` — touching a face ends the episode with crash
    ``"boundary"``."""
    view_radius: float = 1.5
    """Sensor footprint (m): a cell counts as viewed when its centre lies within this
    horizontal distance of a drone (a downward camera with a ~53° field of view at the 3 m
    patrol altitude)."""
    fence_clearance: float = 0.3
    """Geofence: metres the fence keeps between a drone's level box and every face.  A box
    tilted 35° reaches 0.1 m further out, and the approach overshoots by a few centimetres."""
    max_visible_fires: int = 12
    """Paper: up to 12 fires in the observation."""
    observe_velocity: bool = False
    """Append own velocity (3 entries) to the observation.  Off: the paper's 58 entries."""
    observe_coverage: bool = False
    """Append the coverage input (8 entries per ring): the mean exploration value of the cells
    in each 45° sector around the drone within 5 m (``uavfire.observation``), so that a policy
    with no memory can steer for cells not yet flown over.  Off: the paper's observation."""
    coverage_rings: int = 1
    """Rings of the coverage input: 1 (within 5 m) or 2 (and from 5 to 15 m, where the fresh
    cells on the far side of a fire show)."""
    observe_role: bool = False
    """Append the drone's role (1 entry, last): its index in the team / (N − 1), so that drones
    sharing one policy can take different parts.  Off: the paper's observation."""
    position_noise: float = 0.0
    """Standard deviation (m) of Gaussian noise on each drone's own position in its
    observation (a GNSS-grade estimate is ~0.1–1 m); 0: the true position.  Off by default."""
    velocity_noise: float = 0.0
    """Standard deviation (m/s) of Gaussian noise on the observed own velocity
    (``observe_velocity``); 0: the true velocity.  Off by default."""
    sensor_range: float = 3.0
    """A drone sees a fire whose surface is within this horizontal distance (m)."""
    fire_below_range: float = 1.0
    """The fire-below flag is set within this horizontal distance of a fire surface (m)."""
    fire_pool_size: int = 32
    """Preallocated fire slots: caps the spreading fire, holds the 20-fire wall.  Under
    ``spread="front"`` the pool is the 200 cells of the floor (the env sets it)."""
    spread_drone_clearance: float = 1.0
    """A spreading fire never lights within this distance of a drone's centre (m)."""
    dynamics: str = "f450"
    """Drone plug-in name: one of ``uavfire.dynamics.available()`` — ``"f450"`` (450-class
    quadrotor), ``"cf2"`` (Crazyflie 2 micro quadrotor), ``"kinematic"`` (the paper's drone,
    at its commanded velocity at once)."""
    dynamics_params: dict = dataclasses.field(default_factory=dict)
    """Overrides of the plug-in's parameters, e.g. ``{"max_horizontal_speed": 5.0}`` or the
    quadrotors' fidelity options ``{"wind": [2, 0, 0], "motor_time_constant": 0.03}``."""
    drone_xml: str | None = None
    """Path of a user's own quadrotor MJCF to fly instead of the plug-in's airframe, with the
    plug-in's controller and defaults; checked against the contract in
    ``uavfire/dynamics/__init__.py`` when the env is built (a ValueError says what is wrong)."""
    curriculum_level: int = 1
    """Start level; the trainer raises it every ``episodes_per_level`` episodes."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "max_steps": Integer(1, MAX_EPISODE_STEPS),
                "control_period": Number(0.0, 10.0, low_open=True),
                "bounds": Choice(BOUNDS),
                "view_radius": LENGTH,
                "fence_clearance": Number(0.0, 2.0),
                "max_visible_fires": Integer(1, MAX_FIRES),
                "observe_velocity": Flag(),
                "observe_role": Flag(),
                "observe_coverage": Flag(),
                "coverage_rings": Integer(1, 2),
                "position_noise": Number(0.0, 100.0),  # m
                "velocity_noise": Number(0.0, 100.0),  # m/s
                "sensor_range": LENGTH,
                "fire_below_range": LENGTH,
                "fire_pool_size": Integer(1, MAX_FIRES),
                "spread_drone_clearance": LENGTH,
                "curriculum_level": Integer(min(CURRICULUM_LEVELS), max(CURRICULUM_LEVELS)),
            },
        )
        if not isinstance(self.dynamics, str):
            raise ValueError(f"dynamics must be a plug-in name such as 'f450', got {self.dynamics!r}")
        if not isinstance(self.dynamics_params, dict):
            given = self.dynamics_params
            raise ValueError(f"dynamics_params must be a mapping of parameter names, got {given!r}")
        if self.drone_xml is not None:
            if not isinstance(self.drone_xml, (str, os.PathLike)) or not str(self.drone_xml):
                raise ValueError(f"drone_xml must be a file path, got {self.drone_xml!r}")
            object.__setattr__(self, "drone_xml", os.fspath(self.drone_xml))


@dataclass(frozen=True)
class StepOutcome:
    """What one control step produced, per drone (N rows)."""

    rewards: np.ndarray
    """(N,) reward: the sum of ``terms``."""
    terms: dict[str, np.ndarray]
    """Each weighted reward term, (N,)."""
    crash: str | None
    """The team's crash cause this step ("fire", "boundary", "random"), or None: the episode
    terminates when it is set."""
    distance_to_fire: np.ndarray
    """(N,) horizontal box-to-surface distance to the nearest lit fire (m)."""
    surface_distances: np.ndarray
    """(N, pool) the same distance to every pool fire (``inf``: unlit) after the step: what
    ``get_observation`` needs, computed once."""


def episode_success(truncated: bool, crash: str | None, fires_seen: int) -> bool:
    """Paper, Figure 3: the step limit is reached without a crash and the team saw a fire."""
    return bool(truncated and crash is None and fires_seen > 0)


def front_grid_shape(arena_size) -> tuple[int, int]:
    """The front's grid over the arena floor: 1 m cells (``uavfire.front.CELL_SIZE``)."""
    from uavfire.front import CELL_SIZE

    return int(np.ceil(arena_size[0] / CELL_SIZE)), int(np.ceil(arena_size[1] / CELL_SIZE))


def task_fields() -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(TaskConfig))


class FireMonitoringTask:
    """A team of drones patrolling the fires of one scenario."""

    def __init__(
        self,
        scenario: Scenario,
        config: TaskConfig,
        reward_config: RewardConfig,
        physics: ArenaPhysics,
    ) -> None:
        self.scenario = scenario
        self.config = config
        self.reward_config = reward_config
        self.num_drones = physics.spec.num_drones
        self.n_substeps = max(1, int(round(config.control_period / physics.timestep)))
        self.fires = FireField(config.fire_pool_size, scenario.fire_radius)
        self.front: FireFront | None = None
        if scenario.spread == "front":
            # One pool slot per cell, for good: a burning cell is a lit slot (a contact geom).
            self.front = FireFront(front_grid_shape(physics.arena_size))
            if self.front.size != config.fire_pool_size:
                raise ValueError(
                    f"spread='front' needs fire_pool_size {self.front.size} (one slot per cell), "
                    f"got {config.fire_pool_size}"
                )
            self.fires.centres[:] = self.front.centres
            self.watch = FrontWatch(self.front.size)
        self.wind = np.zeros(2)
        """This episode's wind in m/s (x, y), the scenario's, drawn at reset."""
        self.reward = RewardModel(reward_config, self.num_drones, physics.arena_size)
        self.box_half = float(physics.box_half_extent[0])
        dynamics = physics.dynamics
        self.control_period = self.n_substeps * physics.timestep  # s, as simulated
        self.top_speed = dynamics.top_speed  # (3,) m/s at full command
        self.step_length = self.top_speed * self.control_period
        self.fence = None
        if config.bounds == "geofence":
            inset = self.box_half + config.fence_clearance
            self.fence = (np.full(3, inset), physics.arena_size - inset)
        grid = self.reward.grid
        ix, iy = np.meshgrid(np.arange(grid.shape[0]), np.arange(grid.shape[1]), indexing="ij")
        self._cell_x = (ix.ravel() + 0.5) * grid.cell_size  # cell centres, one array per axis
        self._cell_y = (iy.ravel() + 0.5) * grid.cell_size
        self.viewed = np.zeros(len(self._cell_x), dtype=bool)
        self.known = np.zeros(config.fire_pool_size, dtype=bool)
        self.level = config.curriculum_level
        self.step_count = 0
        self.spots = 0
        """Spot fires lit this episode (the front's embers)."""
        self.crash: str | None = None
        self.crashed = np.zeros(self.num_drones, dtype=bool)
        self.spec = obs_layout.ObservationSpec(
            arena_size=tuple(float(v) for v in physics.arena_size),
            fire_radius=float(scenario.fire_radius),
            fire_height=float(scenario.fire_height),
            box_half_extent=self.box_half,
            top_speed=tuple(float(v) for v in self.top_speed),
            control_period=float(self.control_period),
            velocity_lag=float(dynamics.velocity_time_constant),
            max_horizontal_acceleration=float(dynamics.max_horizontal_acceleration),
            max_vertical_acceleration=float(dynamics.max_vertical_acceleration),
            optimal_distance=float(reward_config.optimal_distance),
            safety_margins=tuple(float(reward_config.safety_margin(c)) for c in CURRICULUM_LEVELS),
            max_visible_fires=int(config.max_visible_fires),
            observe_velocity=bool(config.observe_velocity),
            geofence=config.bounds == "geofence",
            observe_role=bool(config.observe_role),
            observe_coverage=bool(config.observe_coverage),
            coverage_rings=int(config.coverage_rings),
        )
        self._noise_rng: np.random.Generator | None = None
        self.predictor = ImmediateRewardPredictor(reward_config, self.spec, self.safety_margin)

    # ------------------------------------------------------------ curriculum
    @property
    def safety_margin(self) -> float:
        return self.reward_config.safety_margin(self.level)

    def set_curriculum_level(self, level: int) -> None:
        if isinstance(level, bool) or level not in CURRICULUM_LEVELS:
            raise ValueError(f"curriculum level must be one of {CURRICULUM_LEVELS}, got {level!r}")
        self.level = int(level)
        self.predictor.safety_margin = self.safety_margin

    # --------------------------------------------------------------- episode
    def initialize_episode(self, physics: ArenaPhysics, rng: np.random.Generator) -> None:
        physics.reset(rng)
        if self.config.position_noise > 0 or self.config.velocity_noise > 0:
            # A child stream: the noise draws leave the episode's own random stream untouched.
            self._noise_rng = rng.spawn(1)[0]
        spawns = self.scenario.draw_spawns(self.num_drones, rng)
        speed, direction = self.scenario.draw_wind(rng)  # no draw unless the scenario has ranges
        angle = np.radians(direction)
        self.wind = speed * np.array([np.cos(angle), np.sin(angle)])
        if self.scenario.windy and hasattr(physics.dynamics, "set_wind"):
            wind = (float(self.wind[0]), float(self.wind[1]), 0.0)
            physics.dynamics.set_wind(wind, known=self.scenario.wind_known)
        layout = self.scenario.initial_fires(self.num_drones, rng, direction)
        if self.front is None:
            self.fires.ignite_layout(layout)
        else:
            self.front.reset(spread_rules(self.scenario, speed, direction), layout)
            self.fires.lit[:] = self.front.burning(0.0)
        physics.set_drone_states(spawns)
        physics.set_fires(self.fires.centres, self.fires.lit)
        physics.forward()
        self.known[:] = False
        self.spots = 0
        self.reward.reset_episode()
        self.step_count = 0
        self.crash = None
        self.crashed[:] = False
        positions = physics.drone_positions()
        self.previous_positions = positions.copy()
        self.actions = np.zeros((self.num_drones, 3))
        surface = self.surface_distances(positions)
        self._sense(surface)  # fires in sensor range at spawn are known
        if self.front is not None:
            self.watch.reset()
            self.watch.sensed(0, (surface <= self.config.sensor_range).any(axis=0))
        self.viewed[:] = False
        self._view(positions)

    def before_step(self, actions: np.ndarray, physics: ArenaPhysics) -> np.ndarray:
        """Validate and clip actions; returns the velocity setpoints (N, 3) in m/s."""
        actions = action_array(actions, (self.num_drones, 3), "FireTeamEnv.step: actions (one row per drone)")
        if not np.isfinite(actions).all():
            raise ValueError(f"actions must be finite, got {actions.tolist()}")
        self.actions = actions.clip(-1.0, 1.0)
        self.previous_positions = physics.drone_positions().copy()
        return physics.dynamics.setpoints_from_actions(self.actions)

    def after_step(
        self,
        physics: ArenaPhysics,
        touched_fire: np.ndarray,
        touched_boundary: np.ndarray,
        rng: np.random.Generator,
    ) -> StepOutcome:
        """Advance the episode's bookkeeping after the physics moved; returns the step's values."""
        self.step_count += 1
        positions = physics.drone_positions()
        size = physics.arena_size
        outside = ((positions < 0.0) | (positions > size)).any(axis=1)
        touched_boundary = touched_boundary | outside
        random_crash = rng.uniform(size=self.num_drones) < self.scenario.crash_probability
        self.crashed = touched_fire | touched_boundary | random_crash
        if self.crashed.any():
            causes = (("fire", touched_fire), ("boundary", touched_boundary), ("random", random_crash))
            for cause, mask in causes:
                if mask.any():
                    self.crash = cause
                    break
        surface = self.surface_distances(positions)
        discoveries = self._sense(surface)
        if self.front is not None:
            self.watch.sensed(self.step_count, (surface <= self.config.sensor_range).any(axis=0))
        self._view(positions)
        if self.front is not None:
            if self._advance_front(positions, rng):
                physics.set_fires(self.fires.centres, self.fires.lit)
                surface = self.surface_distances(positions)  # the cells lit or burnt out
        elif self.fires.spread(self.scenario, rng, positions[:, :2], self.config.spread_drone_clearance):
            physics.set_fires(self.fires.centres, self.fires.lit)
            surface = self.surface_distances(positions)  # the new fires' columns
        distance, nearest = self.fire_distances(positions, surface)
        if self.front is not None:
            self.watch.record(self.step_count, self.fires.lit, float(distance.min()))
        rewards, terms = self.reward.compute(
            StepInputs(
                positions=positions,
                previous_positions=self.previous_positions,
                actions=self.actions,
                distance_to_fire=distance,
                nearest_fire_centre=nearest,
                discoveries=discoveries,
                collided=touched_fire | touched_boundary,
                safety_margin=self.safety_margin,
                max_step_length=float(self.step_length[0]),
                box_half_extent=self.box_half,
                arena_size=size,
            )
        )
        return StepOutcome(
            rewards=rewards,
            terms=terms,
            crash=self.crash,
            distance_to_fire=distance,
            surface_distances=surface,
        )

    @property
    def fire_time(self) -> float:
        """Flight seconds since the reset (the front's clock)."""
        return self.step_count * self.control_period

    def _advance_front(self, positions: np.ndarray, rng: np.random.Generator) -> bool:
        """The front at this step's end: spots, then the burning cells as the lit slots.
        Returns whether any slot changed."""
        front, now = self.front, self.fire_time
        clearance = self.config.spread_drone_clearance + self.fires.radius
        lit = front.spot(now, self.control_period, rng, positions, clearance)
        if lit:
            self.spots += lit
            spots = [front.cell_of(np.array(point[:2])) for point in front.ignitions[-lit:]]
            self.watch.spotted(self.step_count, spots)
        burning = front.burning(now)
        if np.array_equal(burning, self.fires.lit):
            return False
        self.fires.lit[:] = burning
        return True

    def burnt_centres(self) -> np.ndarray:
        """(k, 2) centres of the burnt-out cells (none under the random rule)."""
        if self.front is None:
            return np.zeros((0, 2))
        return self.front.centres[self.front.burnt(self.fire_time)]

    # --------------------------------------------------------------- queries
    def surface_distances(self, positions: np.ndarray) -> np.ndarray:
        """(N, pool) horizontal distance from each drone's box to every fire's surface (``inf``:
        unlit).  A step computes it once, for the sensing, the reward and the observation."""
        return self.fires.surface_distances(positions, self.box_half)

    def fire_distances(
        self, positions: np.ndarray, surface: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per drone: horizontal box-to-surface distance to the nearest lit fire, and its centre.
        ``surface``: ``surface_distances(positions)`` if the caller has it."""
        if surface is None:
            surface = self.surface_distances(positions)
        nearest = surface.argmin(axis=1)
        return surface[np.arange(len(surface)), nearest], self.fires.centres[nearest]

    def _sense(self, surface: np.ndarray) -> np.ndarray:
        """Mark fires in sensor range (``surface``: the drones' ``surface_distances``) as known;
        returns, per drone, the fires it is the first of the team to see (ties go to the
        lower index)."""
        new = (surface <= self.config.sensor_range) & ~self.known
        if not new.any():
            return np.zeros(len(new), dtype=int)
        first = np.zeros_like(new)
        seen = np.zeros(self.fires.pool_size, dtype=bool)
        for drone in range(self.num_drones):
            first[drone] = new[drone] & ~seen
            seen |= new[drone]
        self.known |= seen
        return first.sum(axis=1)

    def get_observation(self, physics: ArenaPhysics, surface: np.ndarray | None = None) -> np.ndarray:
        """(N, ``spec.size``) float32, layout in ``uavfire.observation``.  ``surface``: the
        drones' ``surface_distances`` now, if the caller has them (``StepOutcome``)."""
        positions = physics.drone_positions()
        n = self.num_drones
        if surface is None:
            surface = self.surface_distances(positions)
        fire_below = surface.min(axis=1) <= self.config.fire_below_range
        teammates = positions
        if n > 1:
            between = row_norms(positions[:, None] - positions[None])
            between.flat[:: n + 1] = np.inf  # np.fill_diagonal
            teammates = positions[between.argmin(axis=1)]
        known = np.flatnonzero(self.known & self.fires.lit)
        fires = np.zeros((n, 0, 3))
        if len(known):
            fire_xyz = np.empty((len(known), 3))
            fire_xyz[:, :2] = self.fires.centres[known]
            fire_xyz[:, 2] = self.scenario.fire_height / 2
            order = surface[:, known].argsort(axis=1, kind="stable")
            fires = fire_xyz[order[:, : self.config.max_visible_fires]]
        velocities = physics.drone_velocities() if self.config.observe_velocity else None
        observed = positions
        noise, c = self._noise_rng, self.config
        if noise is not None:
            if c.position_noise > 0:
                observed = positions + noise.normal(0.0, c.position_noise, positions.shape)
            if velocities is not None and c.velocity_noise > 0:
                velocities = velocities + noise.normal(0.0, c.velocity_noise, velocities.shape)
        roles = np.arange(n) / max(n - 1, 1) if self.config.observe_role else None
        coverage = None
        if self.config.observe_coverage:
            values = self.reward.grid.values.ravel()
            coverage = obs_layout.coverage_sectors(
                observed, self._cell_x, self._cell_y, values, self.config.coverage_rings
            )
        return obs_layout.encode(
            self.spec, observed, fire_below, teammates, fires, velocities, roles, coverage
        )

    @property
    def fires_seen(self) -> int:
        return int(self.known.sum())

    @property
    def cells_visited(self) -> int:
        """Distinct exploration-grid cells the team flew over this episode."""
        return self.reward.grid.cells_visited

    @property
    def tiles_viewed(self) -> int:
        """Distinct cells within the sensor footprint (``view_radius``) of any drone this
        episode: the paper's "tiles viewed"."""
        return int(self.viewed.sum())

    def _view(self, positions: np.ndarray) -> None:
        """Mark the cells within ``view_radius`` of a drone (per axis: the floats of
        ``np.linalg.norm`` over the (x, y) gap, on contiguous rows)."""
        gap_x = self._cell_x - positions[:, 0:1]
        gap_y = self._cell_y - positions[:, 1:2]
        self.viewed |= (np.sqrt(gap_x * gap_x + gap_y * gap_y) <= self.config.view_radius).any(axis=0)
