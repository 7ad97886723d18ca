"""The paper's shaped reward: ten switchable components, Welford normalisation.

Paper, sections "Reward Components" and "Replay and Normalization"::

    R = 1.5·prox + 1.2·expl − 1e-6·energy + move − edge + discover
        (+ stationary, lateral, optimal terms; cells regenerate)

Every term is computed per drone, vectorised over drones, and reported weighted
(after normalisation) under its name; the reward is exactly their sum.

===========  ==================================================================  ==========
term         raw value (per drone, per control step)                             weight
===========  ==================================================================  ==========
proximity    exp(−(d − d*)² / 2σ²) − danger·(m − d)/m if d < m; d: horizontal      1.5, Welford
             distance from the drone's box to the nearest fire surface (m),
             m: the curriculum's safety margin
exploration  value in [0, 1] of the grid cell under the drone; the visit resets     1.2, Welford
             the cell to 0 (shared by the team, split between drones in a cell)
energy       max(0, ‖aₜ − aₜ₋₁‖² − EMA baseline) of the normalised action          −1e-6, Welford
edge         clip(1 − (distance of the box to the nearest arena face) / margin)   −edge_penalty
movement     1 if the drone moved more than 0.75 m this step                       movement_bonus
stationary   1 if it moved less than 0.75 m                                        −stationary_penalty
discovery    number of fires it is first in the team to see                         discovery_bonus
lateral      tangential displacement around the nearest fire / max step,          lateral_bonus
             within ``lateral_range`` of its surface
optimal      1 if ``|d − d*|`` ≤ ``optimal_tolerance``                              optimal_bonus
collision    1 if its box touched a fire or the arena's bounds                      −collision_penalty
===========  ==================================================================  ==========

``regeneration`` is the tenth component, a mechanism: cells regrow by
``regeneration_rate`` per step up to 1.  Disabling it leaves visited cells at 0.
Disabling any other component makes its term exactly 0.  ``collision`` is the
terminal penalty and is not one of the ablation's ten.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from uavfire.dynamics.base import velocity_setpoints
from uavfire.dynamics.cascade import stopping_distance
from uavfire.observation import LAST_CURRICULUM_LEVEL, DecodedObservation, ObservationSpec, decode
from uavfire.validation import NON_NEGATIVE, POSITIVE, PROBABILITY, Flag, Integer, Number, check_fields

COMPONENTS = (
    "proximity",
    "exploration",
    "energy",
    "edge",
    "movement",
    "stationary",
    "discovery",
    "lateral",
    "optimal",
    "regeneration",
)
MECHANISMS = ("regeneration",)  # components that shape other terms and have no term of their own
TERMS = tuple(c for c in COMPONENTS if c not in MECHANISMS) + ("collision",)
NORMALISED = ("proximity", "exploration", "energy")


def row_norms(vectors: np.ndarray) -> np.ndarray:
    """Euclidean length along the last axis: the floats of ``np.linalg.norm(vectors, axis=-1)``
    (its own products and sum), without its wrapper's cost on arrays a few drones long."""
    return np.sqrt((vectors * vectors).sum(axis=-1))


