"""Off-screen rendering of the arena.

``SceneRenderer`` draws one arena's physics (``uavfire.scene.ArenaPhysics``: the MuJoCo
model and data, read and never changed) through ``mujoco.Renderer``, as Gymnasium's MuJoCo
renderer does, plus an :class:`Overlay` that its owner supplies per frame: lit fires as
glowing orange-red cylinders with scorched ground (parked pool fires are invisible and far
outside every camera), the 1 m checker floor as the exploration grid, each drone in its team
colour with a ground marker and a fading trail of its recent path, and the overlay's text
(``FireTeamEnv.overlay``: scenario, step, the team's fires seen and tiles viewed).  The owner
drives the trail through the ``reset()`` / ``record()`` hooks.  Videos of a policy are
``uavfire.viz.video``'s.

OpenGL backend
--------------
MuJoCo binds its GL backend when ``mujoco`` is first imported, from ``MUJOCO_GL``, and
cannot switch later in the process.  So ``uavfire.glbackend`` picks one before
``mujoco`` loads: EGL when libEGL loads (hardware EGL on a GPU, Mesa's software EGL on
a CPU), else OSMesa.  The first renderer checks that the bound backend works; when it
does not, the other one is tried in a fresh interpreter, and ``GLBackendError`` names
the missing system package, or the ``MUJOCO_GL`` value that works instead (all of it in
``uavfire.glbackend``).
"""

from __future__ import annotations

import functools
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from uavfire.glbackend import GLBackendError, ensure_gl_backend
from uavfire.scene import TEAM_COLOURS

if TYPE_CHECKING:
    from uavfire.scene import ArenaPhysics

__all__ = ["GLBackendError", "Overlay", "RenderOptions", "SceneRenderer", "draw_overlay", "resolve_camera"]

CAMERA_ALIASES = {"chase": "drone_0/chase"}
"""Short camera names of the CLI → camera names in the model."""
TRAIL_STEPS = 40
"""Control steps of path kept per drone (16 s at the default 0.4 s control period)."""
TRAIL_WIDTH = 3.0 / 480  # line width as a fraction of the frame height (3 px at 480)
MIN_SEGMENT_LENGTH = 1e-4  # metres: shorter trail segments (a hovering drone) are not drawn
TRAIL_ALPHA = 0.85  # alpha of the newest trail segment; the oldest fades to 0
# Lit fires are drawn opaque: MuJoCo orders transparent geoms by their centres, and a 10 m
# cylinder's centre is often nearer the camera than a drone in front of it.
FIRE_CORE_RGBA = (1.0, 0.22, 0.04, 1.0)  # orange-red; shading keeps the cylinder's shape
FIRE_CORE_EMISSION = 0.45
FIRE_CORE_SPECULAR = 0.0  # no white highlight washing the orange out
SCORCH_RGBA = (0.3, 0.07, 0.03, 1.0)  # burnt ground under each fire, opaque (cheaper to draw)
SCORCH_PAD = 0.3  # metres: scorch radius = fire radius · 1.2 + this
SHADOWLESS_ALPHA = 0.3  # geoms more transparent than this cast no shadow
DRONE_SHELL_ALPHA = 0.8  # the team-coloured shell, more opaque than the model's so it reads at a distance
DRONE_MARKER_ALPHA = 0.45  # ground disc below each drone, in its team colour
DRONE_MARKER_RADIUS = 0.3  # metres
DROP_LINE_WIDTH = 1.5 / 480  # the thin line from a drone down to its marker, fraction of height
DROP_LINE_ALPHA = 0.5
DISC_HALF_THICKNESS = 0.004  # metres: scorch marks and drone markers lie flat on the floor
MAX_GEOMS = 10_000
ANTIALIAS_SAMPLES = 4  # multisamples with antialias=True; 0 without (4x faster on a CPU)


