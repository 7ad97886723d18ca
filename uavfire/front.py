"""A wind-driven fire front on the arena's 1 m grid: the ``spread="front"`` rule (scenario 7).

Every number below is a field of :class:`uavfire.scenarios.Scenario` (an env override), and
``docs/fire.md`` is the long form of this docstring.

Rate of spread
--------------
From **pyrothermel** 0.1.4 (Python bindings of Behave, the engine of BehavePlus): Rothermel's
(1972) surface spread model with Albini's (1976) corrections, for one of the 40 fuel models of
Scott & Burgan (2005) (or Anderson's 13, ``FM1`` … ``FM13``), flat ground:

- the wind ``wind_speed`` is the 20-ft (6.1 m) wind that fire-weather forecasts and Behave
  take; Behave turns it into the midflame wind with the unsheltered wind adjustment factor of
  the fuel bed's depth (Albini & Baughman 1979; canopy cover 0).  The drones, at their 3 m
  patrol height, feel the same vector (``uavfire.dynamics``' ``wind``; the profile between 3 m
  and 6.1 m is ignored);
- moisture: ``dead_fuel_moisture`` is the 1-h fraction, the 10-h and 100-h classes one and two
  points above it, as in Scott & Burgan's moisture scenarios (D2: 6, 7, 8 %);
  ``live_fuel_moisture`` the live herbaceous fraction, live woody 0.3 above it (L3: 90, 120 %);
- Behave returns the head rate H (the direction the wind blows toward) and, in any direction,
  the rate from the ignition point; the backing rate B is the one upwind.

pyretechnics (2026.10.20, the other library the issue names) was tried and not used: it pins
numpy 1.26 and scipy 1.12 and pulls rasterio, so it cannot share this environment (numpy 2.4).

Shape
-----
Behave's elliptical fire, whose length-to-breadth ratio is Anderson's (1983) fit to observed
wind-driven fires::

    LB = 0.936 exp(0.2566 U) + 0.461 exp(−0.1548 U) − 0.397     (U: midflame wind, m/s; ≤ 8)

(Behave writes it per mi/h: 0.1147 and 0.0692), eccentricity e = √(LB² − 1) / LB,
B = H (1 − e) / (1 + e), flank rate (the ellipse's half-breadth per unit time)
F = (H + B) / (2 LB).  The ignition is the ellipse's rear focus, so the rate of spread at an
angle θ from the head is the ellipse's polar equation about its focus,
r(θ) = a (1 − e²) / (1 − e cos θ) with a = (H + B) / 2 (Behave's rate "from the ignition
point"; r(0) = H, r(π) = B).

Growth
------
Huygens' principle with elliptical wavelets (Anderson et al. 1982; Richards 1990), solved
exactly for a uniform fuel under a uniform wind: the front reaches a point x at::

    T(x) = min over ignitions k of  t_k + (‖d‖ − e d·u) / (a (1 − e²)),    d = x − s_k,

u the unit vector of the wind, s_k and t_k the ignition points and times (the start fire and
every spot).  No grid stencil distorts the ellipse, and burnt ground needs no special rule: the
travel time obeys the triangle inequality, so a path through ground that burnt earlier is never
faster than the front that burnt it.  A cell ignites when the front reaches its centre (the
cell holding an ignition point ignites with it).

Burn-out
--------
A cell burns for ``t_r + cell / r(θ)`` after it ignites, then is burnt for good: the flaming
residence time of its fuel, t_r = 384 / σ minutes (Anderson 1969; σ the fuel model's 1-h
surface-to-volume ratio in ft⁻¹: 11.5 s for GR2), plus the time the front takes to cross the
cell in the direction it arrived from.  The second term keeps a burning band at least one cell
deep around the front on a grid much coarser than a flame zone.

Spotting
--------
Each burning cell throws embers as a Poisson process of ``spot_rate`` embers per fire minute
(none in calm air).  An ember flies with the wind for a log-normal time T (median
``spot_flight_time`` s, log-standard deviation ``spot_flight_sigma``: the log-normal spotting
distances of Sardoy et al. 2008 and ELMFIRE), so it lands ``wind_speed · T`` downwind of its
cell with a normal cross-wind offset of standard deviation ``spot_lateral_ratio`` × that
distance.  It lights the cell it lands on when that cell is inside the arena and unburnt, and
(as the random rule's fires do) ``spread_drone_clearance`` plus the fire radius clear of every
drone; otherwise it goes out.

Time
----
``fire_time_scale`` is fire seconds per flight second.  The default, 1, is real time: GR2 (low
load, dry climate grass) under a 3–6 m/s 20-ft wind runs at 0.07–0.19 m/s (Behave), so the head
crosses 9–23 m of the 20 × 10 m arena in a 300-step (120 s) episode, while a calm-air fire
(0.008 m/s) grows by about a metre.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

FUEL_MODELS = (
    *(f"FM{i}" for i in range(1, 14)),
    *(f"GR{i}" for i in range(1, 10)),
    *(f"GS{i}" for i in range(1, 5)),
    *(f"SH{i}" for i in range(1, 10)),
    *(f"TU{i}" for i in range(1, 6)),
    *(f"TL{i}" for i in range(1, 10)),
    *(f"SB{i}" for i in range(1, 5)),
)
"""Behave's burnable standard fuel models: Anderson's (1982) 13 and Scott & Burgan's (2005) 40."""
CELL_SIZE = 1.0
"""Edge of a fire cell, metres: the arena's 20 × 10 floor is 200 cells (as the exploration grid)."""
MAX_LENGTH_TO_BREADTH = 8.0
"""Behave's cap on the surface fire's length-to-breadth ratio."""
RESIDENCE_MINUTES_FT = 384.0
"""Anderson (1969): flaming residence time (min) = this / σ (σ in ft⁻¹)."""
MPS_PER_KMH = 1.0 / 3.6


