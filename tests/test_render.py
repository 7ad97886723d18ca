"""Off-screen rendering: MP4s that read back, frames that show the scene and change with
it, the scenario pictures, the CLI, and the message when no GL backend works."""

from __future__ import annotations

import os
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest

from uavfire import glbackend, rendering
from uavfire.cli import main
from uavfire.glbackend import BACKENDS, default_backend, library_missing
from uavfire.rendering import RenderOptions
from uavfire.viz import video

SMALL = {"width": 160, "height": 120}


def towards_centre(obs: np.ndarray) -> np.ndarray:
    """Drone 0 flies +x, drone 1 flies -x, at half speed: they move, nothing crashes in 10 steps."""
    actions = np.zeros((len(obs), 3), dtype=np.float32)
    actions[0::2, 0] = 0.5
    actions[1::2, 0] = -0.5
    return actions


def changed_pixels(before: np.ndarray, after: np.ndarray, below_row: int = 40) -> int:
    """Pixels under the overlay's rows that changed clearly (by more than 40 of 255)."""
    difference = np.abs(after.astype(int) - before.astype(int))[below_row:].max(axis=2)
    return int((difference > 40).sum())


def test_mp4_reads_back_with_frame_count_and_size(tmp_path):
    path = video.record_episodes(
        1,
        towards_centre,
        tmp_path / "clip.mp4",
        steps=9,
        fps=10,
        env_overrides={"crash_probability": 0.0},
        options=RenderOptions(**SMALL),
    )
    frames = iio.imread(path)
    assert frames.shape == (10, 120, 160, 3)  # the reset frame and one per step
    assert min(frame.std() for frame in frames) > 10.0  # not flat
    assert changed_pixels(frames[0], frames[-1]) > 20, "the drones moved, so the picture must change"


def test_episodes_follow_each_other(tmp_path):
    path = video.record_episodes(
        6, towards_centre, tmp_path / "two.mp4", episodes=2, steps=2, options=RenderOptions(96, 64)
    )
    assert iio.imread(path).shape == (6, 64, 96, 3)


def test_env_render_hooks_keep_trails_and_frames_change(make_env):
    env = make_env(1, seed=0)
    env.reset(seed=0)
    first = env.render(camera="top", **SMALL)
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8
    for _ in range(5):
        env.step(towards_centre(np.zeros((2, 58))))
    moved = env.render(camera="top", **SMALL)
    assert changed_pixels(first, moved) > 20
    renderer = env._renderer
    assert [len(trail) for trail in renderer._trails] == [6, 6]  # reset + 5 steps
    env.reset(seed=1)
    assert [len(trail) for trail in renderer._trails] == [1, 1]


def test_fires_glow_orange_red_and_parked_fires_stay_invisible(make_env):
    env = make_env(6, seed=0)  # one fire of radius 2.5 at the centre
    env.reset(seed=0)
    renderer = rendering.SceneRenderer(env.physics, **SMALL)
    try:
        frame = renderer.render("top", env.overlay())
        red, green, blue = frame[60, 80].astype(int)  # the fire's top, in the middle of the top view
        assert red > 200 and red > green + 60 and green > blue, (red, green, blue)
        scene = renderer._renderer.scene
        geom_type = int(rendering.mujoco.mjtObj.mjOBJ_GEOM)
        shown = [
            scene.geoms[i]
            for i in range(scene.ngeom)
            if scene.geoms[i].objtype == geom_type
            and env.physics.geom_is_fire[scene.geoms[i].objid]
            and scene.geoms[i].rgba[3] > 0
        ]
        assert len(shown) == 1 and shown[0].pos[2] > 0
    finally:
        renderer.close()


def test_overlay_names_scenario_step_and_progress(make_env):
    env = make_env(5, seed=0)
    env.reset(seed=0)
    renderer = rendering.SceneRenderer(env.physics, **SMALL)
    try:
        overlay = env.overlay()
        lines = overlay.lines
        assert lines[0].startswith("Scenario 5")
        assert "step 0/300" in lines[1]
        assert "fires seen" in lines[2] and "/20" in lines[2] and "tiles viewed" in lines[2]
        assert overlay.fire_centres.shape == (20, 2)
        plain = renderer.render("overview", rendering.Overlay(fire_centres=overlay.fire_centres))
        written = renderer.render("overview", overlay)
        assert np.abs(written.astype(float) - plain.astype(float))[:30, :80].mean() > 5.0
    finally:
        renderer.close()