# --------------------------------------------------------------------------- overlay
@dataclass(frozen=True)
class Overlay:
    """What a frame shows beyond the MuJoCo scene (``FireTeamEnv.overlay`` makes one)."""

    lines: tuple[str, ...] = ()
    """Text, one entry per line, at the top left."""
    fire_centres: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(F, 2) centres (m) of the lit fires: scorched ground is drawn under each."""
    fire_radius: float = 0.0


@functools.lru_cache(maxsize=8)
def _font(size_px: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size_px)
    except TypeError:  # Pillow < 10.1 has only the fixed bitmap font
        return ImageFont.load_default()


def draw_overlay(frame: np.ndarray, lines: Sequence[str]) -> np.ndarray:
    """Write ``lines`` in a translucent box at the top left of ``frame`` (H, W, 3) uint8."""
    from PIL import Image, ImageDraw

    height = frame.shape[0]
    size_px = max(8, int(round(height / 480 * 15)))
    font = _font(size_px)
    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image, "RGBA")
    pad = max(2, size_px // 3)
    line_height = size_px + pad // 2
    width = max(int(draw.textlength(line, font=font)) for line in lines) if lines else 0
    box = (pad, pad, pad * 3 + width, pad * 3 + line_height * len(lines) - pad // 2)
    draw.rectangle(box, fill=(0, 0, 0, 150))
    for row, line in enumerate(lines):
        draw.text((pad * 2, pad * 2 + row * line_height), line, font=font, fill=(255, 255, 255, 255))
    return np.asarray(image)


# --------------------------------------------------------------------------- renderer
@dataclass(frozen=True)
class RenderOptions:
    """How a command draws its frames (a video's, a figure's): their size, the camera, and the
    two effects that cost time."""

    width: int = 640
    """Pixels (at most the model's off-screen buffer, 1920 × 1080)."""
    height: int = 480
    camera: str = "overview"
    """"overview", "top", "chase" or a model camera name (:func:`resolve_camera`)."""
    shadows: bool = False
    """Cast shadows from the sun (slower, above all in software rendering)."""
    antialias: bool = False
    """4x multisampling: smooth edges, about 4x slower in software rendering."""

    def renderer(self, physics: ArenaPhysics) -> SceneRenderer:
        """A :class:`SceneRenderer` of ``physics`` drawing at these options' size and effects
        (the camera is given per frame)."""
        return SceneRenderer(
            physics, width=self.width, height=self.height, shadows=self.shadows, antialias=self.antialias
        )


def resolve_camera(model: mujoco.MjModel, camera: str) -> str:
    """The model camera for ``camera`` ("overview", "top", "chase" or a model camera name)."""
    name = CAMERA_ALIASES.get(camera, camera)
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) < 0:
        cameras = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"unknown camera {camera!r}; allowed: {sorted(CAMERA_ALIASES)} or one of {cameras}")
    return name