@dataclass(frozen=True)
class FireBehaviour:
    """One fuel, moisture and wind: what Behave (pyrothermel) predicts, in SI units and fire
    time (m/s, s)."""

    fuel_model: str
    wind_speed: float
    """20-ft wind, m/s."""
    midflame_wind: float
    """m/s: the wind Behave's spread and shape read."""
    head_rate: float
    back_rate: float
    flank_rate: float
    """Half-breadth growth rate, (H + B) / (2 LB)."""
    length_to_breadth: float
    eccentricity: float
    residence_time: float
    """Flaming residence time (s), Anderson 1969."""

    def rate(self, cos_theta: np.ndarray | float) -> np.ndarray | float:
        """Rate of spread (m/s) from the ignition point at angle θ from the head."""
        a = 0.5 * (self.head_rate + self.back_rate)
        e = self.eccentricity
        return a * (1.0 - e * e) / (1.0 - e * np.asarray(cos_theta))


def anderson_length_to_breadth(midflame_wind: float) -> float:
    """Anderson (1983): length-to-breadth ratio of a wind-driven fire (U midflame, m/s), ≤ 8."""
    u = float(midflame_wind)
    if u <= 1e-9:
        return 1.0
    ratio = 0.936 * math.exp(0.2566 * u) + 0.461 * math.exp(-0.1548 * u) - 0.397
    return min(ratio, MAX_LENGTH_TO_BREADTH)


