"""Thrust-driven quadrotor with a cascaded controller.

velocity setpoint ─► desired acceleration (P, tilt-limited) ─► thrust vector
  ─► desired attitude (zero yaw) + collective thrust ─► body-rate setpoint
  (geometric attitude error on SO(3)) ─► body torques (rate P + gyroscopic term)
  ─► four rotor thrusts (inverse of the allocation matrix built from the model).

Mass, inertia, rotor positions, thrust axes, yaw coefficients and thrust limits are
read from the compiled MuJoCo model, never from constants, so a new airframe is a
new MJCF file (the contract is in ``uavfire/dynamics/__init__.py``).  The gains are
accelerations and rates (they multiply mass and inertia), so one set flies airframes
of any size; F450 and Crazyflie 2 share them.

The cascade runs as one compiled call per physics step for all drones of a scene, geofence
included (``uavfire/dynamics/cascade.py``, numba); ``backend="python"`` runs the same function
uncompiled, the reference the compiled one reproduces to rounding
(``tests/test_controller_speed.py``).

Fidelity options, each off by default (``QuadrotorParams``): a first-order motor lag,
steady wind with seeded Gauss–Markov gusts acting through the body's linear drag, and
Cheeseman–Bennett ground effect.  The controller knows none of them: it feeds forward
only the still-air drag of its own velocity.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from uavfire.dynamics import cascade
from uavfire.dynamics.base import DroneDynamics
from uavfire.validation import Number, string_hint

ASSETS = Path(__file__).resolve().parent.parent / "assets"
"""``uavfire/assets/``: the MJCF files, shipped as package data."""
ROTORS = ("fl", "fr", "bl", "br")
THRUST_MARGIN = 0.9
"""Share of the rotors' largest collective thrust the velocity loop may ask for; the rest is
left for attitude torques.  Binds only on weak airframes: F450 and Crazyflie 2 ask for at
most 1.57 g (35° tilt while climbing at 4 m/s²) of their 2.1 g and 2.4 g."""
GUST_SEED = 20240
"""Seed of the gust generator when ``reset`` is given no episode generator."""
_NOISE_BLOCK = 1000
"""Physics steps of gust noise drawn at a time (one numpy call instead of one a step)."""
BACKENDS = ("auto", "compiled", "python")
"""``QuadrotorDynamics(backend=…)``: ``"compiled"`` the numba cascade, ``"python"`` the same
``cascade.control_step`` run by the interpreter (the reference; slow), ``"auto"`` the compiled
one where numba is installed."""


@dataclass(frozen=True)
class QuadrotorGains:
    """Controller gains and limits.  Chosen so that the loops are well separated:
    rate loop ~0.04 s, attitude ~0.12 s, velocity ~0.25 s time constants."""

    velocity_gain: float = 4.0
    """1/s: desired acceleration per m/s of velocity error (a 0.25 s velocity loop).
    Measured (``tests/test_physics.py``): from full speed a zero command leaves 0.07 m of
    motion in the second 0.4 s step, 0.80 m in all; at 3/s it would be 0.15 m."""
    max_tilt_deg: float = 35.0
    """Horizontal acceleration is limited to g·tan(max_tilt)."""
    max_vertical_acceleration: float = 4.0
    """m/s^2, either direction."""
    vertical_integral_gain: float = 4.0
    """1/s²: integral action on the vertical velocity error."""
    max_vertical_integral: float = 3.0
    """m/s², clamp on the integral's acceleration (anti-windup)."""
    attitude_gain: float = 8.0
    """rad/s of body-rate setpoint per rad of attitude error."""
    rate_gain: float = 25.0
    """1/s: angular acceleration per rad/s of body-rate error."""
    max_body_rate: float = 6.0
    """rad/s, clip on the body-rate setpoint."""

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            check_number(field.name, getattr(self, field.name), rule=PARAMETER_RULES[field.name])


