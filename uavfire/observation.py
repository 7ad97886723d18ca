"""The observation contract: what each of a drone's numbers means, and the spec that fixes it.

=========  =====  ============================================================
index      size   entry (positions are divided by the arena size: in [0, 1])
=========  =====  ============================================================
0–2        3      own position x, y, z
3          1      fire-below flag: a lit fire surface within ``fire_below_range``
4–6        3      position of the nearest teammate (own position when alone)
7–9        3      nearest fire known to the team (zeros while none is known)
10–57      4×12   known fires, nearest first: x, y, z (fire centre), known flag
=========  =====  ============================================================

Fires seen by any drone are known to every drone (information sharing).  The known flag of
the first slot (index 13) says whether a fire is known at all: :func:`decode` reads it, not
the zeros of entries 7–9.

With ``observe_velocity=True`` (an extension, off by default: the paper's drones have no
inertia, ours do) three entries follow: own velocity / top speed, mapped to [0, 1] by
(v / v_max + 1) / 2.  With ``observe_coverage=True`` (an extension, off by default) eight
entries per ring follow those: the mean exploration value (the reward's regenerating cell
values, in [0, 1]: 1 for a cell not flown over, 0 just after) of the grid cells in each 45°
sector around the drone, counter-clockwise from +x (0 for a sector with no cell inside the
arena), within ``COVERAGE_RANGES[0]`` of it, and with ``coverage_rings=2`` then from there
to ``COVERAGE_RANGES[1]``: a map of where fresh cells lie that lets a policy with no memory
sweep.  With ``observe_role=True`` (an extension, off by default) one entry comes last: the
drone's index in the team / (N − 1) (0 for a drone alone), which lets drones
that share one policy take different parts.

:class:`ObservationSpec` holds every number needed to turn these floats back into metres and
to predict what an action does (arena, fire and box sizes, top speeds, control period,
velocity lag and acceleration limits, d*, the safety margin per curriculum level).  The task
builds it; every model file stores the spec of the env it was trained in, and a model whose
spec differs from the env it is asked to act in is refused (``ObservationSpec.differences``).
:func:`encode` (the task) and :func:`decode` (the APE2 predictor and heuristics, the baselines)
are the only two places that know the layout.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavfire.validation import ANY, Flag, Integer, ListOf

OWN_POSITION = slice(0, 3)
FIRE_BELOW = 3
TEAMMATE_POSITION = slice(4, 7)
NEAREST_FIRE = slice(7, 10)
BASE_SIZE = 10
FIRE_SLOT_SIZE = 4
FIRST_FIRE_KNOWN = BASE_SIZE + 3
VELOCITY_SIZE = 3
COVERAGE_SECTORS = 8
"""Sectors of the coverage input (45° each)."""
COVERAGE_RANGES = (5.0, 15.0)
"""m: the outer edge of the coverage input's rings: the first a stopping distance and a few
lanes of the 1.5 m view, the second across the arena's short side and most of its long one."""
ROLE_SIZE = 1
CURRICULUM_LEVELS = (1, 2, 3, 4, 5)
"""The curriculum's levels, easiest first; the safety margin narrows with each."""
LAST_CURRICULUM_LEVEL = CURRICULUM_LEVELS[-1]
"""The hardest level: what evaluations, the model choice and a delivered policy fly at."""
_FIELD_RULES = {"tuple": ListOf(ANY, max_length=16), "bool": Flag(), "int": Integer(), "float": ANY}
"""How :meth:`ObservationSpec.from_dict` checks a stored field, by its annotated type."""


def observation_size(
    max_visible_fires: int,
    observe_velocity: bool = False,
    observe_role: bool = False,
    observe_coverage: bool = False,
    coverage_rings: int = 1,
) -> int:
    """Length of one drone's observation: 10 + 4 per fire slot (58 for the paper's 12),
    plus 3 with ``observe_velocity``, 8 per ring with ``observe_coverage`` and 1 with
    ``observe_role``."""
    extra = (VELOCITY_SIZE if observe_velocity else 0) + (ROLE_SIZE if observe_role else 0)
    extra += COVERAGE_SECTORS * coverage_rings if observe_coverage else 0
    return BASE_SIZE + FIRE_SLOT_SIZE * max_visible_fires + extra


