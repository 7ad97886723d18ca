"""Non-learned baseline policies: random, lawnmower sweep, perimeter orbit, and the
divided team (one drone orbits, the others sweep around the fires).

Each maps a team's observations (N, 58) to actions (N, 3), like a trained policy, and
reads only what a drone observes (its position, the known fires); geometry a drone
cannot observe — the fire radius, the speed scale — comes from the env's observation spec
(``uavfire.observation.ObservationSpec``) and its dynamics plug-in at construction.
``make_baseline(name, env)`` builds one for a ``FireTeamEnv``.
"""

from __future__ import annotations

import numpy as np

from uavfire.dynamics.cascade import stopping_speed
from uavfire.observation import decode

BASELINES = ("random", "lawnmower", "orbit", "divided")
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
        seen = decode(self.spec, observations)
        for drone, (position, fire) in enumerate(zip(seen.position, seen.nearest_fire)):
            actions[drone] = self.normalised(self.velocity(drone, position, fire, seen.fire_known[drone]))
        return actions

    def velocity(self, drone: int, position: np.ndarray, fire: np.ndarray, known: bool) -> np.ndarray:
        """Drone ``drone``'s velocity (m/s) at ``position`` about ``fire``, the nearest known
        fire's centre (``known``: there is one)."""
        radius = self.fire_radius + self.box_half + self.optimal  # orbit radius about the axis, m
        orbit_speed = np.sqrt(self.lateral_acceleration * radius)  # m/s that the circle allows
        if not known:
            return self.velocity_towards(position, np.array([self.arena[0] / 2, position[1], self.altitude]))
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
        return velocity