@dataclass(frozen=True)
class QuadrotorParams:
    """A quadrotor plug-in's parameters (the airframe itself lives in its MJCF)."""

    model_file: str = "f450.xml"
    """MJCF file under ``uavfire/assets/drones/`` (or a path; see ``drone_xml``)."""
    max_horizontal_speed: float = 2.5
    """m/s.  With the 0.4 s control period a full command moves 1.0 m per step, like the
    paper's unit step and above its 0.75-unit movement threshold; a drone at this speed
    stops within one step (the paper's kinematic drones stop at once)."""
    max_vertical_speed: float = 1.0
    """m/s: 0.4 m per step; the team patrols at its spawn altitude."""
    drag_coefficient: float = 0.3
    """N per m/s: linear aerodynamic drag on the body, applied as an external force
    c·(wind − v).  A 450-class frame at 10 m/s sees ~3 N (about 1/5 of its weight)."""
    gains: QuadrotorGains = dataclasses.field(default_factory=QuadrotorGains)
    motor_time_constant: float = 0.0
    """s: first-order lag of each rotor's thrust toward its command; 0 = off (thrust is
    the command at once)."""
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """m/s, world frame: steady wind.  It acts through the linear drag, a force
    ``drag_coefficient × (wind − v)``; the velocity loop has no horizontal integral, so a
    hovering drone drifts downwind at drag·wind / (mass·velocity_gain)."""
    gust_intensity: float = 0.0
    """m/s: standard deviation of first-order Gauss–Markov turbulence added to the wind
    on each axis, independent per drone; 0 = off.  Seeded from the env's episode
    generator (``reset(data, rng)``), else from ``GUST_SEED``."""
    gust_time_constant: float = 1.0
    """s: correlation time of the gusts."""
    ground_effect: bool = False
    """Scale each rotor's thrust by the Cheeseman–Bennett factor 1 / (1 − (R / 4z)²), z the
    rotor's height above the floor (z held ≥ R/2, a gain of at most 4/3).  With the paper's
    0.5 m collision cube a rotor stays ≥ 0.25 m up, so the gain is below 1 % for both
    shipped airframes."""
    rotor_radius: float = 0.0
    """m: propeller radius R for the ground effect; 0 = the radius of the model's
    cylinder geoms ``prop_fl`` … ``prop_br``."""

    def __post_init__(self) -> None:
        for name in ("max_horizontal_speed", "max_vertical_speed", "drag_coefficient"):
            check_number(name, getattr(self, name), rule=PARAMETER_RULES[name])
        for name in ("motor_time_constant", "gust_intensity", "gust_time_constant", "rotor_radius"):
            check_number(name, getattr(self, name), rule=PARAMETER_RULES[name])
        if not isinstance(self.ground_effect, (bool, np.bool_)):
            raise ValueError(f"ground_effect must be true or false, got {self.ground_effect!r}")
        wind = self.wind
        if isinstance(wind, (str, bytes)) or np.ndim(wind) != 1 or len(wind) != 3:
            raise ValueError(f"wind must be a 3-vector (m/s, world frame), got {wind!r}")
        try:
            wind = tuple(float(w) for w in wind)
        except (TypeError, ValueError):
            raise ValueError(f"wind must be a 3-vector of numbers (m/s), got {self.wind!r}") from None
        if not all(math.isfinite(w) for w in wind):
            raise ValueError(f"wind must be finite, got {self.wind!r}")
        for axis, speed in zip("xyz", wind):
            check_number(f"wind[{axis}]", speed, rule=PARAMETER_RULES["wind"])
        object.__setattr__(self, "wind", wind)


PARAMETER_RULES: dict[str, Number] = {
    # QuadrotorParams (and KinematicParams' speeds)
    "max_horizontal_speed": Number(0.0, 50.0, low_open=True),  # m/s
    "max_vertical_speed": Number(0.0, 20.0, low_open=True),  # m/s
    "drag_coefficient": Number(0.0, 100.0),  # N per m/s
    "motor_time_constant": Number(0.0, 10.0),  # s
    "gust_intensity": Number(0.0, 50.0),  # m/s
    "gust_time_constant": Number(0.0, 1000.0, low_open=True),  # s
    "rotor_radius": Number(0.0, 2.0),  # m
    "wind": Number(-50.0, 50.0),  # m/s, each axis
    # QuadrotorGains
    "velocity_gain": Number(0.0, 100.0, low_open=True),  # 1/s
    "max_tilt_deg": Number(0.0, 90.0, low_open=True, high_open=True),  # degrees
    "max_vertical_acceleration": Number(0.0, 100.0, low_open=True),  # m/s²
    "vertical_integral_gain": Number(0.0, 1000.0),  # 1/s²
    "max_vertical_integral": Number(0.0, 100.0),  # m/s²
    "attitude_gain": Number(0.0, 1000.0, low_open=True),  # 1/s
    "rate_gain": Number(0.0, 1000.0, low_open=True),  # 1/s
    "max_body_rate": Number(0.0, 100.0, low_open=True),  # rad/s
}
"""The range of every numeric plug-in parameter (``dynamics_params``): wide enough for any
airframe the contract admits (the defaults sit well inside), narrow enough that a typo such
as 1e300 is refused with the range instead of flying."""


