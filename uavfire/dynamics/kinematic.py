"""The paper's drone: it moves at its commanded velocity at once.

Still a MuJoCo free body (the F450's MJCF by default), so its ``collision_box`` meets fires,
walls and floor as MuJoCo contacts exactly as a quadrotor's does.  Before every physics
step ``apply`` writes the (fenced) setpoint into the free joint's linear velocity, zeroes
its angular velocity, levels its attitude and cancels gravity with an external force on
every body of the drone (each body's own weight at its own centre of mass).  With no net
force the integrator then moves the body by exactly setpoint × timestep per physics step:
a full command moves top_speed × control_period per control step (1.0 m at 2.5 m/s and
0.4 s, to rounding, ~1e-13 m), and a zero command stops it at once.  Its rotors' controls
stay at zero.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from uavfire.dynamics.base import DroneDynamics
from uavfire.dynamics.quadrotor import ASSETS, PARAMETER_RULES, ROTORS, check_number

LEVEL = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class KinematicParams:
    """The kinematic plug-in's parameters."""

    model_file: str = "f450.xml"
    """MJCF under ``uavfire/assets/drones/``: only its collision box, mass and looks matter."""
    max_horizontal_speed: float = 2.5
    """m/s, as the F450 plug-in: a full command moves 1.0 m per 0.4 s step (the paper's unit)."""
    max_vertical_speed: float = 1.0
    """m/s, as the F450 plug-in."""

    def __post_init__(self) -> None:
        for name in ("max_horizontal_speed", "max_vertical_speed"):
            check_number(name, getattr(self, name), rule=PARAMETER_RULES[name])


def kinematic_param_names() -> set[str]:
    return {f.name for f in dataclasses.fields(KinematicParams)}


class KinematicDynamics(DroneDynamics):
    """Velocity setpoints applied directly: no lag, no acceleration limit, no tilt."""

    VELOCITY_TIME_CONSTANT = 1e-3
    """s: ~0 (the velocity is the setpoint within the physics step), positive so that the
    stopping-distance formulas stay finite."""

    def __init__(self, params: KinematicParams | None = None, name: str = "kinematic") -> None:
        self.name = name
        self.params = params or KinematicParams()
        self.mjcf_path: Path = ASSETS / "drones" / self.params.model_file
        self.max_horizontal_speed = self.params.max_horizontal_speed
        self.max_vertical_speed = self.params.max_vertical_speed
        self.velocity_time_constant = self.VELOCITY_TIME_CONSTANT

    def bind(self, model: mujoco.MjModel, prefixes: list[str], root_joints: list[int]) -> None:
        self.gravity = -float(model.opt.gravity[2])
        self._timestep = float(model.opt.timestep)
        # Reaching the top speed takes one physics step.
        self.max_horizontal_acceleration = self.max_horizontal_speed / self._timestep
        self.max_vertical_acceleration = self.max_vertical_speed / self._timestep
        self.body_ids = np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{p}drone") for p in prefixes]
        )
        if (self.body_ids < 0).any():
            raise ValueError(f"drone model {self.mjcf_path.name} lacks a body 'drone'")
        qpos = np.array([model.jnt_qposadr[j] for j in root_joints])
        qvel = np.array([model.jnt_dofadr[j] for j in root_joints])
        self._linvel_index = qvel[:, None] + np.arange(3)
        self._angvel_index = qvel[:, None] + 3 + np.arange(3)
        self._quat_index = qpos[:, None] + 3 + np.arange(4)
        # Every body of each drone (the free-jointed frame and all below it) and its weight.
        roots = {int(model.jnt_bodyid[j]) for j in root_joints}
        self._weighed_bodies = np.array([b for b in range(model.nbody) if int(model.body_rootid[b]) in roots])
        self._weights = model.body_mass[self._weighed_bodies] * self.gravity
        self.mass = model.body_subtreemass[[int(model.jnt_bodyid[j]) for j in root_joints]].copy()
        thrust = [
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{p}thrust_{r}") for r in ROTORS]
            for p in prefixes
        ]
        found = np.array(thrust)
        self.actuator_index = found if (found >= 0).all() else np.zeros((len(prefixes), 0), dtype=int)

    def reset(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> None:
        data.xfrc_applied[self._weighed_bodies] = 0.0
        data.xfrc_applied[self._weighed_bodies, 2] = self._weights

    def hover_thrust(self) -> np.ndarray:
        """Zero: the rotors never push; gravity is cancelled by an external force."""
        return np.zeros(self.actuator_index.shape)

    def apply(self, data: mujoco.MjData, velocity_setpoints: np.ndarray) -> None:
        data.qvel[self._linvel_index] = velocity_setpoints
        data.qvel[self._angvel_index] = 0.0
        data.qpos[self._quat_index] = LEVEL
        data.xfrc_applied[self._weighed_bodies, 2] = self._weights

    def fence(self, positions: np.ndarray, setpoints: np.ndarray, low: np.ndarray, high: np.ndarray):
        """Setpoints capped so that the next physics step ends on the fence at the latest: the
        velocity is the setpoint within that step, so no braking distance is needed (the
        lag-and-braking profile of ``DroneDynamics.fence`` would overshoot here)."""
        dt = self._timestep
        up = np.maximum(high - positions, 0.0) / dt
        down = np.maximum(positions - low, 0.0) / dt
        return np.minimum(np.maximum(setpoints, -down), up)