@functools.lru_cache(maxsize=256)
def fire_behaviour(
    fuel_model: str, dead_fuel_moisture: float, live_fuel_moisture: float, wind_speed: float
) -> FireBehaviour:
    """Behave's head and backing rates (pyrothermel) and the ellipse they make."""
    try:
        import pyrothermel
    except ImportError as error:  # pragma: no cover - a declared dependency
        raise ImportError(
            "spread='front' takes its rates of spread from pyrothermel: pip install pyrothermel "
            "(it builds Behave from source: a C++17 compiler and CMake)"
        ) from error
    if fuel_model not in FUEL_MODELS:
        raise ValueError(f"fuel_model must be one of {list(FUEL_MODELS)}, got {fuel_model!r}")
    fuel = pyrothermel.FuelModel.from_existing(fuel_model)
    moisture = pyrothermel.MoistureScenario(
        dead_fuel_moisture,
        dead_fuel_moisture + 0.01,
        dead_fuel_moisture + 0.02,
        live_fuel_moisture,
        live_fuel_moisture + 0.3,
    )
    run = pyrothermel.PyrothermelRun(
        fuel,
        moisture,
        wind_speed / MPS_PER_KMH,  # km/h, the metric preset's unit
        wind_input_mode="twenty_foot",
        wind_direction=0.0,  # Behave: the direction the wind blows from; the head runs to 180°
        canopy_cover=0.0,
        canopy_height=0.0,
        canopy_ratio=0.0,
    )
    head = run.run_surface_fire_in_direction_of_max_spread()
    midflame = head["midflame_windspeed"] * MPS_PER_KMH
    head_rate = head["spread_rate"] * MPS_PER_KMH
    if wind_speed > 0 and abs(head["direction"] - 180.0) > 1e-6:  # pragma: no cover - Behave's contract
        raise RuntimeError(f"Behave's head runs toward {head['direction']}°, not downwind")
    back_rate = run.run_surface_fire_in_direction_of_interest(0.0)["spread_rate"] * MPS_PER_KMH
    eccentricity = (head_rate - back_rate) / (head_rate + back_rate) if head_rate > 0 else 0.0
    ratio = 1.0 / math.sqrt(1.0 - eccentricity * eccentricity)
    savr = pyrothermel.FuelModel.from_existing(fuel_model, units_preset="us_standard").savr_one_hour
    return FireBehaviour(
        fuel_model=fuel_model,
        wind_speed=float(wind_speed),
        midflame_wind=float(midflame),
        head_rate=float(head_rate),
        back_rate=float(back_rate),
        flank_rate=float((head_rate + back_rate) / (2.0 * ratio)),
        length_to_breadth=float(ratio),
        eccentricity=float(eccentricity),
        residence_time=60.0 * RESIDENCE_MINUTES_FT / float(savr),
    )


@dataclass(frozen=True)
class SpreadRules:
    """One episode's front, in flight time: rates in metres per flight second, times in
    flight seconds (fire quantities × or ÷ ``time_scale``)."""

    behaviour: FireBehaviour
    time_scale: float
    """Fire seconds per flight second."""
    direction: tuple[float, float]
    """Unit vector the wind blows toward."""
    spot_rate: float = 0.0
    """Embers per burning cell per fire minute."""
    spot_flight_time: float = 1.0
    spot_flight_sigma: float = 0.5
    spot_lateral_ratio: float = 0.2

    @property
    def head_rate(self) -> float:
        return self.behaviour.head_rate * self.time_scale

    @property
    def back_rate(self) -> float:
        return self.behaviour.back_rate * self.time_scale

    @property
    def residence_time(self) -> float:
        return self.behaviour.residence_time / self.time_scale

    @property
    def embers_per_second(self) -> float:
        """Embers per burning cell per flight second (0 in calm air)."""
        if self.behaviour.wind_speed <= 0:
            return 0.0
        return self.spot_rate / 60.0 * self.time_scale


def spread_rules(scenario, wind_speed: float, wind_direction_deg: float) -> SpreadRules:
    """The front of ``scenario`` (a ``uavfire.scenarios.Scenario``) under this episode's wind."""
    behaviour = fire_behaviour(
        scenario.fuel_model,
        float(scenario.dead_fuel_moisture),
        float(scenario.live_fuel_moisture),
        float(wind_speed),
    )
    angle = math.radians(wind_direction_deg)
    return SpreadRules(
        behaviour=behaviour,
        time_scale=float(scenario.fire_time_scale),
        direction=(math.cos(angle), math.sin(angle)),
        spot_rate=float(scenario.spot_rate),
        spot_flight_time=float(scenario.spot_flight_time),
        spot_flight_sigma=float(scenario.spot_flight_sigma),
        spot_lateral_ratio=float(scenario.spot_lateral_ratio),
    )