def check_number(name: str, value, positive: bool = False, rule: Number | None = None) -> None:
    """``value`` is a finite number inside ``rule`` (default: ≥ 0, or > 0 when ``positive``),
    else a ValueError naming the range (and, for a string such as ``"1e3"``, how to write it)."""
    rule = rule or Number(0.0, low_open=positive)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number {rule.bounds()}, got {value!r}{string_hint(value)}")
    if not rule.accepts(value):
        raise ValueError(f"{name} must be {rule.bounds()}, got {value!r}")


class QuadrotorDynamics(DroneDynamics):
    """Cascaded velocity controller over a four-rotor thrust-driven free body."""

    def __init__(
        self, params: QuadrotorParams | None = None, name: str = "f450", backend: str = "auto"
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if backend == "compiled" and not cascade.NUMBA:
            raise ValueError("backend 'compiled' needs numba (pip install numba), or use backend='python'")
        self.backend = "python" if backend == "python" or not cascade.NUMBA else "compiled"
        self.name = name
        self.params = params or QuadrotorParams()
        self.mjcf_path = ASSETS / "drones" / self.params.model_file
        self.max_horizontal_speed = self.params.max_horizontal_speed
        self.max_vertical_speed = self.params.max_vertical_speed
        self.velocity_time_constant = 1.0 / self.params.gains.velocity_gain
        self.max_vertical_acceleration = self.params.gains.max_vertical_acceleration
        self._wind_is_known = False
        self._bound = False

    # ---------------------------------------------------------------- binding
    def bind(self, model: mujoco.MjModel, prefixes: list[str], root_joints: list[int]) -> None:
        gravity = -float(model.opt.gravity[2])
        if gravity <= 0:
            raise ValueError("the quadrotor controller needs gravity along -z")
        self.gravity = gravity
        self.body_ids = np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{p}drone") for p in prefixes]
        )
        qpos = np.array([model.jnt_qposadr[j] for j in root_joints])
        qvel = np.array([model.jnt_dofadr[j] for j in root_joints])
        self.position_index = qpos[:, None] + np.arange(3)
        self.quat_index = qpos[:, None] + 3 + np.arange(4)
        self.linvel_index = qvel[:, None] + np.arange(3)
        self.angvel_index = qvel[:, None] + 3 + np.arange(3)
        self.actuator_index = np.array(
            [
                [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{p}thrust_{r}") for r in ROTORS]
                for p in prefixes
            ]
        )
        if (self.actuator_index < 0).any() or (self.body_ids < 0).any():
            raise ValueError(f"drone model {self.mjcf_path.name} lacks a body 'drone' or thrust_* actuators")
        self.mass = model.body_subtreemass[self.body_ids].copy()
        inertia = []
        allocation_inverse = []
        for body, actuators in zip(self.body_ids, self.actuator_index):
            frame = np.zeros(9)
            mujoco.mju_quat2Mat(frame, model.body_iquat[body])
            frame = frame.reshape(3, 3)
            inertia.append(frame @ np.diag(model.body_inertia[body]) @ frame.T)
            allocation_inverse.append(np.linalg.inv(self._allocation(model, body, actuators)))
        self.inertia = np.array(inertia)
        self.allocation_inverse = np.array(allocation_inverse)
        self.thrust_range = model.actuator_ctrlrange[self.actuator_index]  # (N, 4, 2)
        self._thrust_low = self.thrust_range[..., 0].copy()
        self._thrust_high = self.thrust_range[..., 1].copy()
        self._count = len(self.body_ids)
        self._qpos_adr = [int(a) for a in qpos]
        self._qvel_adr = [int(a) for a in qvel]
        self._body_list = [int(b) for b in self.body_ids]
        self._mass_list = [float(m) for m in self.mass]
        # Largest collective thrust (all rotors at the top of their range, along body z).
        self.max_collective_thrust = np.einsum(
            "nj,nj->n", np.array([np.linalg.inv(a)[0] for a in self.allocation_inverse]), self._thrust_high
        )
        self._thrust_cap = [float(THRUST_MARGIN * t) for t in self.max_collective_thrust]
        # What the thrust cap leaves, per unit mass: climbing, and level flight's horizontal
        # push.  The tilt and vertical gains limit F450 and Crazyflie 2 well before it.
        spare = np.array(self._thrust_cap) / self.mass
        if np.any(spare <= gravity):
            raise ValueError(
                f"drone model {self.mjcf_path.name}: the rotors cannot hold it up with a "
                f"{1 - THRUST_MARGIN:.0%} margin for attitude control"
            )
        tan_tilt = float(np.tan(np.radians(self.params.gains.max_tilt_deg)))
        level = float(np.sqrt(spare.min() ** 2 - gravity**2))
        self._tan_tilt = min(tan_tilt, level / gravity)
        self.max_horizontal_acceleration = gravity * self._tan_tilt
        self.max_vertical_acceleration = min(
            self.params.gains.max_vertical_acceleration, float(spare.min() - gravity)
        )
        self._vertical_limit = self.max_vertical_acceleration
        self._timestep = float(model.opt.timestep)
        self._bind_fidelity(model, prefixes)
        self._pack_kernel()
        self._bound = True

    def _bind_fidelity(self, model: mujoco.MjModel, prefixes: list[str]) -> None:
        """State and constants of the optional motor lag, wind, gusts and ground effect."""
        params = self.params
        dt = self._timestep
        self._lag_on = params.motor_time_constant > 0
        self._lag_alpha = 1.0 - math.exp(-dt / params.motor_time_constant) if self._lag_on else 1.0
        self._gust_on = params.gust_intensity > 0
        self._wind_on = any(w != 0 for w in params.wind) or self._gust_on
        self._gust_decay = math.exp(-dt / params.gust_time_constant)
        self._gust_drive = params.gust_intensity * math.sqrt(1.0 - self._gust_decay**2)
        self._gust_rng = np.random.default_rng(GUST_SEED)
        self._noise_at = 0
        self._ground_on = bool(params.ground_effect)
        if not self._ground_on:
            return
        # Per rotor: position in the body frame, and the body wrench (force, torque about the
        # COM) of one newton of thrust, as in the allocation matrix.
        self._rotor_local = []
        self._rotor_wrench = []
        radii = []
        for prefix, body, actuators in zip(prefixes, self.body_ids, self.actuator_index):
            local, wrench = [], []
            for rotor, actuator in zip(ROTORS, actuators):
                force, torque = self._unit_wrench(model, body, actuator)
                local.append(model.site_pos[model.actuator_trnid[actuator, 0]].tolist())
                wrench.append([*force.tolist(), *torque.tolist()])
                prop = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{prefix}prop_{rotor}")
                if prop >= 0 and model.geom_type[prop] == mujoco.mjtGeom.mjGEOM_CYLINDER:
                    radii.append(float(model.geom_size[prop, 0]))
            self._rotor_local.append(local)
            self._rotor_wrench.append(wrench)
        radius = params.rotor_radius
        if radius == 0:
            if len(radii) != 4 * self._count:
                raise ValueError(
                    f"ground_effect needs the rotor radius: {self.mjcf_path.name} has no cylinder geoms "
                    "prop_fl … prop_br; set dynamics_params rotor_radius (m)"
                )
            radius = radii[0]
        self._rotor_radius = float(radius)

    def _pack_kernel(self) -> None:
        """The cascade's arrays (layouts in ``uavfire/dynamics/cascade.py``)."""
        count, params, gains = self._count, self.params, self.params.gains
        index = np.zeros((count, cascade.INDEX_COLUMNS), dtype=np.int64)
        index[:, cascade.I_QPOS] = self._qpos_adr
        index[:, cascade.I_QVEL] = self._qvel_adr
        index[:, cascade.I_BODY] = self._body_list
        index[:, cascade.I_ACT : cascade.I_ACT + 4] = self.actuator_index
        const = np.zeros((count, cascade.CONST_COLUMNS))
        const[:, cascade.C_MASS] = self._mass_list
        const[:, cascade.C_CAP] = self._thrust_cap
        const[:, cascade.C_INERTIA : cascade.C_INERTIA + 9] = self.inertia.reshape(count, 9)
        const[:, cascade.C_MIXER : cascade.C_MIXER + 16] = self.allocation_inverse.reshape(count, 16)
        const[:, cascade.C_LOW : cascade.C_LOW + 4] = self._thrust_low
        const[:, cascade.C_HIGH : cascade.C_HIGH + 4] = self._thrust_high
        if self._ground_on:
            const[:, cascade.C_ROTOR_POS : cascade.C_ROTOR_POS + 12] = np.reshape(
                self._rotor_local, (count, 12)
            )
            wrench = np.reshape(self._rotor_wrench, (count, 24))
            const[:, cascade.C_ROTOR_WRENCH : cascade.C_ROTOR_WRENCH + 24] = wrench
        values = np.zeros(cascade.GAIN_COUNT)
        values[: cascade.G_DT] = (
            self.gravity,
            gains.velocity_gain,
            self.gravity * self._tan_tilt,
            self._vertical_limit,
            -0.5 * gains.attitude_gain,
            gains.max_body_rate,
            gains.rate_gain,
            params.drag_coefficient,
            gains.vertical_integral_gain,
            gains.max_vertical_integral,
        )
        values[cascade.G_DT] = self._timestep
        values[cascade.G_LAG_ALPHA] = self._lag_alpha
        values[cascade.G_WIND : cascade.G_WIND + 3] = params.wind
        values[cascade.G_KNOWN_WIND : cascade.G_KNOWN_WIND + 3] = self._known_wind or 0.0
        values[cascade.G_GUST_DECAY] = self._gust_decay
        values[cascade.G_GUST_DRIVE] = self._gust_drive
        values[cascade.G_ROTOR_RADIUS] = self._rotor_radius if self._ground_on else 0.0
        # The geofence's constants, as DroneDynamics.fence computes them each call.
        values[cascade.G_FENCE_GAIN] = 0.5 / self.velocity_time_constant
        values[cascade.G_FENCE_LAG] = self.velocity_time_constant
        values[cascade.G_BRAKING : cascade.G_BRAKING + 3] = self.braking_acceleration
        values[cascade.G_GUARD_LAG] = self.GUARD_LAG
        values[cascade.G_GUARD_ACCEL : cascade.G_GUARD_ACCEL + 3] = self.guard_acceleration
        values[cascade.G_FLOOR_BAND] = self.FLOOR_BAND
        values[cascade.G_FLOOR_TAN] = math.tan(math.radians(self.FLOOR_TILT_DEG))
        values[cascade.G_MIN_COLLECTIVE] = self.MIN_COLLECTIVE
        self._kernel_index, self._kernel_const, self._kernel_gains = index, const, values
        flags = 0
        for on, bit in (
            (self._lag_on, cascade.LAG),
            (self._wind_on, cascade.WIND),
            (self._gust_on, cascade.GUST),
            (self._ground_on, cascade.GROUND),
            (self._known_wind is not None, cascade.KNOWN_WIND),
        ):
            flags |= bit if on else 0
        self._kernel_flags = flags
        self._kernel_state = np.zeros((count, cascade.STATE_COLUMNS))
        self._kernel_state[:, cascade.S_ROTOR : cascade.S_ROTOR + 4] = self.hover_thrust()
        self._noise_block = cascade.empty_noise(count)
        self._no_fence = np.zeros((2, 3))
        self._views: tuple | None = None
        self._kernel = self._cascade()

    def _cascade(self):
        """The cascade this plug-in runs: compiled, or ``cascade.control_step`` itself."""
        return cascade.kernel() if self.backend == "compiled" else cascade.control_step

    @staticmethod
    def _unit_wrench(model: mujoco.MjModel, body: int, actuator: int) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame force and torque about the COM of one newton of this rotor's command."""
        site = model.actuator_trnid[actuator, 0]
        if model.site_bodyid[site] != body:
            raise ValueError("rotor sites must be direct children of the drone body")
        axis = np.zeros(9)
        mujoco.mju_quat2Mat(axis, model.site_quat[site])
        thrust_axis = axis.reshape(3, 3)[:, 2]
        arm = model.site_pos[site] - model.body_ipos[body]
        gear = model.actuator_gear[actuator]
        force = thrust_axis * gear[2]
        return force, np.cross(arm, force) + thrust_axis * gear[5]

    @classmethod
    def _allocation(cls, model: mujoco.MjModel, body: int, actuators: np.ndarray) -> np.ndarray:
        """4x4 map from rotor thrusts to (collective thrust, roll, pitch, yaw torque), body frame."""
        columns = []
        for actuator in actuators:
            force, torque = cls._unit_wrench(model, body, actuator)
            columns.append([force[2], *torque])
        return np.array(columns).T

    # ---------------------------------------------------------------- control
    def reset(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> None:
        data.xfrc_applied[self.body_ids] = 0.0
        state = self._kernel_state
        state[:] = 0.0
        state[:, cascade.S_ROTOR : cascade.S_ROTOR + 4] = self.hover_thrust()
        if self._gust_on:
            if rng is not None:
                # A child stream: the episode's generator is not advanced, so turning gusts on
                # changes nothing else in the episode (spawns, fires, random crashes).
                self._gust_rng = rng.spawn(1)[0]
            sigma = self.params.gust_intensity
            gust = sigma * self._gust_rng.standard_normal((self._count, 3))
            state[:, cascade.S_GUST : cascade.S_GUST + 3] = gust
            self._noise_at = 0
            self._noise_block = cascade.empty_noise(self._count)

    def hover_thrust(self) -> np.ndarray:
        """Per-rotor thrust (N, 4) that holds each drone level and still."""
        wrench = np.zeros((len(self.mass), 4))
        wrench[:, 0] = self.mass * self.gravity
        return np.einsum("nij,nj->ni", self.allocation_inverse, wrench)

    def set_wind(self, wind: tuple[float, float, float], known: bool = False) -> None:
        """Replace the steady wind (m/s, world frame; checked as the ``wind`` parameter) from
        the next physics step on: a scenario's wind, drawn per episode (``uavfire.task``).
        ``known``: the autopilot knows it and feeds its drag forward (``Scenario.wind_known``),
        so a hovering drone holds its place; otherwise it is a disturbance, as the ``wind``
        parameter is."""
        self.params = dataclasses.replace(self.params, wind=tuple(wind))
        self._wind_is_known = bool(known)
        if self._bound:
            self._wind_on = any(w != 0 for w in self.params.wind) or self._gust_on
            self._kernel_gains[cascade.G_WIND : cascade.G_WIND + 3] = self.params.wind
            self._kernel_gains[cascade.G_KNOWN_WIND : cascade.G_KNOWN_WIND + 3] = self._known_wind or 0.0
            flags = self._kernel_flags & ~(cascade.WIND | cascade.KNOWN_WIND)
            flags |= cascade.WIND if self._wind_on else 0
            self._kernel_flags = flags | (cascade.KNOWN_WIND if self._known_wind is not None else 0)

    @property
    def _known_wind(self) -> tuple[float, float, float] | None:
        """The steady wind the autopilot feeds forward (``set_wind(..., known=True)``), or None."""
        wind = self.params.wind
        return wind if self._wind_is_known and any(w != 0 for w in wind) else None

    def wind_at(self, index: int) -> tuple[float, float, float]:
        """Air velocity (m/s, world) at drone ``index`` now: the steady wind plus its gust."""
        wx, wy, wz = self.params.wind
        if self._gust_on:
            gx, gy, gz = self._kernel_state[index, cascade.S_GUST : cascade.S_GUST + 3].tolist()
            return wx + gx, wy + gy, wz + gz
        return wx, wy, wz

    def ground_effect_gain(self, height: float) -> float:
        """Cheeseman–Bennett thrust factor 1 / (1 − (R / 4z)²) of a rotor ``height`` m above the
        floor, with z held ≥ R/2 (the formula diverges at z = R/4; the gain stays ≤ 4/3)."""
        return cascade.ground_effect_gain(height, self._rotor_radius)

    def apply(self, data: mujoco.MjData, velocity_setpoints: np.ndarray) -> None:
        self._apply_cascade(data, velocity_setpoints, None)

    def controller(self, data, velocity_setpoints, fence=None, positions=None):
        if fence is not None and type(self).fence is not DroneDynamics.fence:
            # A subclass with its own geofence rule: its setpoints, without the guard.
            return super().controller(data, velocity_setpoints, fence, positions)
        args = self._kernel_args(data, velocity_setpoints, fence)
        if not self._gust_on:
            return functools.partial(self._kernel, *args)

        def gusty() -> None:
            self._kernel(*args[:9], *self._next_noise(), *args[11:])

        return gusty

    def _apply_cascade(self, data: mujoco.MjData, velocity_setpoints: np.ndarray, fence) -> None:
        """One call of the cascade for every drone (and the geofence, if given)."""
        args = self._kernel_args(data, velocity_setpoints, fence)
        if self._gust_on:
            args[9:11] = self._next_noise()
        self._kernel(*args)

    def _kernel_args(self, data: mujoco.MjData, velocity_setpoints: np.ndarray, fence) -> list:
        """The cascade's arguments, checked (the compiled kernel does not check bounds)."""
        views = self._views
        if views is None or views[0] is not data:
            views = self._views = self._kernel_views(data)
        setpoints = np.ascontiguousarray(velocity_setpoints, dtype=np.float64)
        if setpoints.shape != (self._count, 3):
            raise ValueError(f"velocity setpoints must be ({self._count}, 3), got shape {setpoints.shape}")
        flags = self._kernel_flags
        if fence is None:
            fence = self._no_fence
        else:
            flags |= cascade.FENCE
            fence = np.ascontiguousarray(fence, dtype=np.float64)
            if fence.shape != (2, 3):
                raise ValueError(f"fence must be (low, high), each (3,), got shape {fence.shape}")
        return [
            *views[1:],
            setpoints,
            self._kernel_index,
            self._kernel_const,
            self._kernel_gains,
            self._kernel_state,
            self._noise_block,
            0,
            fence,
            flags,
        ]

    def _next_noise(self) -> tuple[np.ndarray, int]:
        """This physics step's gust noise: (block, row), drawn ``_NOISE_BLOCK`` steps at a time."""
        if self._noise_at >= len(self._noise_block):
            self._noise_block = self._gust_rng.standard_normal((_NOISE_BLOCK, self._count * 3))
            self._noise_at = 0
        self._noise_at += 1
        return self._noise_block, self._noise_at - 1

    def __getstate__(self) -> dict:
        # The cached views belong to one MjData's buffers (a copy's would be orphans), and the
        # compiled kernel is looked up again from numba's cache.
        state = dict(self.__dict__)
        state["_views"] = None
        state["_kernel"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.__dict__.get("_bound"):
            self._kernel = self._cascade()

    def _kernel_views(self, data: mujoco.MjData) -> tuple:
        """(data, qpos, qvel, ctrl, xfrc_applied) with a leading scene axis of 1: views of this
        MjData's buffers, which live as long as it does.  The kernel does not check bounds, so
        the arrays are checked here against the bound model's indices once."""
        qpos, qvel, ctrl, xfrc = data.qpos, data.qvel, data.ctrl, data.xfrc_applied
        index = self._kernel_index
        if (
            qpos.shape[0] < index[:, cascade.I_QPOS].max() + 7
            or qvel.shape[0] < index[:, cascade.I_QVEL].max() + 6
            or ctrl.shape[0] <= index[:, cascade.I_ACT :].max()
            or xfrc.shape[0] <= index[:, cascade.I_BODY].max()
        ):
            raise ValueError("this MjData is not of the model the quadrotor controller was bound to")
        return data, qpos[None], qvel[None], ctrl[None], xfrc[None]
