"""Fire state: a fixed-size pool of vertical cylinders, ignition, spread, and the
geometric queries the task needs (distance from a drone's box to fire surfaces).

All queries are vectorised over drones × fires.  Distances are horizontal: fires
are full-height cylinders, so only the x–y plane matters.
"""

from __future__ import annotations

import numpy as np

from uavfire.scenarios import ARENA_SIZE, Scenario


class FireField:
    """Pool of ``pool_size`` fire slots; ``lit`` marks the burning ones."""

    def __init__(self, pool_size: int, radius: float) -> None:
        self.pool_size = pool_size
        self.radius = radius
        self.centres = np.zeros((pool_size, 2))
        self.lit = np.zeros(pool_size, dtype=bool)

    def ignite_layout(self, centres: np.ndarray) -> None:
        """Reset the pool to exactly the fires in ``centres`` (k, 2)."""
        if len(centres) > self.pool_size:
            raise ValueError(f"the layout needs {len(centres)} fires but fire_pool_size is {self.pool_size}")
        self.centres[:] = 0.0
        self.lit[:] = False
        self.centres[: len(centres)] = centres
        self.lit[: len(centres)] = True

    @property
    def count(self) -> int:
        return int(self.lit.sum())

    def lit_centres(self) -> np.ndarray:
        return self.centres[self.lit]

    def spread(
        self,
        scenario: Scenario,
        rng: np.random.Generator,
        keep_clear: np.ndarray,
        clearance: float,
    ) -> int:
        """One step of the spreading rule (scenario 2).  Returns fires ignited.

        Each lit fire, with ``spread_probability``, proposes a new centre uniform in
        the disk of ``spread_radius`` around itself.  The proposal is kept only if it
        is ``spread_min_separation`` from every fire, fully inside the arena, ``clearance``
        from every point of ``keep_clear`` (the drones: a fire that lights on top of
        a drone would be an unavoidable crash), and a free pool slot exists.
        """
        if scenario.spread_probability <= 0.0:
            return 0
        parents = np.flatnonzero(self.lit)
        fires = rng.uniform(size=len(parents)) < scenario.spread_probability
        ignited = 0
        width, depth, _ = ARENA_SIZE
        for parent in parents[fires]:
            distance = scenario.spread_radius * np.sqrt(rng.uniform())
            angle = rng.uniform(0.0, 2.0 * np.pi)
            candidate = self.centres[parent] + distance * np.array([np.cos(angle), np.sin(angle)])
            free = np.flatnonzero(~self.lit)
            inside = (
                self.radius <= candidate[0] <= width - self.radius
                and self.radius <= candidate[1] <= depth - self.radius
            )
            if not inside or len(free) == 0:
                continue
            if np.min(np.linalg.norm(self.lit_centres() - candidate, axis=1)) < (
                scenario.spread_min_separation
            ):
                continue
            if (
                len(keep_clear)
                and np.min(np.linalg.norm(keep_clear - candidate, axis=1)) < clearance + self.radius
            ):
                continue
            self.centres[free[0]] = candidate
            self.lit[free[0]] = True
            ignited += 1
        return ignited

    def surface_distances(self, points: np.ndarray, half_extent: float) -> np.ndarray:
        """Horizontal distance (N, pool) from axis-aligned squares of half-size
        ``half_extent`` centred at ``points`` (N, ≥2) to each fire's surface;
        ``inf`` for unlit slots, negative when overlapping.

        Computed per axis (the same floats as ``np.linalg.norm`` over the (x, y) gap, without
        its strided two-element sums)."""
        gap_x = np.maximum(np.abs(points[:, 0:1] - self.centres[:, 0]) - half_extent, 0.0)
        gap_y = np.maximum(np.abs(points[:, 1:2] - self.centres[:, 1]) - half_extent, 0.0)
        return np.where(self.lit, np.sqrt(gap_x * gap_x + gap_y * gap_y) - self.radius, np.inf)
