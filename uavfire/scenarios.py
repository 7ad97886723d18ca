"""The six fire scenarios of the paper and a wind-driven front (7), as frozen dataclasses.

Nothing else in the package knows scenario numbers: every layout, spawn rule and
stochastic event of a scenario is a field here, and every field is an override
(``uavfire.parallel_env(5, crash_probability=0.01)``).

Paper, section "Scenario Design"; where the paper is loose, the interpretation is stated
on the field and in the README's scenario table.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from uavfire.front import FUEL_MODELS
from uavfire.validation import (
    LENGTH,
    PROBABILITY,
    Choice,
    Flag,
    Integer,
    ListOf,
    Number,
    check_fields,
)

ARENA_SIZE = (20.0, 10.0, 10.0)  # x, y, z extent in metres (paper: 20 x 10 x 10 units)
LAYOUTS = ("centre", "line", "random", "wall", "upwind")
LAYOUT_FIELDS = {
    "centre": (),
    "line": ("num_fires", "line_y"),
    "random": ("num_fires", "min_fire_separation", "spawn_clearance"),
    "wall": ("wall_x", "wall_spacing"),
    "upwind": ("ignition_upwind",),
}
"""The fields each layout reads; overriding another layout's field is an error (it would
do nothing: ``num_fires`` on scenario 2, whose one fire starts at the centre)."""
SPREADS = ("random", "front")
SPREAD_FIELDS = {
    "random": ("spread_probability", "spread_radius", "spread_min_separation"),
    "front": (
        "fuel_model",
        "dead_fuel_moisture",
        "live_fuel_moisture",
        "fire_time_scale",
        "spot_rate",
        "spot_flight_time",
        "spot_flight_sigma",
        "spot_lateral_ratio",
    ),
}
"""The fields each spread rule reads; as with layouts, overriding the other rule's is an error."""
MAX_WIND = 20.0
"""m/s: the strongest wind a scenario may ask for (a gale; the F450 flies at 2.5 m/s)."""
MAX_FIRES = 1024
"""Most fires a layout may ask for (each needs a slot of the task's ``fire_pool_size``)."""