@dataclass(frozen=True)
class RewardConfig:
    """Weights and shapes of the reward terms.  Paper values are marked; the rest are
    choices (the paper gives no number) with the reason beside them."""

    proximity_weight: float = 1.5
    """Paper, "Replay and Normalization"."""
    exploration_weight: float = 1.2
    """Paper, "Replay and Normalization"."""
    energy_weight: float = 1e-6
    """Paper, "Replay and Normalization"."""
    optimal_distance: float = 1.0
    """d*, metres from the fire surface.  The paper's Figure 4 converges to ~1.0."""
    proximity_sigma: float = 1.0
    """Gaussian width, metres: the reward is still 0.6 at d* ± 1 m, 0.01 at d* ± 3 m."""
    danger_penalty: float = 1.0
    """Raw proximity lost at the fire surface inside the safety margin (linear ramp)."""
    base_margin: float = 0.5
    """Curriculum: safety_margin = base_margin + max(0, 5 − c)·0.1 (paper).  0.5 keeps
    the danger zone inside d* at every level (0.9 at level 1)."""
    curriculum_step: float = 0.1
    """Paper, curriculum equation."""
    normalize_after: int = 2000
    """Welford normalisation starts after this many drone transitions (paper)."""
    normalize_center: bool = False
    """Subtract the running mean as well as dividing by the running std.  Off by default:
    centring makes the typical step's reward negative, so ending an episode early (a
    crash) would pay; dividing by the std alone keeps "no reward" at 0 and still puts the
    three components on one scale.  Measured (``docs/reward.md``, "Reward normalisation"): a team
    hovering at its spawn in scenario 6 earns −0.98 per drone-step centred, −0.001 not."""
    regeneration_rate: float = 0.01
    """Cell value regained per step: a visited cell is full again after 100 steps,
    a third of an episode, so revisits pay but a new cell pays more."""
    cell_size: float = 1.0
    """Exploration grid cell edge, metres (200 cells on the 20 × 10 floor)."""
    energy_ema: float = 0.05
    """Smoothing of the energy baseline (an EMA of ‖Δa‖² with a ~20-step memory)."""
    edge_margin: float = 1.0
    """Distance from an arena face (floor and ceiling included) where the penalty starts."""
    edge_penalty: float = 0.5
    movement_threshold: float = 0.75
    """Paper, "Movement bonus": metres per step."""
    movement_bonus: float = 0.1
    """"Small bonus" (paper): a tenth of the proximity peak."""
    stationary_penalty: float = 0.1
    """"Mild penalty" (paper), symmetric with the bonus."""
    discovery_bonus: float = 5.0
    """Once per fire: worth ~3 steps of full proximity, enough to seek out fires."""
    lateral_range: float = 3.0
    """Lateral patrol pays within this distance of the nearest fire surface."""
    lateral_bonus: float = 0.2
    optimal_tolerance: float = 0.5
    """``|d − d*|`` within this earns the optimal-distance bonus."""
    optimal_bonus: float = 0.2
    collision_penalty: float = 100.0
    """Terminal penalty for touching a fire or the arena's bounds (the paper gives no number).
    A crash must cost more than the fresh cells a dash into a fire collects: at 10, a team on
    scenario 5 learned 5-step dashes into the firewall; at 100 every dash-and-crash returns
    far less than the orbit baseline's 300 steps in every scenario and curriculum level
    (``uavfire.returns``, ``tests/test_returns.py``)."""
    disabled_rewards: tuple[str, ...] = ()
    """Ablation: components (any of ``COMPONENTS``) switched off."""
    team_proximity: bool = False
    """Beyond the paper: the proximity term paid once a step, to the drone nearest a fire (the
    lowest index on a tie), and none of it to the others, so that a second drone gains nothing
    by holding station beside the first.  False: every drone's own proximity (the paper's)."""
    team_watch: bool = False
    """Beyond the paper: every fire-watching term — proximity, optimal distance and lateral
    patrol — paid once a step, to the drone nearest a fire (as ``team_proximity`` pays the
    first), so that the others earn only by what else they do (fresh cells, moving)."""
    team_roles: bool = False
    """Beyond the paper: fixed parts.  Drone 0 is the watcher, paid every fire-watching term
    (proximity, optimal distance, lateral patrol); the others are scouts, paid none of them
    but the proximity's danger ramp inside the safety margin, so that they earn by fresh
    cells and moving while they keep clear of the fire.  Needs the role input
    (``observe_role``): a shared policy has to know which part it flies.  Excludes
    ``team_proximity`` and ``team_watch`` (they choose the watcher by distance)."""

    def __post_init__(self) -> None:
        disabled = self.disabled_rewards
        if isinstance(disabled, str) or not isinstance(disabled, (list, tuple)):
            raise ValueError(
                f"disabled_rewards must be a list of reward components such as ['exploration'], "
                f"got {disabled!r}; valid: {list(COMPONENTS)}"
            )
        unknown = [name for name in disabled if not isinstance(name, str) or name not in COMPONENTS]
        if unknown:
            raise ValueError(f"unknown reward component(s) {unknown}; valid: {list(COMPONENTS)}")
        object.__setattr__(self, "disabled_rewards", tuple(disabled))
        weights = (
            "proximity_weight",
            "exploration_weight",
            "energy_weight",
            "danger_penalty",
            "edge_penalty",
            "movement_bonus",
            "stationary_penalty",
            "discovery_bonus",
            "lateral_bonus",
            "optimal_bonus",
            "collision_penalty",
        )
        rules = {name: NON_NEGATIVE for name in weights}  # the formula gives each its sign
        rules.update(
            {
                "optimal_distance": NON_NEGATIVE,
                "proximity_sigma": POSITIVE,
                "base_margin": NON_NEGATIVE,
                "curriculum_step": NON_NEGATIVE,
                "normalize_after": Integer(0),
                "normalize_center": Flag(),
                "team_proximity": Flag(),
                "team_watch": Flag(),
                "team_roles": Flag(),
                "regeneration_rate": PROBABILITY,
                "cell_size": Number(0.05, 10.0),  # the 20 x 10 m floor in 80,000 cells at most
                "energy_ema": Number(0.0, 1.0, low_open=True),
                "edge_margin": Number(0.0, 5.0, low_open=True),
                "movement_threshold": NON_NEGATIVE,
                "lateral_range": NON_NEGATIVE,
                "optimal_tolerance": NON_NEGATIVE,
            }
        )
        check_fields(self, rules)
        if self.team_roles and (self.team_proximity or self.team_watch):
            raise ValueError(
                "team_roles fixes the watcher (drone 0); it cannot be combined with team_proximity "
                "or team_watch, which choose it by distance: set only one of the three"
            )

    def enabled(self, name: str) -> bool:
        return name not in self.disabled_rewards

    def safety_margin(self, level: int) -> float:
        """Paper: base_margin + max(0, 5 − c)·0.1, c the curriculum level 1…5."""
        return self.base_margin + max(0, LAST_CURRICULUM_LEVEL - level) * self.curriculum_step


