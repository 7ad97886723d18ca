"""Off-screen rendering of the arena and MP4 writing.

``SceneRenderer`` draws one ``FireTeamEnv`` through ``mujoco.Renderer``: lit fires as
glowing orange-red cylinders (parked pool fires are invisible and far outside every
camera), the 1 m checker floor as the exploration grid, each drone in its team colour
with a ground marker and a fading trail of its recent path, and a text overlay
(scenario, step, the team's fires seen and tiles viewed).  ``FireTeamEnv`` drives the
trail through the ``reset()`` / ``record()`` hooks; ``record_episodes`` writes a policy's
flight to an MP4 (H.264, yuv420p) through ``imageio-ffmpeg``, so many control steps per take,
the next episode following one that ends early (a crash), with the reason logged.

OpenGL backend
--------------
MuJoCo binds its GL backend when ``mujoco`` is first imported, from ``MUJOCO_GL``, and
cannot switch later in the process.  So ``uavfire.viz.glbackend`` picks one before
``mujoco`` loads: EGL when libEGL loads (hardware EGL on a GPU, Mesa's software EGL on
a CPU), else OSMesa.  The first renderer checks that the bound backend works; when it
does not, the other one is tried in a fresh interpreter, and ``GLBackendError`` names
the missing system package, or the ``MUJOCO_GL`` value that works instead.
"""

from __future__ import annotations

import functools
import logging
import os
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from uavfire.outputs import check_output_file, make_parent
from uavfire.scene import TEAM_COLOURS
from uavfire.viz.glbackend import (
    APT_PACKAGES,
    BACKENDS,
    GL_LIBRARIES,
    GL_PACKAGES,
    GLBackendError,
    library_missing,
)

if TYPE_CHECKING:
    from uavfire.env import FireTeamEnv

log = logging.getLogger(__name__)

Policy = Callable[[np.ndarray], np.ndarray]
"""obs (N, 58) float32 → actions (N, 3) in [-1, 1]."""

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


# --------------------------------------------------------------------------- GL backend
_backend_checked: str | None = None


def bound_backend() -> str:
    """The GL backend MuJoCo's Python renderer bound to when ``mujoco`` was imported."""
    from mujoco.rendering.classic import gl_context

    return (getattr(gl_context, "_MUJOCO_GL", "") or "glfw").lower()


def _try_current_backend() -> str | None:
    """Render one 8 × 8 frame of an empty model with the backend MuJoCo is bound to.

    Returns None when it works, else the error."""
    try:
        model = mujoco.MjModel.from_xml_string("<mujoco/>")
        with mujoco.Renderer(model, height=8, width=8) as renderer:
            renderer.update_scene(mujoco.MjData(model))
            renderer.render()
    except Exception as error:  # noqa: BLE001 - any failure means "this backend does not work"
        return f"{type(error).__name__}: {error}".strip()
    return None