class DividedPolicy(_Geometry):
    """Divided team: drone 0 orbits the nearest known fire as ``OrbitPolicy`` does, the others
    sweep the arena in lanes ``LANE`` apart (one view swath), split between them by their
    starting x, each starting from its own side.  A sweeper flies to each lane end along
    the shortest path on a ``CELL`` grid that keeps ``CLEARANCE`` from every fire the team
    has seen (a lane end that no path reaches, such as one behind the firewall, is skipped),
    steering for a carrot ``LOOKAHEAD`` ahead on that path.  Every drone's closing speed on
    each known fire is capped so that it can stop ``STOP_CLEARANCE`` short of the fire's
    surface (the orbit caps it for the fire it circles, at its circle)."""

    LANE = 3.0  # m between lanes: the 1.5 m view radius's swath
    MARGIN = 1.0  # m from the arena's sides to the outer lanes and the lane ends
    CLEARANCE = 0.6  # m, box to fire surface, that a sweeper's path keeps
    STOP_CLEARANCE = 0.3  # m, box to fire surface, that every drone can stop short at
    CELL = 0.25  # m between the planning grid's nodes
    LOOKAHEAD = 1.5  # m along the path from the drone to its carrot
    REACHED = 0.5  # m from a lane end at which a sweeper moves on
    ESCAPE_SPEED = 0.5  # m/s at which a drone inside STOP_CLEARANCE backs away from the fire
    STUCK_MOTION = 0.05  # m a step below which the orbiting drone counts as held still
    STUCK_STEPS = 3

    def __init__(self, env) -> None:
        super().__init__(env)
        self.num_drones = env.num_drones
        self.orbit = OrbitPolicy(env)
        self.fence = env.task.fence  # the controller's geofence (low, high), or None
        shape = np.floor(self.arena[:2] / self.CELL).astype(int) + 1
        ix, iy = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
        self.shape = tuple(shape)
        self.nodes = np.stack([ix, iy], axis=-1).reshape(-1, 2) * self.CELL  # (M, 2) m
        self.inside = np.ones(self.shape, dtype=bool)  # nodes the geofence lets a drone reach
        if self.fence is not None:
            low, high = self.fence[0][:2], self.fence[1][:2]
            self.inside = ((self.nodes >= low) & (self.nodes <= high)).all(axis=1).reshape(self.shape)
        width, depth = self.arena[:2]
        count = int(np.ceil((width - 2 * self.MARGIN) / self.LANE - 1e-9)) + 1
        self.lanes = np.linspace(self.MARGIN, width - self.MARGIN, count)
        self.lane_ends = (self.MARGIN, depth - self.MARGIN)
        self.reset()

    def reset(self) -> None:
        self.routes: dict[int, np.ndarray] = {}  # drawn at the episode's first step
        self.waypoint = np.zeros(self.num_drones, dtype=int)
        self.fires = np.zeros((0, 2))  # centres of every fire the team has seen this episode
        self.free = self.inside.copy()
        self.fields: dict[tuple[int, int], np.ndarray] = {}  # route point → path length to it (m)
        self.side, self.stuck, self.last_position = 0, 0, None  # drone 0's orbit direction

    # ------------------------------------------------------------------ the team
    def __call__(self, observations: np.ndarray) -> np.ndarray:
        seen = decode(self.spec, observations)
        self._remember(seen.fires[seen.fires_known])
        if not self.routes:
            self._draw_routes(seen.position)
        actions = np.zeros((len(observations), 3))
        for drone, position in enumerate(seen.position):
            if drone == 0:
                velocity = self._orbit(position, seen.nearest_fire[0], seen.fire_known[0])
            else:
                velocity = self._sweep(drone, position)
            actions[drone] = self.normalised(self._stop_short(position, velocity))
        return actions

    def _orbit(self, position: np.ndarray, fire: np.ndarray, known: bool) -> np.ndarray:
        """Drone 0's orbit velocity; it turns round when it has been held still
        ``STUCK_STEPS`` steps on a fire (by the fence or a neighbouring fire)."""
        moved = np.linalg.norm(position[:2] - self.last_position) if self.last_position is not None else 1.0
        self.last_position = position[:2].copy()
        self.stuck = self.stuck + 1 if known and moved < self.STUCK_MOTION else 0
        if self.stuck >= self.STUCK_STEPS:
            self.side, self.stuck = 1 - self.side, 0
        return self.orbit.velocity(self.side, position, fire, known)  # side 0: as OrbitPolicy's drone 0

    def _remember(self, centres: np.ndarray) -> None:
        """Add the fires not seen before to the memory and block the grid around them."""
        new = [
            c[:2] for c in centres if not len(self.fires) or np.abs(self.fires - c[:2]).sum(1).min() > 1e-3
        ]
        if not new:
            return
        new = np.unique(np.round(np.array(new), 6), axis=0)
        self.fires = np.concatenate([self.fires, new])
        self.free &= (self._surface(self.nodes, new).min(axis=1) > self.CLEARANCE).reshape(self.shape)
        self.fields.clear()

    def _surface(self, points: np.ndarray, fires: np.ndarray) -> np.ndarray:
        """(P, K) horizontal distance (m) from a drone's box at each of ``points`` to each fire's
        surface, as the env measures it."""
        offset = np.maximum(np.abs(points[:, None, :2] - fires[None, :, :2]) - self.box_half, 0.0)
        return np.sqrt((offset * offset).sum(axis=-1)) - self.fire_radius

    def _stop_short(self, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """``velocity`` as the geofence will leave it, with its closing speed on each
        remembered fire capped at :meth:`safe_speed` of the room left before
        ``STOP_CLEARANCE`` from that fire's surface: first by turning the excess outward (the
        drone slides past the fire), then, where the fence takes that back, by slowing down."""
        velocity = self._fenced(position, velocity)
        if not len(self.fires):
            return velocity
        surface = self._surface(position[None], self.fires)[0]
        near = np.flatnonzero(surface < 5.0)
        if not len(near):
            return velocity
        offsets = position[:2] - self.fires[near]
        outwards = offsets / np.maximum(np.linalg.norm(offsets, axis=1), 1e-6)[:, None]
        inside = surface[near] < self.STOP_CLEARANCE
        if inside.any():  # already too close (carried in, or pushed by the fence): back out
            away = outwards[inside].sum(axis=0)
            away *= self.ESCAPE_SPEED / max(float(np.linalg.norm(away)), 1e-6)
            return self._fenced(position, np.array([*away, velocity[2]]))
        allowed = self.safe_speed(surface[near] - self.STOP_CLEARANCE)
        for _ in range(2):  # a second pass: easing off one fire may close on its neighbour
            for outward, cap in zip(outwards, allowed):
                inward = -float(velocity[:2] @ outward)
                if inward > cap:
                    velocity[:2] += outward * (inward - cap)
        velocity = self._fenced(position, velocity)
        for outward, cap in zip(outwards, allowed):
            inward = -float(velocity[:2] @ outward)
            if inward > cap:
                velocity *= cap / inward
        return velocity

    def safe_speed(self, distance: np.ndarray) -> np.ndarray:
        """Largest closing speed (m/s) that a command may hold for one control period and
        still stop within ``distance`` (m): ``stopping_speed`` with the period added to the
        reaction lag (the next command comes a period later)."""
        a = float(self.dynamics.braking_acceleration[0])
        lag = float(self.dynamics.velocity_time_constant) + self.spec.control_period
        return stopping_speed(np.maximum(distance, 0.0), a, lag)

    def _fenced(self, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """``velocity`` as the controller's geofence limits it at ``position``."""
        if self.fence is None:
            return velocity
        return self.dynamics.fence(position[None], velocity[None], *self.fence)[0]

    # ------------------------------------------------------------------ the sweepers
    def _draw_routes(self, positions: np.ndarray) -> None:
        """Split the lanes between the sweepers by their starting x (contiguous groups, left
        to right), each route starting at the lane end nearest its drone, there and back."""
        sweepers = sorted(range(1, self.num_drones), key=lambda d: positions[d, 0])
        groups = np.array_split(np.arange(len(self.lanes)), max(len(sweepers), 1))
        for drone, group in zip(sweepers, groups):
            lanes = self.lanes[group]
            if abs(lanes[-1] - positions[drone, 0]) < abs(lanes[0] - positions[drone, 0]):
                lanes = lanes[::-1]
            low, high = self.lane_ends
            ends = (
                (low, high)
                if abs(positions[drone, 1] - low) <= abs(positions[drone, 1] - high)
                else (high, low)
            )
            route = []
            for index, x in enumerate(lanes):
                first, last = ends if index % 2 == 0 else ends[::-1]
                route += [(x, first), (x, last)]
            route += route[-2::-1][:-1]  # back again, without repeating the turning points
            self.routes[drone] = np.array(route)

    def _sweep(self, drone: int, position: np.ndarray) -> np.ndarray:
        route = self.routes[drone]
        start = self._start_node(position)
        for _ in range(len(route)):
            index = int(self.waypoint[drone] % len(route))
            target = route[index]
            field = self._field(index, target, route)
            if np.linalg.norm(target - position[:2]) >= self.REACHED and start is not None:
                if np.isfinite(field.flat[start]):
                    break
            self.waypoint[drone] += 1
        else:
            return np.zeros(3)  # nothing reachable: hold
        carrot = self._carrot(field, start, position, target)
        velocity = self.velocity_towards(position, np.array([*carrot, self.altitude]))
        speed = np.linalg.norm(velocity[:2])
        if speed > 1e-9:  # brake for the lane end by the path's length, not the carrot's
            velocity *= self.stopping_speed(float(field.flat[start]) + self.CELL) / speed
        return velocity

    def _start_node(self, position: np.ndarray) -> int | None:
        """The grid node the sweeper plans from: its nearest node, or, where that one is
        blocked (a fire just seen), the nearest free node."""
        nearest = np.clip(np.rint(position[:2] / self.CELL).astype(int), 0, np.array(self.shape) - 1)
        flat = int(np.ravel_multi_index(tuple(nearest), self.shape))
        if self.free.flat[flat]:
            return flat
        free = np.flatnonzero(self.free.ravel())
        if not len(free):
            return None
        gaps = self.nodes[free] - position[:2]
        return int(free[(gaps * gaps).sum(axis=1).argmin()])

    def _field(self, index: int, target: np.ndarray, route: np.ndarray) -> np.ndarray:
        """Path length (m) from each free node to route point ``index`` over free nodes
        (8-connected; ``inf`` where none reaches), cached until a fire is seen."""
        key = (id(route), index)
        if key in self.fields:
            return self.fields[key]
        field = np.full(self.shape, np.inf)
        goal = tuple(np.clip(np.rint(target / self.CELL).astype(int), 0, np.array(self.shape) - 1))
        if self.free[goal]:
            field[goal] = 0.0
            steps = [
                (dx, dy, self.CELL * np.hypot(dx, dy)) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy
            ]
            while True:
                padded = np.pad(field, 1, constant_values=np.inf)
                relaxed = field.copy()
                for dx, dy, cost in steps:
                    shifted = padded[1 + dx : 1 + dx + self.shape[0], 1 + dy : 1 + dy + self.shape[1]]
                    np.minimum(relaxed, shifted + cost, out=relaxed)
                relaxed[~self.free] = np.inf
                if np.array_equal(relaxed, field):
                    break
                field = relaxed
        self.fields[key] = field
        return field

    def _carrot(self, field: np.ndarray, start: int, position: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The point ``LOOKAHEAD`` along the steepest descent of ``field`` from ``start`` (the
        target itself when it is nearer)."""
        node = np.array(np.unravel_index(start, self.shape))
        here = self.nodes[start]
        travelled = float(np.linalg.norm(here - position[:2]))
        if field.flat[start] <= self.LOOKAHEAD:
            return target
        best = node
        while travelled < self.LOOKAHEAD:
            window = field[
                max(node[0] - 1, 0) : node[0] + 2,
                max(node[1] - 1, 0) : node[1] + 2,
            ]
            step = np.array(np.unravel_index(int(window.argmin()), window.shape)) + np.maximum(node - 1, 0)
            if field[tuple(step)] >= field[tuple(node)]:
                break
            travelled += self.CELL * float(np.hypot(*(step - node)))
            node = best = step
        return self.nodes[int(np.ravel_multi_index(tuple(best), self.shape))]


def make_baseline(name: str, env, seed: int = 0):
    """A baseline policy by name for ``env`` (a ``FireTeamEnv``)."""
    if name == "random":
        return RandomPolicy(seed)
    if name == "lawnmower":
        return LawnmowerPolicy(env)
    if name == "orbit":
        return OrbitPolicy(env)
    if name == "divided":
        return DividedPolicy(env)
    raise ValueError(f"unknown baseline {name!r}; available: {list(BASELINES)}")