ROLES_NEED_ROLE_INPUT = (
    "team_roles pays drone 0 and the others differently: it needs the role input, observe_role=true"
)


def scouts(seen: DecodedObservation) -> np.ndarray:
    """(B,) bool: the rows that are ``team_roles``' scouts, every drone but drone 0 (its role
    entry above 0); all False without the role input."""
    if seen.role is None:
        return np.zeros(len(seen.position), dtype=bool)
    return seen.role > 0


def reward_fields() -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(RewardConfig))


class WelfordNormalizer:
    """Online mean/variance per component (Welford, 1962); normalises once
    ``count ≥ start_after`` — x/σ, or (x − μ)/σ with ``center`` — and passes values
    through before that."""

    def __init__(self, size: int, start_after: int, center: bool = False) -> None:
        self.start_after = start_after
        self.center = center
        self.count = 0
        self.mean = np.zeros(size)
        self.m2 = np.zeros(size)

    def update(self, rows: np.ndarray) -> None:
        for row in np.atleast_2d(rows):
            self.count += 1
            delta = row - self.mean
            self.mean += delta / self.count
            self.m2 += delta * (row - self.mean)

    @property
    def variance(self) -> np.ndarray:
        return self.m2 / max(self.count - 1, 1)

    def normalize(self, rows: np.ndarray) -> np.ndarray:
        if self.count < self.start_after:
            return rows
        shifted = rows - self.mean if self.center else rows
        return shifted / np.sqrt(self.variance + 1e-8)

    def state_dict(self) -> dict:
        return {"count": self.count, "mean": self.mean.tolist(), "m2": self.m2.tolist()}

    def load_state_dict(self, state: dict) -> None:
        self.count = int(state["count"])
        self.mean = np.array(state["mean"], dtype=np.float64)
        self.m2 = np.array(state["m2"], dtype=np.float64)