def probe_backend(backend: str, timeout_s: float = 60.0) -> str | None:
    """Render one small frame with ``backend`` in a fresh interpreter (MuJoCo binds its
    backend at import, so only a new process can try another one).

    Returns None when it works, else the reason."""
    if backend in GL_LIBRARIES:
        missing = library_missing(backend)
        if missing is not None:
            return f"its library does not load: {missing}"
    code = (
        "import mujoco\n"
        "model = mujoco.MjModel.from_xml_string('<mujoco/>')\n"
        "with mujoco.Renderer(model, height=8, width=8) as renderer:\n"
        "    renderer.update_scene(mujoco.MjData(model))\n"
        "    renderer.render()\n"
    )
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        result = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        return f"rendering a test frame took longer than {timeout_s:.0f} s"
    if result.returncode == 0:
        return None
    lines = [line for line in result.stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit status {result.returncode}"


def backend_error_message(reasons: dict[str, str], working: str | None = None) -> str:
    """The message of ``GLBackendError``: what failed, the packages to install, what works."""
    parts = []
    packages = []
    for backend, reason in reasons.items():
        if backend in GL_PACKAGES:
            parts.append(f"{backend.upper()} failed ({reason}); it needs {GL_PACKAGES[backend]}")
            packages.append(APT_PACKAGES[backend])
        else:
            parts.append(
                f"MUJOCO_GL={backend} failed ({reason}; was mujoco imported before uavfire, "
                "with MUJOCO_GL unset?)"
            )
    if working is not None:
        return (
            f"off-screen rendering with {'; '.join(parts)}. {working.upper()} works here: "
            f"run with MUJOCO_GL={working} (set before Python starts)"
        )
    install = f" On Debian/Ubuntu: apt-get install {' '.join(packages)}." if packages else ""
    return (
        f"no off-screen OpenGL backend works: {'; '.join(parts)}.{install} Then choose one with "
        "MUJOCO_GL=egl or MUJOCO_GL=osmesa (set before Python starts)."
    )


def ensure_gl_backend() -> str:
    """Make sure off-screen rendering works in this process; returns the backend.

    ``uavfire`` picks the backend before ``mujoco`` loads (``uavfire.viz.glbackend``: EGL,
    else OSMesa).  When the bound backend still fails (say libEGL loads but no EGL
    driver does), the others are tried in fresh interpreters and ``GLBackendError``
    says which system package is missing, or which ``MUJOCO_GL`` works instead.
    Checked once per process."""
    global _backend_checked
    if _backend_checked is not None:
        return _backend_checked
    backend = bound_backend()
    failure = _try_current_backend()
    if failure is None:
        _backend_checked = backend
        return backend
    missing = library_missing(backend) if backend in GL_LIBRARIES else None
    reasons = {backend: f"its library does not load: {missing}" if missing else failure}
    for other in BACKENDS:
        if other == backend:
            continue
        other_failure = probe_backend(other)
        if other_failure is None:
            raise GLBackendError(backend_error_message(reasons, working=other))
        reasons[other] = other_failure
    raise GLBackendError(backend_error_message(reasons))


# --------------------------------------------------------------------------- overlay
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
def resolve_camera(model: mujoco.MjModel, camera: str) -> str:
    """The model camera for ``camera`` ("overview", "top", "chase" or a model camera name)."""
    name = CAMERA_ALIASES.get(camera, camera)
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) < 0:
        cameras = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"unknown camera {camera!r}; allowed: {sorted(CAMERA_ALIASES)} or one of {cameras}")
    return name


