"""Non-learned baseline policies: random, lawnmower sweep, perimeter orbit.

Each maps a team's observations (N, 58) to actions (N, 3), like a trained policy, and
reads only what a drone observes (its position, the known fires); geometry a drone
cannot observe — the fire radius, the speed scale — comes from the env's observation spec
(``uavfire.observation.ObservationSpec``) and its dynamics plug-in at construction.
``make_baseline(name, env)`` builds one for a ``FireTeamEnv``.
"""

from __future__ import annotations

import numpy as np

from uavfire.observation import decode

BASELINES = ("random", "lawnmower", "orbit")
UNTRAINED = "untrained"
"""A sweep's control for learning: the recipe's initialised network (seed 0), never trained,
acting as a trained model does (APE2's candidates scored by its critic, the controller, the
geofence); ``uavfire.evaluation.untrained_policy``.  Not a heuristic: it needs a recipe."""


class RandomPolicy:
    """Uniform random actions in [-1, 1]^3, from its own seeded generator."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        pass

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, (len(observations), 3))


class _Geometry:
    def __init__(self, env) -> None:
        self.spec = spec = env.observation_spec
        self.arena = np.asarray(spec.arena_size, dtype=np.float64)
        self.step_length = spec.step_length  # metres per step at full command
        self.fire_radius = spec.fire_radius
        self.box_half = spec.box_half_extent
        self.optimal = spec.optimal_distance
        self.altitude = env.scenario.spawn_altitude
        self.dynamics = env.physics.dynamics
        self.speed_scale = self.dynamics.top_speed
        self.lateral_acceleration = self.LATERAL_FRACTION * self.dynamics.max_horizontal_acceleration

    LATERAL_FRACTION = 0.6  # of the controller's horizontal acceleration limit, for the orbit

    def stopping_speed(self, distance: float) -> float:
        """Largest speed (m/s) from which the drone stops within ``distance`` (m), from the
        dynamics plug-in (``DroneDynamics.stopping_speed``), capped at the top speed."""
        return min(float(self.speed_scale[0]), float(self.dynamics.stopping_speed(distance)))

    def velocity_towards(self, position: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Velocity (m/s) toward ``target`` at a speed from which the drone still stops on it."""
        gap = target - position
        distance = float(np.linalg.norm(gap))
        if distance < 1e-6:
            return np.zeros(3)
        return gap / distance * self.stopping_speed(distance)

    def command_towards(self, position: np.ndarray, target: np.ndarray) -> np.ndarray:
        return self.normalised(self.velocity_towards(position, target))

    def normalised(self, velocity: np.ndarray) -> np.ndarray:
        """Velocity (m/s) → normalised action."""
        return np.clip(velocity / self.speed_scale, -1.0, 1.0)


class LawnmowerPolicy(_Geometry):
    """Boustrophedon sweep: each drone sweeps its half of the arena in lanes 2 m apart,
    at its spawn altitude, lanes along y, moving on when within 0.5 m of a waypoint."""

    LANE = 2.0
    MARGIN = 1.0

    def __init__(self, env) -> None:
        super().__init__(env)
        n = env.num_drones
        self.routes = []
        width, depth = self.arena[:2]
        for drone in range(n):
            side = drone % 2
            x_low, x_high = (
                (self.MARGIN, width / 2 - self.MARGIN)
                if side == 0
                else (width / 2 + self.MARGIN, width - self.MARGIN)
            )
            lanes = np.arange(x_low, x_high + 1e-9, self.LANE)
            if side == 1:
                lanes = lanes[::-1]
            route = []
            for index, x in enumerate(lanes):
                ys = (
                    (self.MARGIN, depth - self.MARGIN)
                    if index % 2 == 0
                    else (depth - self.MARGIN, self.MARGIN)
                )
                route += [(x, ys[0], self.altitude), (x, ys[1], self.altitude)]
            self.routes.append(np.array(route))
        self.reset()

    def reset(self) -> None:
        self.waypoint = np.zeros(len(self.routes), dtype=int)

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        actions = np.zeros((len(observations), 3))
        seen = decode(self.spec, observations)
        for drone, position in enumerate(seen.position):
            route = self.routes[drone]
            target = route[self.waypoint[drone] % len(route)]
            if np.linalg.norm(target[:2] - position[:2]) < 0.5:
                self.waypoint[drone] += 1
                target = route[self.waypoint[drone] % len(route)]
            actions[drone] = self.command_towards(position, target)
        return actions


class OrbitPolicy(_Geometry):
    """Perimeter orbit: circle the nearest known fire at the optimal distance d* from its
    surface (counter-clockwise for left starters, clockwise for right), at the tangential
    speed that 60 % of the controller's acceleration limit can hold on that circle; with no
    fire known, fly toward the arena's centre line to search."""

    LEAD = 0.7  # rad: the carrot's lead along the circle

    def reset(self) -> None:
        pass

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        actions = np.zeros((len(observations), 3))
        radius = self.fire_radius + self.box_half + self.optimal  # orbit radius about the axis, m
        orbit_speed = np.sqrt(self.lateral_acceleration * radius)  # m/s that the circle allows
        seen = decode(self.spec, observations)
        for drone, (position, fire) in enumerate(zip(seen.position, seen.nearest_fire)):
            if not seen.fire_known[drone]:
                target = np.array([self.arena[0] / 2, position[1], self.altitude])
                actions[drone] = self.command_towards(position, target)
                continue
            # Pure pursuit of a carrot on the circle, LEAD ahead of the drone's bearing; the
            # brake-aware speed keeps it from overshooting onto the fire.
            offset = position[:2] - fire[:2]
            bearing = np.arctan2(offset[1], offset[0])
            direction = 1.0 if drone % 2 == 0 else -1.0
            carrot = fire[:2] + radius * np.array(
                [np.cos(bearing + direction * self.LEAD), np.sin(bearing + direction * self.LEAD)]
            )
            target = np.array([*carrot, self.altitude])
            velocity = self.velocity_towards(position, target)
            # Never close on the fire faster than the drone can stop at the circle.
            outward = offset / max(float(np.linalg.norm(offset)), 1e-6)
            inward = -float(velocity[:2] @ outward)
            allowed = self.stopping_speed(float(np.linalg.norm(offset)) - radius)
            if inward > allowed:
                velocity[:2] += outward * (inward - allowed)
            speed = np.linalg.norm(velocity[:2])
            if speed > orbit_speed and np.linalg.norm(offset) < radius + 1.5:
                velocity[:2] *= orbit_speed / speed
            actions[drone] = self.normalised(velocity)
        return actions


def make_baseline(name: str, env, seed: int = 0):
    """A baseline policy by name for ``env`` (a ``FireTeamEnv``)."""
    if name == "random":
        return RandomPolicy(seed)
    if name == "lawnmower":
        return LawnmowerPolicy(env)
    if name == "orbit":
        return OrbitPolicy(env)
    raise ValueError(f"unknown baseline {name!r}; available: {list(BASELINES)}")