@dataclass(frozen=True)
class Scenario:
    """One fire scenario: the fire layout at reset, its dynamics and the spawn points.

    Lengths are metres (1 unit = 1 m), probabilities are per control step.
    """

    number: int
    name: str
    layout: str
    """How fires are placed at reset: one of ``LAYOUTS``."""
    fire_radius: float = 0.25
    """Radius of every fire cylinder (paper: 0.25; scenario 6: 2.5)."""
    fire_height: float = 10.0
    """Cylinder height (paper: the full arena height)."""
    num_fires: int = 1
    """Fires at reset for the "line" and "random" layouts."""
    line_y: float = 5.0
    """y of the fire line (layout "line"); fires evenly spaced along x."""
    min_fire_separation: float = 2.0
    """Centre-to-centre minimum between random fires (scenario 4, paper: 2 units)."""
    spawn_clearance: float = 2.5
    """Minimum distance from a random fire's centre to a nominal spawn point."""
    wall_x: float = 10.0
    """x of the fire wall (layout "wall")."""
    wall_spacing: float = 0.5
    """Centre spacing of wall fires along y; 2 r leaves no gap, so no drone passes."""
    spread_probability: float = 0.0
    """Per step, per lit fire: chance of igniting a new fire (scenario 2, paper: 0.02 %)."""
    spread_radius: float = 5.0
    """New fires land uniformly within this distance of their parent (paper: 5 units)."""
    spread_min_separation: float = 1.5
    """A new fire is kept only this far from every fire (paper: 1.5 units)."""
    crash_probability: float = 0.0
    """Per step, per drone: chance of a random crash (scenario 5: 0.0006)."""
    spread: str = "random"
    """How fires spread: ``"random"``, the paper's rule (``spread_probability``; scenario 2);
    ``"front"``, a wind-driven front on the 1 m grid whose burning cells are the fires
    (``uavfire.front``; scenario 7)."""
    wind_speed: float | tuple[float, float] = 0.0
    """The 20-ft (6.1 m) wind in m/s, which drives the front and acts on the drones (the
    quadrotor plug-ins' steady wind; the kinematic drone ignores it).  A pair (low, high) is
    drawn uniformly per episode (scenario 7: 3–6 m/s)."""
    wind_direction_deg: float | tuple[float, float] = 0.0
    """The direction the wind blows toward, in degrees (0 = +x, 90 = +y).  A pair (low, high)
    is drawn uniformly per episode (scenario 7: any direction)."""
    wind_known: bool = True
    """The drones' autopilot knows this steady wind and cancels its drag (a converged wind
    estimate, as a flight stack's state estimator gives), so a drone commanded to hover holds
    its place; False leaves it a disturbance the velocity loop, with no horizontal integral,
    cannot reject: a hovering drone drifts downwind into the fence."""
    ignition_upwind: float = 0.5
    """The "upwind" layout's one fire lies upwind of the arena's centre, this fraction of the
    way to the arena's edge."""
    fuel_model: str = "GR2"
    """The front's fuel, a Behave standard fuel model (Scott & Burgan 2005; GR2 is low load,
    dry climate grass)."""
    dead_fuel_moisture: float = 0.06
    """The front's 1-h dead fuel moisture, a fraction (10-h and 100-h one and two points above)."""
    live_fuel_moisture: float = 0.9
    """The front's live herbaceous moisture, a fraction (live woody 0.3 above)."""
    fire_time_scale: float = 1.0
    """Fire seconds per flight second of the front (1 is real time)."""
    spot_rate: float = 0.2
    """Embers each burning cell of the front throws per fire minute (none in calm air)."""
    spot_flight_time: float = 1.0
    """Median flight time (s) of an ember, log-normal; it lands wind_speed × that downwind."""
    spot_flight_sigma: float = 0.5
    """Log-standard deviation of an ember's flight time."""
    spot_lateral_ratio: float = 0.2
    """Cross-wind standard deviation of an ember's landing point, per metre downwind."""
    spawn_x: tuple[float, float] = (2.0, 18.0)
    """x of the left and the right spawn side."""
    spawn_y_left: tuple[float, float] = (0.0, 10.0)
    """y band in which left-side drones are spread evenly."""
    spawn_y_right: tuple[float, float] = (0.0, 10.0)
    """y band in which right-side drones are spread evenly."""
    spawn_altitude: float = 3.0
    """Start altitude, metres: clear of floor and ceiling."""
    spawn_jitter: float = 0.5
    """Seeded horizontal jitter of each spawn point: a uniform draw in a disk of this radius."""

    def __post_init__(self) -> None:
        width, depth, height = ARENA_SIZE
        for name in ("spawn_x", "spawn_y_left", "spawn_y_right", "wind_speed", "wind_direction_deg"):
            value = getattr(self, name)
            if isinstance(value, list):
                object.__setattr__(self, name, tuple(value))  # YAML gives lists
        check_fields(
            self,
            {
                "layout": Choice(LAYOUTS),
                "fire_radius": Number(0.0, min(width, depth) / 2, low_open=True),
                "fire_height": Number(0.0, height, low_open=True),
                "num_fires": Integer(1, MAX_FIRES),
                "line_y": Number(0.0, depth),
                "min_fire_separation": LENGTH,
                "spawn_clearance": LENGTH,
                "wall_x": Number(0.0, width),
                "wall_spacing": Number(depth / MAX_FIRES, depth),
                "spread_probability": PROBABILITY,
                "spread_radius": Number(0.0, LENGTH.high, low_open=True),
                "spread_min_separation": LENGTH,
                "crash_probability": PROBABILITY,
                "spawn_x": ListOf(Number(0.0, width), length=2),
                "spawn_y_left": ListOf(Number(0.0, depth), length=2),
                "spawn_y_right": ListOf(Number(0.0, depth), length=2),
                "spawn_altitude": Number(0.5, height - 0.5, low_open=True, high_open=True),
                "spawn_jitter": Number(0.0, 5.0),
                "spread": Choice(SPREADS),
                "wind_known": Flag(),
                "ignition_upwind": Number(0.0, 0.95),
                "fuel_model": Choice(FUEL_MODELS),
                "dead_fuel_moisture": Number(0.01, 0.6),
                "live_fuel_moisture": Number(0.3, 3.0),
                "fire_time_scale": Number(0.0, 1000.0, low_open=True),
                "spot_rate": Number(0.0, 1000.0),
                "spot_flight_time": Number(0.0, 100.0, low_open=True),
                "spot_flight_sigma": Number(0.0, 3.0),
                "spot_lateral_ratio": Number(0.0, 5.0),
            },
        )
        winds = (("wind_speed", Number(0.0, MAX_WIND)), ("wind_direction_deg", Number(-720.0, 720.0)))
        for name, rule in winds:
            value = getattr(self, name)
            if isinstance(value, tuple):
                ListOf(rule, length=2).check(name, value)
                if value[0] > value[1]:
                    raise ValueError(f"{name} must be a number or a range (low, high), got {value}")
            else:
                rule.check(name, value)
        for name in ("spawn_y_left", "spawn_y_right"):
            low, high = getattr(self, name)
            if low > high:
                raise ValueError(f"{name} must be a band (low, high) with low <= high, got {(low, high)}")

    def fires_at_reset(self) -> int | None:
        """How many fires the layout lights at reset (None: it depends on the draw)."""
        if self.layout in ("centre", "upwind"):
            return 1
        if self.layout == "wall":
            return int(np.floor(ARENA_SIZE[1] / self.wall_spacing))
        return self.num_fires

    # ----------------------------------------------------------------- spawns
    def spawn_points(self, num_drones: int) -> np.ndarray:
        """Nominal (un-jittered) start positions, shape (num_drones, 3).

        Even drones start on the left side, odd drones on the right; each side
        spreads its drones evenly over its y band.
        """
        points = np.zeros((num_drones, 3))
        sides = [(0, self.spawn_y_left), (1, self.spawn_y_right)]
        for side, (y_low, y_high) in sides:
            members = list(range(side, num_drones, 2))
            for rank, drone in enumerate(members):
                y = y_low + (y_high - y_low) * (rank + 1) / (len(members) + 1)
                points[drone] = (self.spawn_x[side], y, self.spawn_altitude)
        return points

    def draw_spawns(self, num_drones: int, rng: np.random.Generator) -> np.ndarray:
        """Jittered start positions (num_drones, 3), a uniform draw in a disk per drone."""
        points = self.spawn_points(num_drones)
        radius = self.spawn_jitter * np.sqrt(rng.uniform(size=num_drones))
        angle = rng.uniform(0.0, 2.0 * np.pi, size=num_drones)
        points[:, 0] += radius * np.cos(angle)
        points[:, 1] += radius * np.sin(angle)
        return points

    # ------------------------------------------------------------------- wind
    @property
    def windy(self) -> bool:
        """The scenario sets a wind (fixed and non-zero, or drawn per episode)."""
        return self.wind_speed != 0.0

    def draw_wind(self, rng: np.random.Generator) -> tuple[float, float]:
        """This episode's (speed m/s, direction deg): a range is drawn uniformly (speed first);
        fixed values draw nothing from ``rng``."""
        values = []
        for value in (self.wind_speed, self.wind_direction_deg):
            values.append(float(rng.uniform(*value)) if isinstance(value, tuple) else float(value))
        return values[0], values[1]

    # ------------------------------------------------------------------ fires
    def initial_fires(
        self, num_drones: int, rng: np.random.Generator, wind_direction_deg: float | None = None
    ) -> np.ndarray:
        """Fire centres (k, 2) on the x-y plane at reset (layout "upwind": upwind of the centre
        for this episode's ``wind_direction_deg``)."""
        width, depth, _ = ARENA_SIZE
        if self.layout == "centre":
            return np.array([[width / 2, depth / 2]])
        if self.layout == "upwind":
            angle = np.radians(self.wind_direction_deg if wind_direction_deg is None else wind_direction_deg)
            toward = np.array([np.cos(angle), np.sin(angle)])
            half = np.array([width / 2, depth / 2])
            with np.errstate(divide="ignore"):
                reach = np.min(np.where(np.abs(toward) > 1e-12, half / np.abs(toward), np.inf))
            point = half - self.ignition_upwind * reach * toward
            return np.clip(point, 0.5, (width - 0.5, depth - 0.5)).reshape(1, 2)
        if self.layout == "line":
            spacing = width / self.num_fires
            xs = spacing / 2 + spacing * np.arange(self.num_fires)
            return np.stack([xs, np.full_like(xs, self.line_y)], axis=1)
        if self.layout == "wall":
            count = int(np.floor(depth / self.wall_spacing))
            ys = self.wall_spacing / 2 + self.wall_spacing * np.arange(count)
            return np.stack([np.full_like(ys, self.wall_x), ys], axis=1)
        return self._random_fires(num_drones, rng)

    def _random_fires(self, num_drones: int, rng: np.random.Generator) -> np.ndarray:
        width, depth, _ = ARENA_SIZE
        spawns = self.spawn_points(num_drones)[:, :2]
        low = self.fire_radius + 0.5
        fires: list[np.ndarray] = []
        for _ in range(10_000):
            if len(fires) == self.num_fires:
                return np.array(fires).reshape(-1, 2)
            candidate = rng.uniform((low, low), (width - low, depth - low))
            if np.min(np.linalg.norm(spawns - candidate, axis=1)) < self.spawn_clearance:
                continue
            if fires and np.min(np.linalg.norm(np.array(fires) - candidate, axis=1)) < (
                self.min_fire_separation
            ):
                continue
            fires.append(candidate)
        raise ValueError(
            f"could not place {self.num_fires} fires {self.min_fire_separation} m apart and "
            f"{self.spawn_clearance} m clear of the spawns; lower num_fires or the separations"
        )

    def with_overrides(self, **overrides: object) -> Scenario:
        """A copy with fields replaced; an unknown field raises ``TypeError`` naming it."""
        unknown = sorted(set(overrides) - set(scenario_fields()))
        if unknown:
            raise TypeError(f"unknown scenario field(s) {unknown}; allowed: {scenario_fields()}")
        result = dataclasses.replace(self, **overrides)
        unused = sorted(
            name
            for name in overrides
            if any(name in fields for fields in LAYOUT_FIELDS.values())
            and name not in LAYOUT_FIELDS[result.layout]
            and overrides[name] != getattr(self, name)
        )
        if unused:
            users = sorted(layout for layout, fields in LAYOUT_FIELDS.items() if unused[0] in fields)
            raise ValueError(
                f"{unused[0]} does nothing in scenario {self.number} ({self.name}): its layout "
                f"{result.layout!r} does not read it; it applies to the {' and '.join(users)} "
                f"layout(s) (scenarios {_scenarios_with(users)})"
            )
        idle = sorted(
            name
            for name in overrides
            if any(name in fields for fields in SPREAD_FIELDS.values())
            and name not in SPREAD_FIELDS[result.spread]
            and overrides[name] != getattr(self, name)
        )
        if idle:
            rule = next(spread for spread, fields in SPREAD_FIELDS.items() if idle[0] in fields)
            raise ValueError(
                f"{idle[0]} does nothing under spread={result.spread!r} (scenario {self.number}, "
                f"{self.name}); it applies to spread={rule!r}"
            )
        return result