def test_bad_sizes_and_cameras_are_errors(tmp_path, make_env):
    with pytest.raises(ValueError, match="even"):
        video.record_episodes(
            1, towards_centre, tmp_path / "odd.mp4", steps=1, options=RenderOptions(161, 120)
        )
    env = make_env(1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="unknown camera"):
        env.render(camera="side", **SMALL)
    assert env.render(camera="chase", **SMALL).shape == (120, 160, 3)


def test_policies_by_name():
    obs = np.zeros((2, 58), dtype=np.float32)
    for name in ("random", "lawnmower", "orbit"):
        actions = np.asarray(video.make_policy(name, scenario=6, seed=0)(obs))
        assert actions.shape == (2, 3) and np.all(np.abs(actions) <= 1.0), name
    with pytest.raises(ValueError, match="unknown policy"):
        video.make_policy("spiral", scenario=1)


def test_cli_render_and_its_errors(tmp_path, capsys):
    out = tmp_path / "cli.mp4"
    argv = ["render", "--scenario", "1", "--policy", "orbit", "--out", str(out), "--steps", "3"]
    assert main([*argv, "--width", "96", "--height", "64"]) == 0
    assert iio.imread(out).shape[1:] == (64, 96, 3)
    assert main(["render", "--scenario", "1", "--policy", "orbit", "--out", str(tmp_path / "x.avi")]) == 2
    assert "must end in .mp4" in capsys.readouterr().err
    missing = tmp_path / "nothing.zip"
    assert main(["render", "--scenario", "1", "--checkpoint", str(missing), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    untrained = tmp_path / "untrained.mp4"
    argv = ["render", "--scenario", "6", "--policy", "untrained", "--out", str(untrained), "--steps", "2"]
    assert main([*argv, "--width", "96", "--height", "64"]) == 0
    assert iio.imread(untrained).shape == (3, 64, 96, 3)  # the reset frame and one per step
    assert main([*argv, "--recipe", str(tmp_path / "none.yaml")]) == 2
    assert "is not a file" in capsys.readouterr().err


def test_scenario_pictures_and_sheet(tmp_path):
    from uavfire.viz.scenario_figures import SHEET_NAME, write_scenario_figures

    paths = write_scenario_figures(tmp_path, [1, 6], options=RenderOptions(160, 120))
    assert [p.name for p in paths] == ["scenario_1.png", "scenario_6.png", SHEET_NAME]
    for path in paths[:2]:
        picture = iio.imread(path)
        assert picture.shape[:2] == (120, 160) and picture.std() > 10.0
    sheet = iio.imread(paths[-1])
    assert sheet.shape[0] > 120 and sheet.shape[1] > 3 * 160


# ------------------------------------------------------------------------ GL backend
def test_default_backend_is_one_that_loads():
    backend = default_backend()
    assert backend in BACKENDS
    if any(library_missing(b) is None for b in BACKENDS):
        assert library_missing(backend) is None


def test_no_backend_names_the_missing_packages(monkeypatch):
    monkeypatch.setattr(glbackend, "_backend_checked", None)
    monkeypatch.setattr(glbackend, "bound_backend", lambda: "egl")
    monkeypatch.setattr(glbackend, "_try_current_backend", lambda: "ImportError: libEGL.so.1 not found")
    monkeypatch.setattr(glbackend, "library_missing", lambda backend: f"lib{backend} not found")
    osmesa_missing = "its library does not load: libOSMesa.so.8"
    monkeypatch.setattr(glbackend, "probe_backend", lambda backend: osmesa_missing)
    with pytest.raises(rendering.GLBackendError) as caught:
        glbackend.ensure_gl_backend()
    message = str(caught.value)
    assert "libegl1" in message and "libegl-mesa0" in message and "libosmesa6" in message
    assert "apt-get install" in message


def test_a_working_fallback_is_named(monkeypatch):
    monkeypatch.setattr(glbackend, "_backend_checked", None)
    monkeypatch.setattr(glbackend, "bound_backend", lambda: "egl")
    monkeypatch.setattr(glbackend, "_try_current_backend", lambda: "RuntimeError: no EGL device")
    monkeypatch.setattr(glbackend, "library_missing", lambda backend: None)
    monkeypatch.setattr(glbackend, "probe_backend", lambda backend: None)
    with pytest.raises(rendering.GLBackendError, match="MUJOCO_GL=osmesa"):
        glbackend.ensure_gl_backend()


@pytest.mark.skipif(library_missing("osmesa") is None, reason="OSMesa is installed here, so it works")
def test_missing_osmesa_in_a_real_process_names_libosmesa6():
    code = (
        "import uavfire\n"
        "from uavfire.env import FireTeamEnv\n"
        "env = FireTeamEnv(1)\n"
        "env.reset(seed=0)\n"
        "env.render(width=32, height=32)\n"
    )
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    result = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert result.returncode != 0
    assert "GLBackendError" in result.stderr and "libosmesa6" in result.stderr, result.stderr[-2000:]
    assert "apt-get install libosmesa6" in result.stderr


def test_checkpoint_renders(tmp_path):
    gym = pytest.importorskip("gymnasium")
    sb3 = pytest.importorskip("stable_baselines3")

    class Rows(gym.Env):
        """One drone's spaces: what the VecEnv adapter gives SB3."""

        observation_space = gym.spaces.Box(0.0, 1.0, (58,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)

        def reset(self, *, seed=None, options=None):
            return np.zeros(58, np.float32), {}

        def step(self, action):
            return np.zeros(58, np.float32), 0.0, False, False, {}

    model = sb3.TD3("MlpPolicy", Rows(), policy_kwargs={"net_arch": [8]}, buffer_size=10, device="cpu")
    model.save(tmp_path / "model")
    from uavfire.models.files import load_team_policy

    with pytest.raises(ValueError, match="--trust-pickle"):  # a bare SB3 zip would be unpickled
        load_team_policy(tmp_path / "model", scenario=1)
    policy = load_team_policy(tmp_path / "model", scenario=1, trust_pickle=True)  # the .zip found
    actions = policy(np.zeros((2, 58), np.float32))
    assert actions.shape == (2, 3) and np.all(np.abs(actions) <= 1.0)
    path = video.record_episodes(1, policy, tmp_path / "ckpt.mp4", steps=2, options=RenderOptions(64, 48))
    assert iio.imread(path).shape == (3, 48, 64, 3)
    with pytest.raises(ValueError, match="cannot read model"):
        (tmp_path / "broken.zip").write_bytes(b"not a zip")
        load_team_policy(tmp_path / "broken.zip")


def test_figures_scenarios_command(tmp_path):
    from uavfire.cli import COMMANDS

    if "figures" not in COMMANDS:
        pytest.skip("the figures dispatcher is not registered")
    argv = [
        "figures",
        "scenarios",
        "--out",
        str(tmp_path),
        "--scenarios",
        "3",
        "--width",
        "80",
        "--height",
        "60",
    ]
    assert main(argv) == 0
    assert (tmp_path / "scenario_3.png").is_file() and (tmp_path / "scenarios.png").is_file()


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--scenarios", "9"], "scenario must be one of"),
        (["--scenarios", *["1"] * 9], "at most 8 fit the sheet"),
        (["--width", "0"], "--width must be 16..8192"),
        (["--num-drones", "0"], "--num-drones must be 1..16"),
        (["--camera", "nosuch", "--scenarios", "1", "--width", "32", "--height", "24"], "unknown camera"),
    ],
)
def test_figures_scenarios_refuses_bad_arguments_before_writing(tmp_path, capsys, extra, message):
    out = tmp_path / "new" / "figures"
    assert main(["figures", "scenarios", "--out", str(out), *extra]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "new").exists()