class FireFront:
    """Burning state of a ``shape`` grid of ``cell_size`` cells (x-major: cell (i, j) is row
    ``i · ny + j``, centre ((i + ½) c, (j + ½) c)).

    ``arrival`` (flight s, ``inf``: not reached) and ``duration`` per cell are the whole state:
    a cell is burning for ``arrival ≤ t < arrival + duration``, burnt after, unburnt before.
    """

    def __init__(self, shape: tuple[int, int], cell_size: float = CELL_SIZE) -> None:
        self.shape = (int(shape[0]), int(shape[1]))
        self.cell_size = float(cell_size)
        ix, iy = np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]), indexing="ij")
        self.centres = np.stack([(ix.ravel() + 0.5) * cell_size, (iy.ravel() + 0.5) * cell_size], axis=1)
        self.arrival = np.full(len(self.centres), np.inf)
        self.duration = np.zeros(len(self.centres))
        self.rules: SpreadRules | None = None
        self.ignitions: list[tuple[float, float, float]] = []
        """(x, y, time) of every ignition this episode: the start fires, then the spots."""

    @property
    def size(self) -> int:
        return len(self.centres)

    def reset(self, rules: SpreadRules, points: np.ndarray, time: float = 0.0) -> None:
        """A new episode: nothing burnt, the fires at ``points`` (k, 2) lit at ``time``."""
        self.rules = rules
        self.arrival[:] = np.inf
        self.duration[:] = 0.0
        self.ignitions = []
        for point in np.asarray(points, dtype=np.float64).reshape(-1, 2):
            self.ignite(point, time)

    def cell_of(self, point: np.ndarray) -> int | None:
        """Row of the cell holding ``point`` (x, y), None outside the grid."""
        i = math.floor(point[0] / self.cell_size)
        j = math.floor(point[1] / self.cell_size)
        if 0 <= i < self.shape[0] and 0 <= j < self.shape[1]:
            return i * self.shape[1] + j
        return None

    def ignite(self, point: np.ndarray, time: float) -> None:
        """Light ``point`` at ``time``: every cell the new wavelet reaches first takes its arrival
        and burning time from it."""
        rules = self.rules
        if rules is None:
            raise RuntimeError("reset() the front before igniting it")
        point = np.asarray(point, dtype=np.float64)
        a = 0.5 * (rules.head_rate + rules.back_rate)
        e = rules.behaviour.eccentricity
        dx = self.centres[:, 0] - point[0]
        dy = self.centres[:, 1] - point[1]
        distance = np.sqrt(dx * dx + dy * dy)
        along = dx * rules.direction[0] + dy * rules.direction[1]
        path = distance - e * along  # > 0 away from the point: e < 1
        latus = a * (1.0 - e * e)  # r(θ) = latus · distance / path
        arrival = time + path / latus
        with np.errstate(divide="ignore", invalid="ignore"):
            rate = np.where(distance > 0, latus * distance / path, latus)
        duration = rules.residence_time + self.cell_size / rate
        own = self.cell_of(point)
        if own is not None:
            arrival[own] = time
        first = arrival < self.arrival
        self.arrival[first] = arrival[first]
        self.duration[first] = duration[first]
        self.ignitions.append((float(point[0]), float(point[1]), float(time)))

    def burning(self, time: float) -> np.ndarray:
        """(cells,) bool: burning at ``time``."""
        return (self.arrival <= time) & (time < self.arrival + self.duration)

    def burnt(self, time: float) -> np.ndarray:
        """(cells,) bool: burnt out by ``time``."""
        return self.arrival + self.duration <= time

    def draw_embers(self, time: float, dt: float, rng: np.random.Generator) -> np.ndarray:
        """Landing points (k, 2) of the embers the burning cells throw over ``dt`` flight
        seconds up to ``time``; no draw at all when none can fly (calm air, no spotting, no
        burning cell)."""
        rules = self.rules
        burning = np.flatnonzero(self.burning(time))
        rate = 0.0 if rules is None else rules.embers_per_second
        if rate <= 0.0 or len(burning) == 0:
            return np.zeros((0, 2))
        count = int(rng.poisson(rate * dt * len(burning)))
        if count == 0:
            return np.zeros((0, 2))
        sources = self.centres[burning[rng.integers(len(burning), size=count)]]
        flight = rng.lognormal(math.log(rules.spot_flight_time), rules.spot_flight_sigma, size=count)
        downwind = rules.behaviour.wind_speed * flight
        across = rng.normal(0.0, 1.0, size=count) * rules.spot_lateral_ratio * downwind
        ux, uy = rules.direction
        landing = sources.copy()
        landing[:, 0] += downwind * ux - across * uy
        landing[:, 1] += downwind * uy + across * ux
        return landing

    def spot(
        self,
        time: float,
        dt: float,
        rng: np.random.Generator,
        keep_clear: np.ndarray,
        clearance: float,
    ) -> int:
        """Embers over the last ``dt`` (``draw_embers``); each lights its landing cell when that
        cell is in the grid, unburnt at ``time`` and ``clearance`` from every point of
        ``keep_clear`` (k, ≥2).  Returns the spots lit."""
        lit = 0
        for point in self.draw_embers(time, dt, rng):
            cell = self.cell_of(point)
            if cell is None or self.arrival[cell] <= time:
                continue
            if len(keep_clear):
                gap = keep_clear[:, :2] - self.centres[cell]
                if np.min(np.sqrt((gap * gap).sum(axis=1))) < clearance:
                    continue
            self.ignite(point, time)
            lit += 1
        return lit