@dataclass(frozen=True)
class ObservationSpec:
    """Everything that gives a team's observations their meaning (lengths in m, times in s)."""

    arena_size: tuple[float, float, float]
    fire_radius: float
    fire_height: float
    box_half_extent: float
    """Half the side of a drone's collision cube."""
    top_speed: tuple[float, float, float]
    """m/s a full command asks for along x, y, z."""
    control_period: float
    velocity_lag: float
    """Time constant of the velocity loop."""
    max_horizontal_acceleration: float
    max_vertical_acceleration: float
    optimal_distance: float
    """d*: the patrol distance from a fire's surface the reward pays for."""
    safety_margins: tuple[float, ...]
    """The safety margin at each curriculum level 1…5."""
    max_visible_fires: int
    observe_velocity: bool
    geofence: bool
    """The controller fences the arena's faces (only fires can be overrun)."""
    observe_role: bool = False
    """The last entry is the drone's index / (N − 1).  Absent from specs stored before it: off."""
    observe_coverage: bool = False
    """Eight coverage entries per ring after the velocity.  Absent from specs stored before it: off."""
    coverage_rings: int = 1
    """Rings of the coverage input (1 or 2).  Absent from specs stored before it: 1."""

    @property
    def size(self) -> int:
        return observation_size(
            self.max_visible_fires,
            self.observe_velocity,
            self.observe_role,
            self.observe_coverage,
            self.coverage_rings,
        )

    @property
    def coverage_entries(self) -> slice:
        """Where the coverage entries lie in an observation (meaningful with ``observe_coverage``)."""
        start = BASE_SIZE + FIRE_SLOT_SIZE * self.max_visible_fires
        start += VELOCITY_SIZE if self.observe_velocity else 0
        return slice(start, start + COVERAGE_SECTORS * self.coverage_rings)

    @property
    def step_length(self) -> np.ndarray:
        """(3,) metres a full command moves per control step."""
        return np.asarray(self.top_speed, dtype=np.float64) * self.control_period

    def safety_margin(self, level: int) -> float:
        return self.safety_margins[CURRICULUM_LEVELS.index(level)]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data."""
        return {
            f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
            for f in dataclasses.fields(self)
        }

    @classmethod
    def from_dict(cls, data: Any) -> ObservationSpec:
        """The spec of :meth:`to_dict`'s data; anything else is ``ValueError``."""
        names = [f.name for f in dataclasses.fields(cls)]
        added = {"observe_role": False, "observe_coverage": False, "coverage_rings": 1}
        for name, default in added.items():  # specs stored before these inputs
            if isinstance(data, dict) and name not in data:
                data = {**data, name: default}
        if not isinstance(data, dict) or sorted(data) != sorted(names):
            keys = sorted(data) if isinstance(data, dict) else type(data).__name__
            raise ValueError(f"an observation spec needs exactly the keys {names}, got {keys}")
        values: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            value = data[f.name]
            rule = _FIELD_RULES[f.type.split("[")[0]]
            rule.check(f"observation spec: {f.name}", value)
            if f.type.startswith("tuple"):
                value = tuple(float(v) for v in value)
            elif f.type == "float":
                value = float(value)
            values[f.name] = value
        return cls(**values)

    def differences(self, other: ObservationSpec, rel: float = 1e-9) -> list[str]:
        """``"name: mine vs other"`` for each field that differs (numbers to ``rel``)."""
        found = []
        for f in dataclasses.fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            if not _same(mine, theirs, rel):
                found.append(f"{f.name}: {mine} vs {theirs}")
        return found


def _same(a: Any, b: Any, rel: float) -> bool:
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y, rel) for x, y in zip(a, b))
    if isinstance(a, bool) or isinstance(b, bool) or isinstance(a, int) and isinstance(b, int):
        return a == b
    return math.isclose(a, b, rel_tol=rel, abs_tol=1e-12)


@dataclass
class DecodedObservation:
    """A batch of observations in metres (B rows)."""

    position: np.ndarray
    """(B, 3) own position."""
    fire_below: np.ndarray
    """(B,) bool."""
    teammate: np.ndarray
    """(B, 3) nearest teammate's position."""
    fire_known: np.ndarray
    """(B,) bool: the team knows at least one lit fire."""
    nearest_fire: np.ndarray
    """(B, 3) centre of the nearest known fire (meaningless where ``fire_known`` is False)."""
    fires: np.ndarray
    """(B, K, 3) known fire centres, nearest first."""
    fires_known: np.ndarray
    """(B, K) bool: which slots hold a fire."""
    velocity: np.ndarray | None
    """(B, 3) own velocity in m/s (None without ``observe_velocity``)."""
    role: np.ndarray | None = None
    """(B,) the drone's index / (N − 1) (None without ``observe_role``)."""
    coverage: np.ndarray | None = None
    """(B, 8 · rings) mean exploration value per sector, the nearest ring first (None without
    ``observe_coverage``)."""


def decode(spec: ObservationSpec, observations: np.ndarray) -> DecodedObservation:
    """Observations (B, ``spec.size``) → metres.  Extra trailing columns are ignored."""
    obs = np.asarray(observations, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] < spec.size:
        raise ValueError(f"observations must be (B, {spec.size}) for this spec, got shape {obs.shape}")
    arena = np.asarray(spec.arena_size, dtype=np.float64)
    k = spec.max_visible_fires
    slots = obs[:, BASE_SIZE : BASE_SIZE + FIRE_SLOT_SIZE * k].reshape(len(obs), k, FIRE_SLOT_SIZE)
    velocity = None
    if spec.observe_velocity:
        start = BASE_SIZE + FIRE_SLOT_SIZE * k
        top_speed = spec.step_length / spec.control_period
        velocity = (obs[:, start : start + VELOCITY_SIZE] * 2.0 - 1.0) * top_speed
    role = obs[:, spec.size - ROLE_SIZE] if spec.observe_role else None
    coverage = obs[:, spec.coverage_entries] if spec.observe_coverage else None
    return DecodedObservation(
        position=obs[:, OWN_POSITION] * arena,
        fire_below=obs[:, FIRE_BELOW] > 0.5,
        teammate=obs[:, TEAMMATE_POSITION] * arena,
        fire_known=obs[:, FIRST_FIRE_KNOWN] > 0.5,
        nearest_fire=obs[:, NEAREST_FIRE] * arena,
        fires=slots[:, :, :3] * arena,
        fires_known=slots[:, :, 3] > 0.5,
        velocity=velocity,
        role=role,
        coverage=coverage,
    )


