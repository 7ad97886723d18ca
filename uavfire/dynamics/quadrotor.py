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
included (``uavfire/dynamics/cascade.py``, numba); ``backend="python"`` keeps the scalar
per-drone Python path it reproduces to rounding (``tests/test_controller_speed.py``).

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
"""``QuadrotorDynamics(backend=…)``: ``"compiled"`` the numba cascade, ``"python"`` the scalar
per-drone reference path, ``"auto"`` the compiled one where numba is installed."""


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
        # Plain-Python copies for the per-step loop in `apply`.
        self._count = len(self.body_ids)
        self._qpos_adr = [int(a) for a in qpos]
        self._qvel_adr = [int(a) for a in qvel]
        self._body_list = [int(b) for b in self.body_ids]
        self._mass_list = [float(m) for m in self.mass]
        self._inertia_list = self.inertia.tolist()
        self._mixer_list = self.allocation_inverse.tolist()
        self._range_list = [(r[:, 0].tolist(), r[:, 1].tolist()) for r in self.thrust_range]
        self._actuator_list = [a.tolist() for a in self.actuator_index]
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
        self._vertical_integral = [0.0] * self._count
        self._bind_fidelity(model, prefixes)
        self._pack_kernel()
        self._bound = True

    def _bind_fidelity(self, model: mujoco.MjModel, prefixes: list[str]) -> None:
        """State and constants of the optional motor lag, wind, gusts and ground effect."""
        params = self.params
        dt = self._timestep
        self._lag_on = params.motor_time_constant > 0
        self._lag_alpha = 1.0 - math.exp(-dt / params.motor_time_constant) if self._lag_on else 1.0
        self._rotor_state = self.hover_thrust().tolist()
        self._gust_on = params.gust_intensity > 0
        self._wind_on = any(w != 0 for w in params.wind) or self._gust_on
        known = getattr(self, "_wind_is_known", False) and any(w != 0 for w in params.wind)
        self._known_wind: tuple[float, float, float] | None = params.wind if known else None
        self._gust_decay = math.exp(-dt / params.gust_time_constant)
        self._gust_drive = params.gust_intensity * math.sqrt(1.0 - self._gust_decay**2)
        self._gust_rng = np.random.default_rng(GUST_SEED)
        self._gust = [[0.0, 0.0, 0.0] for _ in range(self._count)]
        self._noise: list[list[float]] = []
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
        """The compiled cascade's arrays (layouts in ``uavfire/dynamics/cascade.py``)."""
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
        self._kernel = cascade.kernel() if self.backend == "compiled" else None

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
        self._vertical_integral = [0.0] * self._count
        self._rotor_state = self.hover_thrust().tolist()
        state = self._kernel_state
        state[:] = 0.0
        state[:, cascade.S_ROTOR : cascade.S_ROTOR + 4] = self._rotor_state
        if self._gust_on:
            if rng is not None:
                # A child stream: the episode's generator is not advanced, so turning gusts on
                # changes nothing else in the episode (spawns, fires, random crashes).
                self._gust_rng = rng.spawn(1)[0]
            sigma = self.params.gust_intensity
            gust = sigma * self._gust_rng.standard_normal((self._count, 3))
            self._gust = gust.tolist()
            state[:, cascade.S_GUST : cascade.S_GUST + 3] = gust
            self._noise, self._noise_at = [], 0
            self._noise_block = cascade.empty_noise(self._count)

    def hover_thrust(self) -> np.ndarray:
        """Per-rotor thrust (N, 4) that holds each drone level and still."""
        wrench = np.zeros((len(self.mass), 4))
        wrench[:, 0] = self.mass * self.gravity
        return np.einsum("nij,nj->ni", self.allocation_inverse, wrench)

    def _advance_gusts(self) -> None:
        """One physics step of the Gauss–Markov gusts: g ← a·g + σ·√(1 − a²)·n."""
        if self._noise_at >= len(self._noise):
            self._noise = self._gust_rng.standard_normal((_NOISE_BLOCK, self._count * 3)).tolist()
            self._noise_at = 0
        noise = self._noise[self._noise_at]
        self._noise_at += 1
        a, b = self._gust_decay, self._gust_drive
        for i, gust in enumerate(self._gust):
            gust[0] = a * gust[0] + b * noise[3 * i]
            gust[1] = a * gust[1] + b * noise[3 * i + 1]
            gust[2] = a * gust[2] + b * noise[3 * i + 2]

    def set_wind(self, wind: tuple[float, float, float], known: bool = False) -> None:
        """Replace the steady wind (m/s, world frame; checked as the ``wind`` parameter) from
        the next physics step on: a scenario's wind, drawn per episode (``uavfire.task``).
        ``known``: the autopilot knows it and feeds its drag forward (``Scenario.wind_known``),
        so a hovering drone holds its place; otherwise it is a disturbance, as the ``wind``
        parameter is."""
        self.params = dataclasses.replace(self.params, wind=tuple(wind))
        self._wind_is_known = bool(known)
        self._known_wind = self.params.wind if known and any(w != 0 for w in self.params.wind) else None
        if self._bound:
            self._wind_on = any(w != 0 for w in self.params.wind) or self._gust_on
            self._kernel_gains[cascade.G_WIND : cascade.G_WIND + 3] = self.params.wind
            self._kernel_gains[cascade.G_KNOWN_WIND : cascade.G_KNOWN_WIND + 3] = self._known_wind or 0.0
            flags = self._kernel_flags & ~(cascade.WIND | cascade.KNOWN_WIND)
            flags |= cascade.WIND if self._wind_on else 0
            self._kernel_flags = flags | (cascade.KNOWN_WIND if self._known_wind is not None else 0)

    def wind_at(self, index: int) -> tuple[float, float, float]:
        """Air velocity (m/s, world) at drone ``index`` now: the steady wind plus its gust."""
        wx, wy, wz = self.params.wind
        if self._gust_on:
            if self.backend == "compiled":
                gx, gy, gz = self._kernel_state[index, cascade.S_GUST : cascade.S_GUST + 3].tolist()
            else:
                gx, gy, gz = self._gust[index]
            return wx + gx, wy + gy, wz + gz
        return wx, wy, wz

    def ground_effect_gain(self, height: float) -> float:
        """Cheeseman–Bennett thrust factor 1 / (1 − (R / 4z)²) of a rotor ``height`` m above the
        floor, with z held ≥ R/2 (the formula diverges at z = R/4; the gain stays ≤ 4/3)."""
        radius = self._rotor_radius
        ratio = radius / (4.0 * max(height, 0.5 * radius))
        return 1.0 / (1.0 - ratio * ratio)

    def _ground_wrench(self, i: int, pz: float, r20: float, r21: float, r22: float, thrusts: list[float]):
        """Body-frame (force, torque about the COM) of drone ``i``'s ground-effect extra thrust."""
        total = [0.0] * 6
        for (sx, sy, sz), wrench, thrust in zip(self._rotor_local[i], self._rotor_wrench[i], thrusts):
            extra = (self.ground_effect_gain(pz + r20 * sx + r21 * sy + r22 * sz) - 1.0) * thrust
            for k in range(6):
                total[k] += extra * wrench[k]
        return total

    def apply(self, data: mujoco.MjData, velocity_setpoints: np.ndarray) -> None:
        if self.backend == "compiled":
            self._apply_compiled(data, velocity_setpoints, None)
        else:
            self._apply_scalar(data, velocity_setpoints)

    def controller(self, data, velocity_setpoints, fence=None, positions=None):
        if fence is not None and type(self).fence is not DroneDynamics.fence:
            # A subclass with its own geofence rule: its setpoints, without the guard.
            return super().controller(data, velocity_setpoints, fence, positions)
        if self.backend != "compiled":
            # The scalar reference path: the numpy fence on the setpoints, then the cascade
            # with the rest of the fence law (guard, floor band, mixer).
            if fence is None:
                return functools.partial(self._apply_scalar, data, velocity_setpoints)
            if positions is None:
                raise ValueError("a geofence needs the drones' positions")
            low, high = fence[0], fence[1]

            def fenced() -> None:
                limited = self.fence(positions(), velocity_setpoints, low, high)
                self._apply_scalar(data, limited, (low, high))

            return fenced
        args = self._kernel_args(data, velocity_setpoints, fence)
        if not self._gust_on:
            return functools.partial(self._kernel, *args)

        def gusty() -> None:
            self._kernel(*args[:9], *self._next_noise(), *args[11:])

        return gusty

    def _apply_compiled(self, data: mujoco.MjData, velocity_setpoints: np.ndarray, fence) -> None:
        """One call of the compiled cascade for every drone (and the geofence, if given)."""
        args = self._kernel_args(data, velocity_setpoints, fence)
        if self._gust_on:
            args[9:11] = self._next_noise()
        self._kernel(*args)

    def _kernel_args(self, data: mujoco.MjData, velocity_setpoints: np.ndarray, fence) -> list:
        """The compiled cascade's arguments, checked (the kernel does not check bounds)."""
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
        if self.__dict__.get("_bound") and self.backend == "compiled":
            self._kernel = cascade.kernel()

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

    def _apply_scalar(self, data: mujoco.MjData, velocity_setpoints: np.ndarray, fence=None) -> None:
        """The reference path: the cascade in scalar Python, drone by drone (numpy's per-call
        overhead, ~1 µs a call, would dominate a numpy version at a handful of drones).
        ``fence`` = (low, high): the setpoints are already fenced; the rest of the law (the
        guard, the floor band, the roll-and-pitch-first mixer) acts here."""
        gains = self.params.gains
        g = self.gravity
        kv = gains.velocity_gain
        tilt_limit = g * self._tan_tilt
        az_limit = self._vertical_limit
        k_att = -0.5 * gains.attitude_gain
        rate_clip = gains.max_body_rate
        k_rate = gains.rate_gain
        drag_c = self.params.drag_coefficient
        ki = gains.vertical_integral_gain
        integral_limit = gains.max_vertical_integral
        dt = self._timestep
        qpos, qvel, ctrl, xfrc = data.qpos, data.qvel, data.ctrl, data.xfrc_applied
        setpoints = velocity_setpoints.tolist()
        fence_on = fence is not None
        if fence_on:
            (lox, loy, loz), (hix, hiy, hiz) = np.asarray(fence[0]).tolist(), np.asarray(fence[1]).tolist()
            guard_x, guard_y, guard_z = self.guard_acceleration.tolist()
            guard_lag = self.GUARD_LAG
            band = self.FLOOR_BAND
            floor_tan = math.tan(math.radians(self.FLOOR_TILT_DEG))
            min_collective = self.MIN_COLLECTIVE
        if self._gust_on:
            self._advance_gusts()
        known = self._known_wind
        for i in range(self._count):
            qw, qx, qy, qz = qpos[self._qpos_adr[i] + 3 : self._qpos_adr[i] + 7].tolist()
            vx, vy, vz, wx, wy, wz = qvel[self._qvel_adr[i] : self._qvel_adr[i] + 6].tolist()
            n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw, qx, qy, qz = qw * n, qx * n, qy * n, qz * n
            # Body→world rotation R.
            r00 = 1 - 2 * (qy * qy + qz * qz)
            r01 = 2 * (qx * qy - qw * qz)
            r02 = 2 * (qx * qz + qw * qy)
            r10 = 2 * (qx * qy + qw * qz)
            r11 = 1 - 2 * (qx * qx + qz * qz)
            r12 = 2 * (qy * qz - qw * qx)
            r20 = 2 * (qx * qz - qw * qy)
            r21 = 2 * (qy * qz + qw * qx)
            r22 = 1 - 2 * (qx * qx + qy * qy)

            # Linear drag on the body (external force at the COM, world frame).  The controller
            # feeds forward the still-air part −c·v, and c·w of a known wind (set_wind); an
            # unknown wind's c·w is a disturbance.
            dx, dy, dz = -drag_c * vx, -drag_c * vy, -drag_c * vz
            if self._wind_on:
                ux, uy, uz = self.wind_at(i)
                xfrc[self._body_list[i], 0:3] = (dx + drag_c * ux, dy + drag_c * uy, dz + drag_c * uz)
            else:
                xfrc[self._body_list[i], 0:3] = (dx, dy, dz)
            if known is not None:
                dx, dy, dz = dx + drag_c * known[0], dy + drag_c * known[1], dz + drag_c * known[2]

            # Velocity loop → desired acceleration, tilt-limited; thrust vector f.
            sx, sy, sz = setpoints[i]
            bx = by = bz = 0.0
            height = band_height = self.FLOOR_BAND
            tilt_cap = tilt_limit
            if fence_on:
                # The guard: brake where the measured velocity would carry the drone past the
                # fence line (DroneDynamics.GUARD_LAG and guard_acceleration).
                px, py, pz = qpos[self._qpos_adr[i] : self._qpos_adr[i] + 3].tolist()
                bx = cascade._guard(px, vx, lox, hix, guard_x, tilt_limit, guard_lag)
                by = cascade._guard(py, vy, loy, hiy, guard_y, tilt_limit, guard_lag)
                bz = cascade._guard(pz, vz, loz, hiz, guard_z, az_limit, guard_lag)
                height, band_height = pz - loz, band
            # Vertical: P plus a clamped integral (autopilots carry one): while the attitude
            # lags a hard horizontal reversal the collective loses lift, and a P loop alone
            # let the drone sink 3.6 m over 60 steps of full back-and-forth commands.
            integral = self._vertical_integral[i] + ki * (sz - vz) * dt
            integral = min(max(integral, -integral_limit), integral_limit)
            if bz != 0.0 and bz * integral < 0.0:
                integral = 0.0  # the integral never pushes toward the face the guard brakes from
            self._vertical_integral[i] = integral
            ax, ay, az = kv * (sx - vx), kv * (sy - vy), kv * (sz - vz) + integral
            if bz > 0.0:
                az = max(az, bz)
            elif bz < 0.0:
                az = min(az, bz)
            az = min(max(az, -az_limit), az_limit)
            if height < band_height:
                # The floor band: the desired tilt narrows toward FLOOR_TILT_DEG, whatever az is.
                tan_tilt = floor_tan + (tilt_limit / g - floor_tan) * max(height, 0.0) / band_height
                tilt_cap = min(tilt_limit, tan_tilt * (g + az))
            ax, ay = cascade._tilt_limited(ax, ay, bx, by, tilt_cap)
            m = self._mass_list[i]
            fx, fy, fz = m * ax - dx, m * ay - dy, m * (az + g) - dz
            # Thrust-vector limit, vertical first (binds on weak airframes only): past it the
            # collective-first mixer has no torque left and the drone flips.
            cap = self._thrust_cap[i]
            if fx * fx + fy * fy + fz * fz > cap * cap:
                if fz >= cap:
                    fx, fy, fz = 0.0, 0.0, cap
                else:
                    shrink = math.sqrt(cap * cap - fz * fz) / math.hypot(fx, fy)
                    fx, fy = fx * shrink, fy * shrink

            # Collective thrust on the current body z; desired attitude with zero yaw:
            # z_d = f/|f|, y_d = (z_d × e_x)/|·|, x_d = y_d × z_d.
            thrust = fx * r02 + fy * r12 + fz * r22
            n = 1.0 / math.sqrt(fx * fx + fy * fy + fz * fz)
            zx, zy, zz = fx * n, fy * n, fz * n
            n = 1.0 / math.sqrt(zz * zz + zy * zy)
            yy, yz = zz * n, -zy * n
            xx, xy, xz = yy * zz - yz * zy, yz * zx, -yy * zx

            # Geometric attitude error e_R = ½ vee(R_dᵀR − RᵀR_d), with M = R_dᵀR.
            m01 = xx * r01 + xy * r11 + xz * r21
            m02 = xx * r02 + xy * r12 + xz * r22
            m10 = yy * r10 + yz * r20
            m12 = yy * r12 + yz * r22
            m20 = zx * r00 + zy * r10 + zz * r20
            m21 = zx * r01 + zy * r11 + zz * r21
            px = min(max(k_att * (m21 - m12), -rate_clip), rate_clip)
            py = min(max(k_att * (m02 - m20), -rate_clip), rate_clip)
            pz = min(max(k_att * (m10 - m01), -rate_clip), rate_clip)

            # Rate loop → torques τ = J·k_ω(ω_d − ω) + ω × Jω.
            (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = self._inertia_list[i]
            ex, ey, ez = k_rate * (px - wx), k_rate * (py - wy), k_rate * (pz - wz)
            hx = j00 * wx + j01 * wy + j02 * wz
            hy = j10 * wx + j11 * wy + j12 * wz
            hz = j20 * wx + j21 * wy + j22 * wz
            tx = j00 * ex + j01 * ey + j02 * ez + wy * hz - wz * hy
            ty = j10 * ex + j11 * ey + j12 * ez + wz * hx - wx * hz
            tz = j20 * ex + j21 * ey + j22 * ez + wx * hy - wy * hx

            # Mixer: rotor thrusts = A⁻¹ (T, τ).  Where a rotor would leave its range the
            # torque part is scaled down (collective thrust first, as autopilots desaturate):
            # clipping each rotor alone drops the collective during hard manoeuvres, and the
            # drone sank up to 2 m/s through its vertical setpoint.
            # Under the fence roll and pitch come first and yaw gets what is left, and the
            # collective rises (up to MIN_COLLECTIVE of the weight) until the roll and pitch
            # torque fits: at a near-zero collective a swinging drone has no torque and tumbles.
            low, high = self._range_list[i]
            if fence_on:
                floor_thrust = 0.0
                for row, lo in zip(self._mixer_list[i], low):
                    floor_thrust = max(floor_thrust, (lo - (row[1] * tx + row[2] * ty)) / row[0])
                thrust = max(thrust, min(floor_thrust, min_collective * m * g))
            scale = 1.0
            parts = []
            for row, lo, hi in zip(self._mixer_list[i], low, high):
                base = min(max(row[0] * thrust, lo), hi)
                torque = row[1] * tx + row[2] * ty
                if not fence_on:
                    torque += row[3] * tz
                if base + scale * torque > hi:
                    scale = (hi - base) / torque
                elif base + scale * torque < lo:
                    scale = (lo - base) / torque
                parts.append((base, torque))
            commands = [base + scale * torque for base, torque in parts]
            if fence_on:
                yaw_scale = 1.0
                for row, lo, hi, command in zip(self._mixer_list[i], low, high, commands):
                    torque = row[3] * tz
                    if command + yaw_scale * torque > hi:
                        yaw_scale = max((hi - command) / torque, 0.0)
                    elif command + yaw_scale * torque < lo:
                        yaw_scale = max((lo - command) / torque, 0.0)
                commands = [c + yaw_scale * row[3] * tz for c, row in zip(commands, self._mixer_list[i])]
            if self._lag_on:
                # Each rotor's thrust follows its command with a first-order lag.
                state = self._rotor_state[i]
                alpha = self._lag_alpha
                for k in range(4):
                    state[k] += alpha * (commands[k] - state[k])
                commands = list(state)
            if self._ground_on:
                # Extra thrust near the floor: an external wrench, since the actuators' ctrlrange
                # would clip a scaled command.  Body frame, then rotated to the world.
                height = qpos[self._qpos_adr[i] + 2]
                fbx, fby, fbz, tbx, tby, tbz = self._ground_wrench(i, height, r20, r21, r22, commands)
                body = self._body_list[i]
                xfrc[body, 0:3] += (
                    r00 * fbx + r01 * fby + r02 * fbz,
                    r10 * fbx + r11 * fby + r12 * fbz,
                    r20 * fbx + r21 * fby + r22 * fbz,
                )
                xfrc[body, 3:6] = (
                    r00 * tbx + r01 * tby + r02 * tbz,
                    r10 * tbx + r11 * tby + r12 * tbz,
                    r20 * tbx + r21 * tby + r22 * tbz,
                )
            ctrl[self._actuator_list[i]] = commands