class ExplorationGrid:
    """Regenerating cell values on the x–y plane, shared by the team."""

    def __init__(self, size_xy: tuple[float, float], cell_size: float, rate: float) -> None:
        self.shape = (int(np.ceil(size_xy[0] / cell_size)), int(np.ceil(size_xy[1] / cell_size)))
        self.cell_size = cell_size
        self.rate = rate
        self.values = np.ones(self.shape)
        self.visited = np.zeros(self.shape, dtype=bool)
        self._last_cell = np.array(self.shape) - 1

    def reset(self) -> None:
        self.values[:] = 1.0
        self.visited[:] = False

    def cells(self, positions: np.ndarray) -> np.ndarray:
        """Cell indices (N, 2) under positions (N, ≥2), clipped to the grid."""
        index = np.floor(positions[:, :2] / self.cell_size).astype(int)
        return np.minimum(np.maximum(index, 0), self._last_cell)  # np.clip on integers

    def regenerate(self) -> None:
        np.minimum(self.values + self.rate, 1.0, out=self.values)

    def visit(self, cells: np.ndarray) -> np.ndarray:
        """Pay each drone its cell's value (split between drones sharing a cell), reset it."""
        flat = cells[:, 0] * self.shape[1] + cells[:, 1]  # row-major, as np.ravel_multi_index
        sharers = (flat[:, None] == flat).sum(axis=1)  # drones in each drone's cell
        payout = self.values.ravel()[flat] / sharers
        self.values.ravel()[flat] = 0.0
        self.visited.ravel()[flat] = True
        return payout

    @property
    def cells_visited(self) -> int:
        """Distinct cells the team has flown over this episode."""
        return int(self.visited.sum())


@dataclass
class StepInputs:
    """What the reward needs from one control step, per drone (N rows)."""

    positions: np.ndarray  # (N, 3) m
    previous_positions: np.ndarray  # (N, 3) m
    actions: np.ndarray  # (N, 3) normalised, as executed
    distance_to_fire: np.ndarray  # (N,) m, box to nearest lit fire surface
    nearest_fire_centre: np.ndarray  # (N, 2) m
    discoveries: np.ndarray  # (N,) fires this drone is first to see
    collided: np.ndarray  # (N,) bool: touched a fire or the bounds
    safety_margin: float  # m
    max_step_length: float  # m per step at full command
    box_half_extent: float  # m
    arena_size: np.ndarray  # (3,) m