def encode(
    spec: ObservationSpec,
    positions: np.ndarray,
    fire_below: np.ndarray,
    teammates: np.ndarray,
    fires: np.ndarray,
    velocities: np.ndarray | None = None,
    roles: np.ndarray | None = None,
    coverage: np.ndarray | None = None,
) -> np.ndarray:
    """The team's observations (N, ``spec.size``) float32 from, per drone: its position (N, 3),
    fire-below flag (N,), nearest teammate's position (N, 3), the known fires' centres nearest
    first (N, k, 3) with k ≤ ``max_visible_fires`` (k = 0: none known) and, with
    ``observe_velocity``, its velocity (N, 3) m/s, with ``observe_role``, its role (N,)
    in [0, 1] and, with ``observe_coverage``, its sectors' coverage (N, 8 · rings) in [0, 1]
    (:func:`coverage_sectors`).  Positions are clipped into the arena."""
    arena = np.asarray(spec.arena_size, dtype=np.float64)
    n = len(positions)
    obs = np.zeros((n, spec.size), dtype=np.float64)
    # ndarray.clip: the ufunc np.clip calls, without np.clip's dispatch layers.
    obs[:, OWN_POSITION] = (positions / arena).clip(0.0, 1.0)
    obs[:, FIRE_BELOW] = fire_below
    obs[:, TEAMMATE_POSITION] = (teammates / arena).clip(0.0, 1.0)
    known = fires.shape[1] if fires.ndim == 3 else 0
    if known:
        scaled = fires / arena
        obs[:, NEAREST_FIRE] = scaled[:, 0]
        block = np.ones((n, known, FIRE_SLOT_SIZE))  # x, y, z, known flag
        block[:, :, :3] = scaled
        obs[:, BASE_SIZE : BASE_SIZE + FIRE_SLOT_SIZE * known] = block.reshape(n, -1)
    if spec.observe_velocity:
        if velocities is None:
            raise ValueError("this spec observes velocity: pass velocities")
        top_speed = np.asarray(spec.top_speed, dtype=np.float64)
        start = BASE_SIZE + FIRE_SLOT_SIZE * spec.max_visible_fires
        obs[:, start : start + VELOCITY_SIZE] = ((velocities / top_speed + 1.0) / 2.0).clip(0.0, 1.0)
    if spec.observe_coverage:
        if coverage is None:
            raise ValueError("this spec observes coverage: pass coverage")
        obs[:, spec.coverage_entries] = coverage
    if spec.observe_role:
        if roles is None:
            raise ValueError("this spec observes the role: pass roles")
        obs[:, spec.size - ROLE_SIZE] = roles
    return obs.astype(np.float32)


def coverage_sectors(
    positions: np.ndarray, cell_x: np.ndarray, cell_y: np.ndarray, values: np.ndarray, rings: int = 1
) -> np.ndarray:
    """(N, 8 · ``rings``): per drone at ``positions`` (N, ≥2, m), the mean of ``values`` (M,)
    over the cells centred at (``cell_x``, ``cell_y``) (M,) in each 45° sector, counter-clockwise
    from +x, of each ring (within ``COVERAGE_RANGES[0]``, then from there to
    ``COVERAGE_RANGES[1]``), the nearest ring first; 0 where a sector holds no cell."""
    dx = cell_x[None, :] - positions[:, 0:1]
    dy = cell_y[None, :] - positions[:, 1:2]
    squared = dx * dx + dy * dy
    ring = np.searchsorted(np.square(COVERAGE_RANGES[:rings]), squared, side="left")  # rings: beyond
    angle = np.arctan2(dy, dx) % (2 * np.pi)
    sector = np.minimum((angle / (2 * np.pi / COVERAGE_SECTORS)).astype(int), COVERAGE_SECTORS - 1)
    width = COVERAGE_SECTORS * rings
    rows = np.arange(len(positions))[:, None] * width + ring * COVERAGE_SECTORS + sector
    inside = ring < rings
    size = len(positions) * width
    weights = np.broadcast_to(values, inside.shape)[inside]
    total = np.bincount(rows[inside], weights=weights, minlength=size)
    count = np.bincount(rows[inside], minlength=size)
    return (total / np.maximum(count, 1)).reshape(len(positions), width)