def scenario_fields() -> tuple[str, ...]:
    """Names of the overridable scenario fields."""
    return tuple(f.name for f in dataclasses.fields(Scenario) if f.name not in ("number", "name"))


SCENARIOS: dict[int, Scenario] = {
    1: Scenario(1, "static fire", layout="centre"),
    2: Scenario(2, "spreading fire", layout="centre", spread_probability=0.0002),
    3: Scenario(
        3,
        "line of fires",
        layout="line",
        num_fires=8,
        spawn_y_left=(0.0, 5.0),
        spawn_y_right=(5.0, 10.0),
    ),
    4: Scenario(4, "random fires", layout="random", num_fires=5),
    5: Scenario(5, "firewall + random crash", layout="wall", crash_probability=0.0006),
    6: Scenario(6, "central fire", layout="centre", fire_radius=2.5),
    7: Scenario(
        7,
        "wind-driven front",
        layout="upwind",
        spread="front",
        fire_radius=0.5,
        wind_speed=(3.0, 6.0),
        wind_direction_deg=(0.0, 360.0),
    ),
}
PAPER_SCENARIOS = (1, 2, 3, 4, 5, 6)
"""The paper's six (the sweep's default grid, the kept results)."""


def _scenarios_with(layouts: list[str]) -> str:
    return ", ".join(str(number) for number, s in SCENARIOS.items() if s.layout in layouts)


def get_scenario(scenario: object) -> Scenario:
    """The scenario numbered ``scenario``; anything but an int in 1..7 is a ``ValueError``."""
    if isinstance(scenario, bool) or not isinstance(scenario, (int, np.integer)):
        raise ValueError(f"scenario must be an int in {sorted(SCENARIOS)}, got {scenario!r}")
    if int(scenario) not in SCENARIOS:
        raise ValueError(f"scenario must be one of {sorted(SCENARIOS)}, got {scenario}")
    return SCENARIOS[int(scenario)]
