"""The dynamics plug-in seam: a drone model's MJCF, its controller and its parameters.

A plug-in turns the policy's velocity setpoints into actuator commands every
physics step.  Changing the plug-in changes nothing else in the package: the
scene attaches ``mjcf_path`` once per drone, and the environment only calls
``bind`` once, ``reset`` at each episode start and, each policy step, ``controller`` once and
the callable it returns every physics step (by default the geofence, then ``apply``).
"""

from __future__ import annotations

import abc
import functools
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from uavfire.dynamics.cascade import stopping_speed


class DroneDynamics(abc.ABC):
    """Interface of a drone model with its low-level controller."""

    #: Registry name, e.g. ``"f450"``.
    name: str
    #: MJCF file of one drone, meeting the contract in ``uavfire/dynamics/__init__.py``:
    #: a free body named ``drone`` with a ``collision_box`` geom and four thrust motors.
    mjcf_path: Path
    #: Largest horizontal speed setpoint (m/s) that a full command asks for.
    max_horizontal_speed: float
    #: Largest vertical speed setpoint (m/s).
    max_vertical_speed: float
    #: Time constant (s) of the velocity loop's response to a setpoint step.
    velocity_time_constant: float
    #: Largest horizontal and vertical acceleration (m/s²) the controller commands; set by
    #: ``bind`` (they may depend on the model's gravity).
    max_horizontal_acceleration: float
    max_vertical_acceleration: float
    #: (N, k) actuator ids per drone that ``hover_thrust`` fills in; set by ``bind``.
    actuator_index: np.ndarray

    @abc.abstractmethod
    def bind(self, model: mujoco.MjModel, prefixes: list[str], root_joints: list[int]) -> None:
        """Look up indices and read mass properties of the drones.

        ``prefixes`` are the drones' MJCF name scopes (``"drone_0/"``), ``root_joints``
        the ids of their free joints.
        """

    @abc.abstractmethod
    def reset(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> None:
        """Clear controller state at the start of an episode.  ``rng`` is the episode's
        generator, for plug-ins with random disturbances; a plug-in must not draw from it
        (that would change the episode's spawns and fires), only ``rng.spawn`` a child."""

    @abc.abstractmethod
    def hover_thrust(self) -> np.ndarray:
        """(N, k) controls for ``actuator_index`` that hold each drone level and still."""

    @abc.abstractmethod
    def apply(self, data: mujoco.MjData, velocity_setpoints: np.ndarray) -> None:
        """Write actuator commands (and any external forces) for one physics step.

        ``velocity_setpoints`` is (num_drones, 3), world frame, m/s.
        """

    def controller(
        self,
        data: mujoco.MjData,
        velocity_setpoints: np.ndarray,
        fence: tuple[np.ndarray, np.ndarray] | np.ndarray | None = None,
        positions: Callable[[], np.ndarray] | None = None,
    ) -> Callable[[], None]:
        """One physics step of commands under constant ``velocity_setpoints`` (N, 3), as a
        callable the scene runs before every ``mj_step`` of a policy step: the geofence
        ``fence`` = (low, high) on the setpoints if given (``fence``, with ``positions()`` the
        drones' centres (N, 3) at that step), then ``apply``.  A plug-in may fuse the two and
        prepare the call once (the compiled quadrotor cascade reads the positions itself)."""
        if fence is None:
            return functools.partial(self.apply, data, velocity_setpoints)
        if positions is None:
            raise ValueError("a geofence needs the drones' positions")
        low, high = fence[0], fence[1]

        def fenced() -> None:
            self.apply(data, self.fence(positions(), velocity_setpoints, low, high))

        return fenced

    #: Share of the acceleration limits a fence or a planner brakes with.  The velocity loop
    #: lags its setpoint by ``velocity_time_constant``, so a profile at the full limit overruns.
    BRAKING_FRACTION = 0.35

    @property
    def braking_acceleration(self) -> np.ndarray:
        """(3,) m/s² along x, y and z that ``stopping_speed`` and the geofence plan with."""
        h, v = self.max_horizontal_acceleration, self.max_vertical_acceleration
        return self.BRAKING_FRACTION * np.array([h, h, v])

    def stopping_speed(self, distance: np.ndarray | float, acceleration: np.ndarray | float | None = None):
        """Largest speed (m/s) from which the drone stops within ``distance`` (m, ≥ 0): it
        reacts after one velocity lag τ, then brakes at ``acceleration`` (m/s², default the
        horizontal braking acceleration), d = v·τ + v²/(2a), solved for v."""
        a = self.braking_acceleration[0] if acceleration is None else acceleration
        return stopping_speed(np.maximum(distance, 0.0), a, self.velocity_time_constant)

    def fence(self, positions: np.ndarray, setpoints: np.ndarray, low: np.ndarray, high: np.ndarray):
        """Velocity setpoints (N, 3) limited so that every drone stops with its centre inside
        ``[low, high]`` (3,) on each axis: a geofence.  Toward a face the setpoint is capped at
        the speed the drone can still brake from (``stopping_speed``) and, close in, at a
        position loop of half the velocity loop's gain (damping 0.7: no overshoot to speak of)."""
        gain = 0.5 / self.velocity_time_constant
        braking = self.braking_acceleration
        room_high = np.maximum(high - positions, 0.0)
        room_low = np.maximum(positions - low, 0.0)
        up = np.minimum(self.stopping_speed(room_high, braking), gain * room_high)
        down = np.minimum(self.stopping_speed(room_low, braking), gain * room_low)
        return np.minimum(np.maximum(setpoints, -down), up)

    # The rest of the geofence law, inside the quadrotor cascade (``uavfire/dynamics/cascade.py``);
    # it acts only with a fence:
    #: The guard brakes on the measured state: where the velocity toward a face, after
    #: ``GUARD_LAG`` s of reaction, needs more than ``guard_acceleration`` to stop at the fence
    #: line, that axis commands at least the deceleration it needs (up to the tilt or vertical
    #: limit), keeps it within the tilt before the other horizontal axis, and the vertical
    #: integral may not push toward that face.
    GUARD_LAG = 0.25
    GUARD_FRACTION = 0.7
    #: Metres above the fence's floor line over which the desired tilt narrows, whatever the
    #: vertical command, from the tilt limit down to ``FLOOR_TILT_DEG`` at the line: a
    #: swinging attitude costs lift.
    FLOOR_BAND = 2.0
    FLOOR_TILT_DEG = 20.0
    #: The mixer keeps roll and pitch before yaw, and the collective rises (up to this share
    #: of the weight) until the roll and pitch torque fits between the rotors' limits: at a
    #: near-zero collective the desaturating mixer has no torque left and a drone whose
    #: attitude swings through a reversal tumbles.  Acts only where a rotor saturates.
    MIN_COLLECTIVE = 0.7

    @property
    def guard_acceleration(self) -> np.ndarray:
        """(3,) m/s² along x, y and z that the guard's stopping distance assumes."""
        h, v = self.max_horizontal_acceleration, self.max_vertical_acceleration
        return self.GUARD_FRACTION * np.array([h, h, v])

    @property
    def top_speed(self) -> np.ndarray:
        """(3,) speed (m/s) a full command asks for along x, y and z."""
        return np.array([self.max_horizontal_speed, self.max_horizontal_speed, self.max_vertical_speed])

    def setpoints_from_actions(self, actions: np.ndarray) -> np.ndarray:
        """Normalised actions in [-1, 1]^3 → velocity setpoints (m/s), world frame."""
        return velocity_setpoints(actions, self.top_speed)


def velocity_setpoints(actions: np.ndarray, top_speed: np.ndarray) -> np.ndarray:
    """Normalised actions (B, 3) in [-1, 1] → velocity setpoints (B, 3), m/s.

    The horizontal part is clipped to the unit disk, so a full command in any horizontal
    direction asks for the top horizontal speed.  ``top_speed`` is (3,) per axis.
    """
    actions = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    norm = np.linalg.norm(actions[:, :2], axis=1, keepdims=True)
    scaled = np.concatenate([actions[:, :2] / np.maximum(norm, 1.0), actions[:, 2:3]], axis=1)
    return scaled * top_speed