class SceneRenderer:
    """Off-screen renderer of one arena's physics.

    Args:
        physics: the ``ArenaPhysics`` to draw; its model and data are read, never changed.
        width, height: frame size in pixels (at most the model's off-screen buffer,
            1920 × 1080).
        shadows: cast shadows from the sun (slower, above all in software rendering).
        antialias: 4x multisampling; smooth edges, about 4x slower in software rendering.
        trail_steps: control steps of path drawn behind each drone.
    """

    def __init__(
        self,
        physics: ArenaPhysics,
        *,
        width: int = 640,
        height: int = 480,
        shadows: bool = False,
        antialias: bool = False,
        trail_steps: int = TRAIL_STEPS,
    ) -> None:
        if width < 1 or height < 1:
            raise ValueError(f"frame size must be positive, got {width} x {height}")
        ensure_gl_backend()
        self.physics = physics
        model = physics.model
        # The off-screen buffer's multisampling is fixed when the GL context is made, from
        # the model's visual settings: set it for this renderer only, then put it back.
        samples = model.vis.quality.offsamples
        model.vis.quality.offsamples = ANTIALIAS_SAMPLES if antialias else 0
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width, max_geom=MAX_GEOMS)
        finally:
            model.vis.quality.offsamples = samples
        self.size = (int(width), int(height))
        self.shadows = shadows
        self.trail_steps = int(trail_steps)
        self._option = mujoco.MjvOption()
        self._is_fire = np.asarray(physics.geom_is_fire, dtype=bool)
        self._is_shell = np.zeros(model.ngeom, dtype=bool)
        self._num_drones = physics.spec.num_drones
        for index in range(self._num_drones):
            shell = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"drone_{index}/shell")
            if shell >= 0:
                self._is_shell[shell] = True
        self._trails: list[deque[np.ndarray]] = []
        self.reset()

    # ----------------------------------------------------------------- owner hooks
    def reset(self) -> None:
        """A new episode began: clear the trails and start them at the drones."""
        self._trails = [deque(maxlen=self.trail_steps + 1) for _ in range(self._num_drones)]
        self.record()

    def record(self) -> None:
        """A control step passed: add the drones' positions to their trails."""
        for trail, position in zip(self._trails, self.physics.drone_positions()):
            trail.append(position.copy())

    # ------------------------------------------------------------------ drawing
    def render(self, camera: str = "overview", overlay: Overlay | None = None) -> np.ndarray:
        """The current state seen from ``camera`` with ``overlay`` (None: no text, no
        scorch marks): (height, width, 3) uint8 RGB."""
        overlay = Overlay() if overlay is None else overlay
        name = resolve_camera(self.physics.model, camera)
        renderer = self._renderer
        renderer.update_scene(self.physics.data, camera=name, scene_option=self._option)
        scene = renderer.scene
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        for index in range(scene.nlight):
            scene.lights[index].castshadow = self.shadows
        self._style_geoms(scene)
        self._add_scorch(scene, overlay)
        self._add_drone_markers(scene)
        self._add_trails(scene)
        frame = renderer.render()
        if overlay.lines:
            frame = draw_overlay(frame, overlay.lines)
        return frame

    def _style_geoms(self, scene: mujoco.MjvScene) -> None:
        """Lit fires orange-red and glowing, parked ones invisible; drone shells more opaque;
        see-through geoms cast no shadow."""
        geom_type = int(mujoco.mjtObj.mjOBJ_GEOM)
        is_fire = self._is_fire
        is_shell = self._is_shell
        for index in range(scene.ngeom):
            geom = scene.geoms[index]
            if geom.objtype != geom_type:
                continue
            if geom.rgba[3] < SHADOWLESS_ALPHA:
                geom.castshadow = False  # the see-through walls and the invisible ceiling
            if is_shell[geom.objid]:
                geom.rgba[3] = DRONE_SHELL_ALPHA
                continue
            if not is_fire[geom.objid]:
                continue
            if geom.rgba[3] <= 0.0 or geom.pos[2] < 0.0:  # parked
                geom.rgba[3] = 0.0
                continue
            geom.rgba[:] = FIRE_CORE_RGBA
            geom.transparent = False
            geom.emission = FIRE_CORE_EMISSION
            geom.specular = FIRE_CORE_SPECULAR

    @staticmethod
    def _add_decor(
        scene: mujoco.MjvScene, geom_type: mujoco.mjtGeom, rgba: Sequence[float], emission: float
    ) -> mujoco.MjvGeom | None:
        """A new decoration geom at the end of ``scene`` (None when the scene is full).

        ``mjv_initGeom`` leaves the object fields alone, and scene slots are reused from
        frame to frame, so they are reset here: a decoration belongs to no model object."""
        if scene.ngeom >= scene.maxgeom:
            return None
        geom = scene.geoms[scene.ngeom]
        scene.ngeom += 1
        mujoco.mjv_initGeom(
            geom, geom_type, np.zeros(3), np.zeros(3), np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32)
        )
        geom.objtype = mujoco.mjtObj.mjOBJ_UNKNOWN
        geom.objid = -1
        geom.segid = -1
        geom.category = mujoco.mjtCatBit.mjCAT_DECOR
        geom.emission = emission
        return geom

    def _add_disc(
        self,
        scene: mujoco.MjvScene,
        centre: np.ndarray,
        radius: float,
        rgba: Sequence[float],
        emission: float,
    ) -> None:
        """A flat cylinder (8 mm thick) centred at ``centre``, radius in metres."""
        geom = self._add_decor(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, rgba, emission)
        if geom is not None:
            geom.size[:] = (radius, radius, DISC_HALF_THICKNESS)
            geom.pos[:] = centre

    def _add_segment(
        self,
        scene: mujoco.MjvScene,
        start: np.ndarray,
        end: np.ndarray,
        width_px: float,
        rgba: Sequence[float],
        emission: float,
    ) -> bool:
        """A line ``width_px`` pixels wide from ``start`` to ``end``; False when the scene is full.

        Lines, not capsules: 80 trail capsules double a frame's cost in software rendering."""
        geom = self._add_decor(scene, mujoco.mjtGeom.mjGEOM_LINE, rgba, emission)
        if geom is None:
            return False
        mujoco.mjv_connector(
            geom,
            mujoco.mjtGeom.mjGEOM_LINE,
            width_px,
            np.asarray(start, dtype=np.float64),
            np.asarray(end, dtype=np.float64),
        )
        return True

    def _add_scorch(self, scene: mujoco.MjvScene, overlay: Overlay) -> None:
        """Burnt ground under each lit fire."""
        radius = float(overlay.fire_radius) * 1.2 + SCORCH_PAD
        for x, y in np.asarray(overlay.fire_centres, dtype=np.float64).reshape(-1, 2):
            self._add_disc(scene, np.array([x, y, 0.005]), radius, SCORCH_RGBA, 0.0)

    def _add_drone_markers(self, scene: mujoco.MjvScene) -> None:
        """A team-coloured disc on the floor under each drone and a thin drop line to it."""
        for index, position in enumerate(self.physics.drone_positions()):
            colour = TEAM_COLOURS[index % 2]
            ground = np.array([position[0], position[1], 0.01])
            self._add_disc(scene, ground, DRONE_MARKER_RADIUS, (*colour, DRONE_MARKER_ALPHA), 0.3)
            width = max(1.0, DROP_LINE_WIDTH * self.size[1])
            self._add_segment(scene, ground, position, width, (*colour, DROP_LINE_ALPHA), 0.0)

    def _add_trails(self, scene: mujoco.MjvScene) -> None:
        """Capsules along each drone's recent path, alpha fading with age."""
        for index, trail in enumerate(self._trails):
            if len(trail) < 2:
                continue
            points = np.asarray(trail)
            moved = np.linalg.norm(np.diff(points, axis=0), axis=1) > MIN_SEGMENT_LENGTH
            alphas = TRAIL_ALPHA * np.arange(1, len(points)) / (len(points) - 1)
            colour = TEAM_COLOURS[index % 2]
            width = max(1.0, TRAIL_WIDTH * self.size[1])
            for age in np.flatnonzero(moved):
                rgba = (*colour, float(alphas[age]))
                if not self._add_segment(scene, points[age], points[age + 1], width, rgba, 0.3):
                    return

    def close(self) -> None:
        """Free the GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
