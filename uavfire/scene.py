"""The simulated world: arena + N drones + a pool of fire cylinders, composed with
``dm_control.mjcf``, and ``ArenaPhysics``, the named accessors over MjModel/MjData.

Fires are mocap bodies: a world-body geom moved at run time through
``model.geom_pos`` keeps a stale bounding volume and never collides, while a
mocap body moved with ``data.mocap_pos`` does.  Unlit pool fires are parked far
outside the arena, where nothing can touch them, and drawn invisible.

A fire front (``SceneSpec.fire_cells``, ``spread="front"``) never moves a fire: each cell is
a world-body cylinder at its centre, like the walls, and lighting or putting out a cell
switches its collision bits (``geom_contype`` / ``geom_conaffinity``) and its alpha.  200
mocap bodies cost an ``mj_step`` three times the 32-slot scene; 200 static geoms, in the
world body's bounding-volume tree, next to nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from dm_control import mjcf

from uavfire.dynamics import DroneDynamics
from uavfire.scenarios import ARENA_SIZE

ASSETS = Path(__file__).resolve().parent / "assets"
"""``uavfire/assets/``: the MJCF files, shipped as package data."""
PARKED_Z = -50.0  # metres: where unlit pool fires wait, far below the floor
TEAM_COLOURS = ((0.15, 0.4, 0.95), (0.95, 0.2, 0.15))  # left starters blue, right red
FIRE_RGBA = (1.0, 0.35, 0.05, 0.9)


@dataclass(frozen=True)
class SceneSpec:
    """What the compiled model contains."""

    num_drones: int = 2
    fire_pool_size: int = 32
    fire_radius: float = 0.25
    fire_height: float = 10.0
    fire_cells: tuple[tuple[float, float], ...] = ()
    """Fixed (x, y) of every pool fire, one per slot (a front's cells); empty: mocap fires
    that move."""

    def __post_init__(self) -> None:
        if not 1 <= self.num_drones <= 16:
            raise ValueError(f"num_drones must lie in 1..16, got {self.num_drones}")
        if self.fire_pool_size < 1:
            raise ValueError(f"fire_pool_size must be >= 1, got {self.fire_pool_size}")
        if self.fire_cells and len(self.fire_cells) != self.fire_pool_size:
            raise ValueError(f"fire_cells must hold fire_pool_size ({self.fire_pool_size}) centres")


def drone_prefix(index: int) -> str:
    return f"drone_{index}/"


def build_mjcf(spec: SceneSpec, dynamics: DroneDynamics) -> mjcf.RootElement:
    """The scene as an MJCF tree: arena, ``spec.num_drones`` drones, the fire pool."""
    arena = mjcf.from_path(str(ASSETS / "arena.xml"))
    arena.model = "uavfire"
    for index in range(spec.num_drones):
        drone = mjcf.from_path(str(dynamics.mjcf_path))
        drone.model = f"drone_{index}"
        colour = TEAM_COLOURS[index % 2]
        shell = _shell_material(drone)
        if shell is not None:
            shell.rgba = (*colour, 0.45)
        body = drone.worldbody.body[0]
        body.pos = (0.0, 0.0, 0.0)  # the attachment frame carries the pose
        for key in list(drone.keyframe.key):
            key.remove()  # the standalone file's keyframe does not fit the scene's qpos
        body.add(
            "camera", name="chase", mode="trackcom", pos=(-4.0, 0.0, 2.0), xyaxes=(0, -1, 0, 0.45, 0, 0.9)
        )
        # The attachment frame carries the free joint; the drone's own is re-created there.
        if body.freejoint is not None:
            body.freejoint.remove()
        for joint in list(body.joint):
            if joint.type == "free":
                joint.remove()
        frame = arena.worldbody.attach(drone)
        frame.add("freejoint")
    for index, (x, y) in enumerate(spec.fire_cells):
        arena.worldbody.add(
            "geom",
            name=f"fire_{index}",
            type="cylinder",
            pos=(x, y, spec.fire_height / 2),
            size=(spec.fire_radius, spec.fire_height / 2),
            rgba=FIRE_RGBA,
            contype=2,  # compiled colliding (in the bounding-volume tree); ArenaPhysics puts it out
            conaffinity=1,
            condim=1,
            material="fire",
        )
    for index in range(0 if spec.fire_cells else spec.fire_pool_size):
        fire = arena.worldbody.add("body", name=f"fire_{index}", mocap=True, pos=(0.0, 0.0, PARKED_Z - index))
        fire.add(
            "geom",
            name=f"fire_{index}",
            type="cylinder",
            size=(spec.fire_radius, spec.fire_height / 2),
            rgba=FIRE_RGBA,
            contype=2,
            conaffinity=1,
            condim=1,
            material="fire",
        )
    return arena


def _shell_material(drone: mjcf.RootElement):
    """The material the team colour goes to: the ``shell`` geom's, else ``f450_shell``."""
    shell = drone.find("geom", "shell")
    if shell is not None and shell.material is not None:
        material = shell.material
        return material if not isinstance(material, str) else drone.asset.find("material", material)
    return drone.asset.find("material", "f450_shell")


def compile_model(spec: SceneSpec, dynamics: DroneDynamics) -> mujoco.MjModel:
    try:
        root = build_mjcf(spec, dynamics)
        return mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    except ValueError as error:
        raise ValueError(
            f"drone model {str(dynamics.mjcf_path)!r}: the scene does not compile: {error}"
        ) from None


class ArenaPhysics:
    """MjModel + MjData with named accessors.  Indices are looked up once."""

    def __init__(self, spec: SceneSpec, dynamics: DroneDynamics) -> None:
        self.spec = spec
        self.model = compile_model(spec, dynamics)
        self.data = mujoco.MjData(self.model)
        self.dynamics = dynamics
        model = self.model
        n = spec.num_drones
        self.arena_size = np.array(ARENA_SIZE)
        # The free joint sits on each drone's attachment frame, the body named by its scope.
        frames = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, drone_prefix(i)) for i in range(n)]
        joint_ids = [int(model.body_jntadr[f]) for f in frames]
        qpos = np.array([model.jnt_qposadr[j] for j in joint_ids])
        qvel = np.array([model.jnt_dofadr[j] for j in joint_ids])
        self._qpos_index = qpos[:, None] + np.arange(7)
        self._qvel_index = qvel[:, None] + np.arange(6)
        # Contiguous copies of the position and velocity columns: fancy indexing with them is
        # a quarter of the cost of indexing with a strided slice of the arrays above.
        self._position_index = self._qpos_index[:, :3].copy()
        self._velocity_index = self._qvel_index[:, :3].copy()
        box_ids = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{drone_prefix(i)}collision_box")
            for i in range(n)
        ]
        self.box_half_extent = model.geom_size[box_ids[0]].copy()
        self._fixed_fires = bool(spec.fire_cells)
        fire_bodies = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"fire_{i}")
            for i in range(0 if self._fixed_fires else spec.fire_pool_size)
        ]
        self._fire_mocap = np.array([model.body_mocapid[b] for b in fire_bodies], dtype=int)
        fire_geoms = np.array(
            [
                mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"fire_{i}")
                for i in range(spec.fire_pool_size)
            ]
        )
        self._fire_geoms = fire_geoms
        self._fire_type = model.geom_contype[fire_geoms].copy()
        self._fire_affinity = model.geom_conaffinity[fire_geoms].copy()
        if self._fixed_fires:
            self.set_fires(np.asarray(spec.fire_cells, dtype=np.float64), np.zeros(len(fire_geoms), bool))
        # geom id → drone index (or -1); geom id → what a drone touching it means.
        self.geom_drone = np.full(model.ngeom, -1)
        self.geom_drone[box_ids] = np.arange(n)
        self.geom_is_fire = np.zeros(model.ngeom, dtype=bool)
        self.geom_is_fire[fire_geoms] = True
        dynamics.bind(model, [drone_prefix(i) for i in range(n)], joint_ids)

    # -------------------------------------------------------------- accessors
    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def drone_positions(self) -> np.ndarray:
        """(N, 3) world positions of the drone bodies, metres."""
        return self.data.qpos[self._position_index]

    def drone_quaternions(self) -> np.ndarray:
        return self.data.qpos[self._qpos_index[:, 3:]]

    def drone_velocities(self) -> np.ndarray:
        """(N, 3) world linear velocities, m/s."""
        return self.data.qvel[self._velocity_index]

    def set_drone_states(self, positions: np.ndarray) -> None:
        """Place drones level and at rest at ``positions`` (N, 3) with hover thrust."""
        self.data.qpos[self._position_index] = positions
        self.data.qpos[self._qpos_index[:, 3:]] = (1.0, 0.0, 0.0, 0.0)
        self.data.qvel[self._qvel_index] = 0.0
        self.data.ctrl[self.dynamics.actuator_index] = self.dynamics.hover_thrust()

    def set_fires(self, centres: np.ndarray, lit: np.ndarray) -> None:
        """Move lit pool fires to ``centres`` (pool, 2) and park the others (fixed fires,
        ``SceneSpec.fire_cells``: ``centres`` must be theirs; the unlit ones stop colliding)."""
        if self._fixed_fires:
            model, geoms = self.model, self._fire_geoms
            model.geom_contype[geoms] = np.where(lit, self._fire_type, 0)
            model.geom_conaffinity[geoms] = np.where(lit, self._fire_affinity, 0)
            model.geom_rgba[geoms, 3] = np.where(lit, FIRE_RGBA[3], 0.0)
            return
        height = self.spec.fire_height
        positions = np.zeros((self.spec.fire_pool_size, 3))
        positions[:, :2] = centres
        positions[:, 2] = height / 2
        parked = ~lit
        positions[parked, 0] = -1000.0 - 10.0 * np.flatnonzero(parked)
        positions[parked, 1] = -1000.0
        positions[parked, 2] = PARKED_Z
        self.data.mocap_pos[self._fire_mocap] = positions
        alpha = np.where(lit, FIRE_RGBA[3], 0.0)
        self.model.geom_rgba[self._fire_geoms, 3] = alpha

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Reset MuJoCo's state and the plug-in's; ``rng`` is the episode's generator (the
        plug-in may only ``spawn`` children of it, for its own disturbances)."""
        mujoco.mj_resetData(self.model, self.data)
        self.dynamics.reset(self.data, rng)

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)

    # ---------------------------------------------------------------- stepping
    def drone_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """Drones touching something now: (touching_fire (N,), touching_boundary (N,))."""
        n = self.spec.num_drones
        fire = np.zeros(n, dtype=bool)
        boundary = np.zeros(n, dtype=bool)
        ncon = self.data.ncon
        if ncon == 0:
            return fire, boundary
        pairs = self.data.contact.geom[:ncon]
        for a, b in pairs:
            for own, other in ((a, b), (b, a)):
                drone = self.geom_drone[own]
                if drone >= 0 and self.geom_drone[other] < 0:
                    if self.geom_is_fire[other]:
                        fire[drone] = True
                    else:
                        boundary[drone] = True
        return fire, boundary

    def advance(
        self,
        velocity_setpoints: np.ndarray,
        n_substeps: int,
        fence: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Run ``n_substeps`` physics steps under the controller.

        ``fence`` = (low, high), each (3,): the controller's geofence on the drones' centres,
        applied to the setpoints every physics step (``DroneDynamics.fence``).
        Stops early at the first contact, so a drone never passes through a fire.
        Returns (touched_fire (N,), touched_boundary (N,)).
        """
        model, data, step = self.model, self.data, mujoco.mj_step
        if fence is not None:
            fence = np.array(fence, dtype=np.float64)  # (2, 3)
        control = self.dynamics.controller(data, velocity_setpoints, fence, self.drone_positions)
        for _ in range(n_substeps):
            control()
            step(model, data)
            if data.ncon:
                fire, boundary = self.drone_contacts()
                if fire.any() or boundary.any():
                    return fire, boundary
        n = self.spec.num_drones
        return np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