class RewardModel:
    """Computes the ten-component reward for a team, one control step at a time."""

    def __init__(self, config: RewardConfig, num_drones: int, arena_size: np.ndarray) -> None:
        self.config = config
        self.num_drones = num_drones
        rate = config.regeneration_rate if config.enabled("regeneration") else 0.0
        self.grid = ExplorationGrid(tuple(arena_size[:2]), config.cell_size, rate)
        self.normalizer = WelfordNormalizer(len(NORMALISED), config.normalize_after, config.normalize_center)
        self.previous_actions = np.zeros((num_drones, 3))
        self.energy_baseline = np.zeros(num_drones)

    def reset_episode(self) -> None:
        """New episode: full grid, no previous action.  The normaliser carries on."""
        self.grid.reset()
        self.previous_actions[:] = 0.0
        self.energy_baseline[:] = 0.0

    def proximity_raw(self, distance: np.ndarray, margin: float) -> np.ndarray:
        c = self.config
        return proximity_shape(distance, margin, c.optimal_distance, c.proximity_sigma, c.danger_penalty)

    def compute(self, step: StepInputs) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        c = self.config
        n = self.num_drones
        distance = step.distance_to_fire

        proximity = self.proximity_raw(distance, step.safety_margin)
        watcher = None  # with team_proximity / team_watch: the drone nearest a fire
        if (c.team_proximity or c.team_watch) and n > 1:
            watcher = np.arange(n) == np.argmin(distance)
            proximity = np.where(watcher, proximity, 0.0)
        elif c.team_roles and n > 1:
            watcher = np.arange(n) == 0
            danger = -c.danger_penalty * danger_ramp(distance, step.safety_margin)
            proximity = np.where(watcher, proximity, danger)
        self.grid.regenerate()
        exploration = self.grid.visit(self.grid.cells(step.positions))
        change = ((step.actions - self.previous_actions) ** 2).sum(axis=1)
        energy = np.maximum(change - self.energy_baseline, 0.0)
        self.energy_baseline += c.energy_ema * (change - self.energy_baseline)
        self.previous_actions = step.actions.copy()

        raw = np.empty((n, len(NORMALISED)))  # np.stack's columns, without its wrapper
        raw[:, 0], raw[:, 1], raw[:, 2] = proximity, exploration, energy
        self.normalizer.update(raw)
        normalised = self.normalizer.normalize(raw)

        # The box's distance to the nearest of the six faces.  Subtracting the half extent after
        # the minimum gives the same floats as before it: rounding is monotonic.
        gaps = np.minimum(step.positions, step.arena_size - step.positions)
        to_face = gaps.min(axis=1) - step.box_half_extent
        edge = (1.0 - to_face / c.edge_margin).clip(0.0, 1.0)
        displacement = step.positions - step.previous_positions
        moved = row_norms(displacement)

        lateral = np.zeros(n)
        near = distance <= c.lateral_range
        if near.any():
            radial = step.previous_positions[:, :2] - step.nearest_fire_centre
            radial /= np.maximum(row_norms(radial), 1e-9)[:, None]
            planar = displacement[:, :2]
            tangential = planar - (planar * radial).sum(axis=1)[:, None] * radial
            lateral[near] = np.minimum(row_norms(tangential) / step.max_step_length, 1.0)[near]

        terms = {
            "proximity": c.proximity_weight * normalised[:, 0],
            "exploration": c.exploration_weight * normalised[:, 1],
            "energy": -c.energy_weight * normalised[:, 2],
            "edge": -c.edge_penalty * edge,
            "movement": c.movement_bonus * (moved > c.movement_threshold),
            "stationary": -c.stationary_penalty * (moved < c.movement_threshold),
            "discovery": c.discovery_bonus * step.discoveries.astype(np.float64),
            "lateral": c.lateral_bonus * lateral,
            "optimal": c.optimal_bonus * (np.abs(distance - c.optimal_distance) <= c.optimal_tolerance),
            "collision": -c.collision_penalty * step.collided.astype(np.float64),
        }
        if (c.team_watch or c.team_roles) and watcher is not None:
            for name in ("lateral", "optimal"):
                terms[name] = np.where(watcher, terms[name], 0.0)
        zero = np.zeros(n)
        terms = {
            name: (value.astype(np.float64, copy=False) if name == "collision" or c.enabled(name) else zero)
            for name, value in terms.items()
        }
        reward = np.zeros(n)
        for value in terms.values():
            reward += value
        return reward, terms

    def state_dict(self) -> dict:
        return {"normalizer": self.normalizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.normalizer.load_state_dict(state["normalizer"])


def danger_ramp(distance: np.ndarray, margin: float) -> np.ndarray:
    """(margin − d) / margin inside the safety margin, 0 outside (and everywhere at margin 0)."""
    finite = np.where(np.isfinite(distance), distance, 1e6)
    return np.maximum((margin - finite) / margin, 0.0) if margin > 0 else np.zeros_like(finite)


def proximity_shape(
    distance: np.ndarray, margin: float, optimal: float, sigma: float, danger: float
) -> np.ndarray:
    """Gaussian around d* minus a linear danger ramp inside the safety margin."""
    distance = np.asarray(distance, dtype=np.float64)
    finite = np.where(np.isfinite(distance), distance, 1e6)
    gaussian = np.exp(-((finite - optimal) ** 2) / (2.0 * sigma**2))
    return gaussian - danger * danger_ramp(finite, margin)


@dataclass
class ImmediateRewardPredictor:
    """APE2's "simulated immediate reward" of a candidate action, a pure function of
    the observation and the action (no simulator access).

    It predicts the drone's next position and scores, against the nearest known fire,
    the proximity shaping (un-normalised, weighted), the optimal-distance bonus, the danger
    penalty and the movement/stationary terms.  With no known fire only the movement
    terms count.

    Two motion models:

    * the observation carries the drone's velocity (``observe_velocity=True``): the
      velocity loop is a first-order lag (time constant ``velocity_lag`` s) with the
      acceleration capped per axis; a candidate also pays the collision penalty per metre
      by which, after the step, the drone could no longer stop short of the fire's surface
      or an arena face (a real quadrotor needs metres to brake: a one-step kinematic
      look-ahead picks a dash at the fire that overshoots into it);
    * otherwise (the paper's 58 entries) it is kinematic: full command moves
      ``step_length`` per step.
    """

    config: RewardConfig
    spec: ObservationSpec
    safety_margin: float
    """m, at the env's current curriculum level (the task updates it)."""

    def __post_init__(self) -> None:
        spec = self.spec
        self.arena_size = np.asarray(spec.arena_size, dtype=np.float64)
        self.step_length = spec.step_length  # (3,) metres per step at full command, per axis
        self.fire_radius = spec.fire_radius
        self.box_half_extent = spec.box_half_extent
        self.control_period = spec.control_period  # s
        self.velocity_lag = spec.velocity_lag  # s, 1 / velocity-loop gain
        self.max_acceleration = spec.max_horizontal_acceleration  # m/s², tilt-limited
        self.max_vertical_acceleration = spec.max_vertical_acceleration  # m/s²
        self.observe_velocity = spec.observe_velocity
        self.geofence = spec.geofence  # the controller fences the faces: only fires can be overrun
        if self.config.team_roles and not spec.observe_role:
            raise ValueError(ROLES_NEED_ROLE_INPUT)

    STOP_MARGIN = 0.25  # m: the lag model is approximate; keep a box-width's quarter spare

    def _motion(self, seen: DecodedObservation, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted displacement (B, 3) over the step and velocity (B, 3) at its end."""
        top_speed = self.step_length / self.control_period
        command = velocity_setpoints(actions, top_speed)
        if seen.velocity is None:
            return command * self.control_period, command
        velocity = seen.velocity
        change = (command - velocity) * (1.0 - np.exp(-self.control_period / self.velocity_lag))
        limit = self.max_acceleration * self.control_period
        norm = row_norms(change[:, :2])[:, None]
        change[:, :2] *= np.minimum(1.0, limit / np.maximum(norm, 1e-9))
        vertical_limit = self.max_vertical_acceleration * self.control_period
        change[:, 2] = change[:, 2].clip(-vertical_limit, vertical_limit)
        after = velocity + change
        return 0.5 * (velocity + after) * self.control_period, after

    def _stopping_distance(self, speed: np.ndarray, acceleration: float | np.ndarray) -> np.ndarray:
        """Metres a drone moving at ``speed`` (m/s, ≥ 0) covers before it stops, braking at
        ``acceleration`` (m/s²) after one lag of reaction, plus ``STOP_MARGIN``."""
        speed = np.maximum(speed, 0.0)
        return stopping_distance(speed, acceleration, self.velocity_lag) + self.STOP_MARGIN

    def __call__(self, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
        c = self.config
        seen = decode(self.spec, observations)
        actions = np.asarray(actions, dtype=np.float64).clip(-1.0, 1.0)
        step, velocity = self._motion(seen, actions)
        after = seen.position + step
        fire = seen.nearest_fire
        known = seen.fire_known
        offset = np.maximum(np.abs(after[:, :2] - fire[:, :2]) - self.box_half_extent, 0.0)
        distance = np.where(known, row_norms(offset) - self.fire_radius, np.inf)
        prox = proximity_shape(
            distance, self.safety_margin, c.optimal_distance, c.proximity_sigma, c.danger_penalty
        )
        watching = None  # with team_proximity / team_watch: where this drone will be the nearest
        if c.team_proximity or c.team_watch:
            watching = distance <= self._teammate_distance(seen)
            prox = np.where(watching, prox, 0.0)
        elif c.team_roles:
            watching = ~scouts(seen)
            danger = -c.danger_penalty * danger_ramp(distance, self.safety_margin)
            prox = np.where(watching, prox, danger)
        moved = row_norms(step)
        score = np.zeros(len(after))
        if c.enabled("proximity"):
            score += c.proximity_weight * prox
        if c.enabled("optimal"):
            optimal = np.abs(distance - c.optimal_distance) <= c.optimal_tolerance
            if c.team_watch or c.team_roles:  # team_proximity leaves the bonus to every drone
                optimal &= watching
            score += c.optimal_bonus * optimal
        if c.enabled("movement"):
            score += c.movement_bonus * (moved > c.movement_threshold)
        if c.enabled("stationary"):
            score -= c.stationary_penalty * (moved < c.movement_threshold)
        if self.observe_velocity:
            score -= c.collision_penalty * self._overshoot(after, velocity, seen.fires, seen.fires_known)
        return score

    def _teammate_distance(self, seen: DecodedObservation) -> np.ndarray:
        """(B,) metres from the nearest teammate to the surface of the nearest known fire; inf
        with no fire known, or alone (the observation then gives the drone's own position as
        its teammate's)."""
        mate = seen.teammate[:, None, :2]
        offset = np.maximum(np.abs(mate - seen.fires[:, :, :2]) - self.box_half_extent, 0.0)
        surface = np.where(seen.fires_known, row_norms(offset) - self.fire_radius, np.inf)
        nearest = surface.min(axis=1, initial=np.inf)
        alone = np.all(seen.teammate == seen.position, axis=1)
        return np.where(alone, np.inf, nearest)

    def _overshoot(
        self,
        position: np.ndarray,
        velocity: np.ndarray,
        fires: np.ndarray,
        fires_known: np.ndarray,
    ) -> np.ndarray:
        """Metres (B,) by which the drone, at ``position`` with ``velocity``, would overrun a
        known fire's surface (any of them: braking for the nearest must not carry it into the
        next) or an arena face before it could stop; 0 where it can stop.  Graded, so that
        when every candidate is too late the hardest brake still wins."""
        towards = fires[:, :, :2] - position[:, None, :2]  # (B, K, 2)
        centre_distance = row_norms(towards)
        towards /= np.maximum(centre_distance, 1e-9)[..., None]
        closing = (velocity[:, None, :2] * towards).sum(axis=2)  # (B, K)
        offset = np.maximum(np.abs(position[:, None, :2] - fires[:, :, :2]) - self.box_half_extent, 0.0)
        surface = row_norms(offset) - self.fire_radius
        overrun = self._stopping_distance(closing, self.max_acceleration) - surface
        into_fire = np.where(fires_known, overrun, 0.0).max(axis=1, initial=0.0)
        if self.geofence:
            return np.maximum(into_fire, 0.0)
        low = position - self.box_half_extent
        high = self.arena_size - position - self.box_half_extent
        braking = np.array([self.max_acceleration, self.max_acceleration, self.max_vertical_acceleration])
        into_faces = np.maximum(
            self._stopping_distance(-velocity, braking) - low,
            self._stopping_distance(velocity, braking) - high,
        ).max(axis=1)
        return np.maximum(np.maximum(into_fire, into_faces), 0.0)