class SceneRenderer:
    """Off-screen renderer of one ``FireTeamEnv``.

    Args:
        env: the environment to draw; its model and data are read, never changed.
        width, height: frame size in pixels (at most the model's off-screen buffer,
            1920 × 1080).
        shadows: cast shadows from the sun (slower, above all in software rendering).
        antialias: 4x multisampling; smooth edges, about 4x slower in software rendering.
        trail_steps: control steps of path drawn behind each drone.
        overlay: write scenario, step and team progress onto the frame.
    """

    def __init__(
        self,
        env: FireTeamEnv,
        *,
        width: int = 640,
        height: int = 480,
        shadows: bool = False,
        antialias: bool = False,
        trail_steps: int = TRAIL_STEPS,
        overlay: bool = True,
    ) -> None:
        if width < 1 or height < 1:
            raise ValueError(f"frame size must be positive, got {width} x {height}")
        ensure_gl_backend()
        self.env = env
        model = env.physics.model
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
        self.overlay = overlay
        self.trail_steps = int(trail_steps)
        self._option = mujoco.MjvOption()
        self._is_fire = np.asarray(env.physics.geom_is_fire, dtype=bool)
        self._is_shell = np.zeros(model.ngeom, dtype=bool)
        for index in range(env.num_drones):
            shell = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"drone_{index}/shell")
            if shell >= 0:
                self._is_shell[shell] = True
        self._trails: list[deque[np.ndarray]] = []
        self.reset()

    # ----------------------------------------------------------------- env hooks
    def reset(self) -> None:
        """A new episode began: clear the trails and start them at the drones."""
        self._trails = [deque(maxlen=self.trail_steps + 1) for _ in range(self.env.num_drones)]
        self.record()

    def record(self) -> None:
        """A control step passed: add the drones' positions to their trails."""
        for trail, position in zip(self._trails, self.env.physics.drone_positions()):
            trail.append(position.copy())

    # ------------------------------------------------------------------ drawing
    def render(self, camera: str = "overview", *, overlay_lines: Sequence[str] | None = None) -> np.ndarray:
        """The current state seen from ``camera``: (height, width, 3) uint8 RGB.

        ``overlay_lines`` replaces the default overlay text (``[]`` for none)."""
        name = resolve_camera(self.env.physics.model, camera)
        renderer = self._renderer
        renderer.update_scene(self.env.physics.data, camera=name, scene_option=self._option)
        scene = renderer.scene
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        for index in range(scene.nlight):
            scene.lights[index].castshadow = self.shadows
        self._style_geoms(scene)
        self._add_fire_glow(scene)
        self._add_drone_markers(scene)
        self._add_trails(scene)
        frame = renderer.render()
        if overlay_lines is None:
            overlay_lines = self.overlay_lines() if self.overlay else []
        if overlay_lines:
            frame = draw_overlay(frame, overlay_lines)
        return frame

    def overlay_lines(self) -> list[str]:
        """Scenario, step, and the team's fires seen / tiles viewed."""
        env = self.env
        task = env.task
        lit = int(task.fires.lit.sum())
        tiles_total = int(np.prod(task.reward.grid.shape))
        lines = [
            f"Scenario {env.scenario.number}: {env.scenario.name}",
            f"step {task.step_count}/{env.config.max_steps}",
            f"fires seen {task.fires_seen}/{lit}   tiles viewed {task.tiles_viewed}/{tiles_total}",
        ]
        if task.crash is not None:
            lines.append(f"crash: {task.crash}")
        return lines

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

    def _add_fire_glow(self, scene: mujoco.MjvScene) -> None:
        """Burnt ground under each lit fire."""
        fires = self.env.task.fires
        radius = float(fires.radius) * 1.2 + SCORCH_PAD
        for x, y in fires.lit_centres():
            self._add_disc(scene, np.array([x, y, 0.005]), radius, SCORCH_RGBA, 0.0)

    def _add_drone_markers(self, scene: mujoco.MjvScene) -> None:
        """A team-coloured disc on the floor under each drone and a thin drop line to it."""
        for index, position in enumerate(self.env.physics.drone_positions()):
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


# --------------------------------------------------------------------------- policies
def make_policy(
    name: str,
    *,
    scenario: int,
    num_drones: int = 2,
    seed: int = 0,
    env_overrides: dict[str, Any] | None = None,
) -> Policy:
    """A baseline policy of ``uavfire.baselines`` by name (random, lawnmower, orbit).

    The geometric baselines read the arena, fire radius and speed limits of the
    scenario from an env built once here."""
    from uavfire.baselines import BASELINES, make_baseline
    from uavfire.env import FireTeamEnv

    if name not in BASELINES:
        raise ValueError(f"unknown policy {name!r}; allowed: {list(BASELINES)}")
    env = FireTeamEnv(scenario, num_drones=num_drones, seed=seed, **(env_overrides or {}))
    try:
        return make_baseline(name, env, seed=seed)
    finally:
        env.close()


# --------------------------------------------------------------------------- video
def end_reason(terminated: bool, crash: str | None, step: int, max_steps: int) -> str:
    """Why an episode ended, in words: its crash cause and step, or its step limit."""
    if terminated:
        return f"crash ({crash}) at step {step}"
    return f"step limit ({max_steps}) reached at step {step}"