RECENT_STEPS = 20
"""A burning cell counts as watched when a drone sensed it within this many control steps."""


class FrontWatch:
    """How well a team watches a front over an episode, for ``uavfire eval``:

    - ``front_seen_share``: per step, the share of the burning cells some drone sensed (had
      within its sensor range) in the last :data:`RECENT_STEPS` steps; the episode's mean;
    - ``front_distance``: per step, the nearest drone's horizontal distance (m, box to surface)
      to a burning cell; the episode's mean;
    - ``spots`` lit, ``spots_found`` (a drone sensed the spot's cell while it burned) and
      ``spot_find_steps``, the mean steps from a spot's ignition to that first sighting (NaN:
      none found).
    """

    def __init__(self, cells: int) -> None:
        self.last_seen = np.full(cells, -np.inf)
        self.reset()

    def reset(self) -> None:
        self.last_seen[:] = -np.inf
        self.shares: list[float] = []
        self.distances: list[float] = []
        self.pending: dict[int, int] = {}  # spot cell → step it lit
        self.found_after: list[int] = []
        self.spots = 0

    def sensed(self, step: int, cells: np.ndarray) -> None:
        """``cells`` (bool, one per cell) were within some drone's sensor range at ``step``."""
        self.last_seen[cells] = step
        for cell in [c for c in self.pending if cells[c]]:
            self.found_after.append(step - self.pending.pop(cell))

    def spotted(self, step: int, cells: list[int]) -> None:
        """Spots lit in ``cells`` at ``step``."""
        self.spots += len(cells)
        for cell in cells:
            self.pending[cell] = step

    def record(self, step: int, burning: np.ndarray, nearest: float) -> None:
        """The front at the end of ``step``: ``burning`` cells, the nearest drone's distance."""
        if burning.any():
            self.shares.append(float((step - self.last_seen[burning] <= RECENT_STEPS).mean()))
            self.distances.append(float(nearest))
        for cell in [c for c in self.pending if not burning[c]]:
            del self.pending[cell]  # burnt out unseen

    def metrics(self) -> dict[str, float | int]:
        nan = float("nan")
        return {
            "front_seen_share": float(np.mean(self.shares)) if self.shares else nan,
            "front_distance": float(np.mean(self.distances)) if self.distances else nan,
            "spots": self.spots,
            "spots_found": len(self.found_after),
            "spot_find_steps": float(np.mean(self.found_after)) if self.found_after else nan,
        }