def record_episodes(
    scenario: int,
    policy: Policy,
    out_path: str | os.PathLike[str],
    *,
    episodes: int = 1,
    steps: int = 300,
    seed: int = 0,
    width: int = 640,
    height: int = 480,
    fps: int = 10,
    camera: str = "overview",
    env_overrides: dict[str, Any] | None = None,
    num_drones: int = 2,
    shadows: bool = False,
    stop_at_episode_end: bool = False,
) -> Path:
    """Render ``episodes`` takes of ``steps`` control steps each of ``policy`` in ``scenario``
    to an MP4 at ``out_path``.

    Each take starts an episode; one frame is written at every reset and one after every
    control step.  An episode that ends before its take has ``steps`` steps (a crash, or the
    env's ``max_steps``) is logged with its reason and step, and the next episode continues
    the take; ``stop_at_episode_end`` ends the take there instead.  The ``k``-th episode
    (counting from 0 over the whole video) is reset with seed ``seed + k``.  Width and height
    must be even (yuv420p).  Returns the path.
    """
    import imageio.v2 as imageio

    from uavfire.env import FireTeamEnv

    if episodes < 1 or steps < 0:
        raise ValueError(f"episodes must be >= 1 and steps >= 0, got {episodes} and {steps}")
    if width % 2 or height % 2:
        raise ValueError(f"width and height must be even for H.264 yuv420p, got {width} x {height}")
    if fps < 1:
        raise ValueError(f"fps must be >= 1, got {fps}")
    out_path = make_parent(check_output_file(out_path, "video"))
    env = FireTeamEnv(scenario, num_drones=num_drones, seed=seed, **(env_overrides or {}))
    renderer = SceneRenderer(env, width=width, height=height, shadows=shadows)
    camera = resolve_camera(env.physics.model, camera)
    writer = imageio.get_writer(
        str(out_path),
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=2,
        ffmpeg_log_level="error",
    )
    frames = 0
    started_episodes = 0
    failed = False
    started = time.perf_counter()

    def start_episode() -> np.ndarray:
        nonlocal started_episodes
        obs, _ = env.reset(seed=seed + started_episodes)
        started_episodes += 1
        renderer.reset()
        if callable(getattr(policy, "reset", None)):
            policy.reset()  # a stateful policy (a lawnmower's waypoint) starts over
        frame(obs)
        return obs

    def frame(obs: np.ndarray) -> None:
        nonlocal frames
        header = [f"episode {started_episodes}"] if episodes > 1 or started_episodes > 1 else []
        writer.append_data(renderer.render(camera, overlay_lines=renderer.overlay_lines() + header))
        frames += 1

    try:
        for _ in range(episodes):
            obs = start_episode()
            for taken in range(steps):
                actions = np.asarray(policy(obs), dtype=np.float64).reshape(env.num_drones, 3)
                obs, _, terminated, truncated, infos = env.step(actions)
                renderer.record()
                frame(obs)
                if not (terminated or truncated):
                    continue
                reason = end_reason(terminated, infos[0]["crash"], infos[0]["step"], env.config.max_steps)
                if stop_at_episode_end or taken == steps - 1:
                    log.info("episode %d ended: %s", started_episodes, reason)
                    break
                log.info(
                    "episode %d ended: %s; episode %d continues the video (%d of %d steps left)",
                    started_episodes,
                    reason,
                    started_episodes + 1,
                    steps - taken - 1,
                    steps,
                )
                obs = start_episode()
    except BrokenPipeError:
        failed = True
        raise ValueError(f"ffmpeg stopped writing {str(out_path)!r} (disk full, or removed?)") from None
    finally:
        renderer.close()
        env.close()
        try:
            writer.close()
        except Exception:  # ffmpeg's own complaint about the pipe that broke above
            if not failed:
                raise
    elapsed = time.perf_counter() - started
    log.info(
        "wrote %s: %d frames %d x %d in %.1f s (%.1f frames/s)",
        out_path,
        frames,
        width,
        height,
        elapsed,
        frames / max(elapsed, 1e-9),
    )
    return out_path
