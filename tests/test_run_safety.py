"""Nothing lost: the run-folder lock, SIGINT/SIGTERM checkpoints, a torn metrics row, the
run's config written atomically and checked on resume, one-line errors for bad configs, and
bit-for-bit resume (a run stopped, killed or split and resumed writes the very rows of the
run never interrupted)."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from uavfire.cli import main
from uavfire.rendering import RenderOptions
from uavfire.training.checkpoints import RunLock, latest_checkpoint

TINY = {"net_arch": [8, 8], "batch_size": 16, "buffer_size": 3000, "checkpoint_every": 100}
ARGS = ["train", "--scenario", "6", "--max-steps", "8", "--learning-starts", "16", "--no-video"]


def _config(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return path


def _train(tmp_path: Path, out: Path, *extra: str) -> int:
    return main([*ARGS, "--config", str(_config(tmp_path)), "--out", str(out), *extra])


def _episodes(out: Path) -> list[int]:
    with open(out / "metrics.csv", newline="") as handle:
        return [int(row["episode"]) for row in csv.DictReader(handle)]


# Bit-for-bit: checkpoints every other episode, top-up updates and two curriculum levels
# inside the run, so that every piece of learner state is exercised across a resume.
EXACT = {**TINY, "checkpoint_every": 2, "min_updates_per_episode": 10, "episodes_per_level": 3}
REFERENCE_EPISODES = 20


def _exact_config(tmp_path: Path) -> Path:
    path = tmp_path / "exact.yaml"
    path.write_text(yaml.safe_dump(EXACT))
    return path


def _exact_train(tmp_path: Path, out: Path, *extra: str) -> int:
    return main([*ARGS, "--config", str(_exact_config(tmp_path)), "--out", str(out), *extra])


def _rows(out: Path) -> list[dict[str, str]]:
    """metrics.csv without the wall-clock column, the only one a resume may change."""
    with open(out / "metrics.csv", newline="") as handle:
        return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(handle)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> list[dict[str, str]]:
    """The rows of a run of ``REFERENCE_EPISODES`` episodes never interrupted."""
    tmp_path = tmp_path_factory.mktemp("reference")
    out = tmp_path / "run"
    assert _exact_train(tmp_path, out, "--episodes", str(REFERENCE_EPISODES)) == 0
    rows = _rows(out)
    assert len(rows) == REFERENCE_EPISODES and float(rows[-1]["critic_loss"]) > 0
    assert len({row["curriculum_level"] for row in rows}) == 5
    return rows


def _exact_child(tmp_path: Path, out: Path) -> subprocess.Popen:
    """``uavfire train`` of the reference's settings in a child process, stopped or killed
    by the test once it has written three episodes."""
    command = [sys.executable, "-m", "uavfire.cli", *ARGS, "--config", str(_exact_config(tmp_path))]
    command += ["--out", str(out), "--episodes", str(REFERENCE_EPISODES), "--checkpoint-every", "1"]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.time() + 120
    while time.time() < deadline and process.poll() is None:
        if (out / "metrics.csv").exists() and len(_episodes(out)) >= 3:
            break
        time.sleep(0.1)
    assert process.poll() is None, "the child finished before the test could stop it"
    return process


def test_a_second_training_in_a_locked_folder_is_a_one_line_error(tmp_path: Path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    lock = RunLock(out)
    lock.acquire()
    try:
        assert _train(tmp_path, out, "--episodes", "1") == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "in use by another uavfire train" in err[0] and str(os.getpid()) in err[0]
        assert not (out / "metrics.csv").exists()
    finally:
        lock.release()
    assert RunLock(out).holder() is None
    assert _train(tmp_path, out, "--episodes", "1") == 0


def test_sigint_checkpoints_and_the_run_resumes_bit_for_bit(tmp_path: Path, reference):
    out = tmp_path / "run"
    process = _exact_child(tmp_path, out)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert "finishing the episode under way" in err and "stopped by SIGINT" in err and "--resume" in err
    checkpoint = latest_checkpoint(out)
    assert checkpoint is not None
    done = int(checkpoint.name.split("-")[1])
    assert 3 <= done < REFERENCE_EPISODES and _episodes(out) == list(range(done))
    assert _exact_train(tmp_path, out, "--episodes", str(REFERENCE_EPISODES), "--resume") == 0
    assert _rows(out) == reference


def test_a_killed_run_resumes_bit_for_bit(tmp_path: Path, reference):
    out = tmp_path / "run"
    process = _exact_child(tmp_path, out)
    process.kill()
    process.communicate(timeout=60)
    done = int(latest_checkpoint(out).name.split("-")[1])
    assert done < REFERENCE_EPISODES
    assert _exact_train(tmp_path, out, "--episodes", str(REFERENCE_EPISODES), "--resume") == 0
    assert _rows(out) == reference


def test_a_run_split_in_two_is_bit_for_bit_the_uninterrupted_one(tmp_path: Path, reference):
    out = tmp_path / "run"
    assert _exact_train(tmp_path, out, "--episodes", "4") == 0  # ends mid-level, after a warm-up
    assert _rows(out) == reference[:4]
    assert _exact_train(tmp_path, out, "--episodes", "9", "--resume") == 0
    assert _rows(out) == reference[:9]


def test_a_second_signal_stops_after_the_step(tmp_path: Path):
    out = tmp_path / "run"
    process = _exact_child(tmp_path, out)
    process.send_signal(signal.SIGINT)  # two kinds, so that the kernel cannot merge them
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 143, err
    assert "stopping mid-episode" in err and latest_checkpoint(out) is not None
    assert _exact_train(tmp_path, out, "--episodes", str(_episodes(out)[-1] + 2), "--resume") == 0


def test_a_torn_last_metrics_row_is_repaired_on_resume(tmp_path: Path):
    out = tmp_path / "run"
    assert _train(tmp_path, out, "--episodes", "2") == 0
    with open(out / "metrics.csv", "a") as handle:
        handle.write("2,13.5,8,0")  # a kill mid-write
    assert _train(tmp_path, out, "--episodes", "4", "--resume") == 0
    assert _episodes(out) == [0, 1, 2, 3]
    assert "torn row" in (out / "train.log").read_text()


@pytest.mark.parametrize(
    "content, message",
    [("", "not a complete run config"), ("scenario: [", "not valid YAML"), ("scenario: 2\n", "missing")],
)
def test_resume_refuses_an_emptied_or_broken_config(tmp_path: Path, capsys, content, message):
    out = tmp_path / "run"
    assert _train(tmp_path, out, "--episodes", "1") == 0
    (out / "config.yaml").write_text(content)
    capsys.readouterr()
    assert _train(tmp_path, out, "--episodes", "2", "--resume") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_malformed_yaml_config_is_a_one_line_error(tmp_path: Path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("episodes: [1, 2\n")
    assert main(["train", "--config", str(bad), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not valid YAML" in err[0]


def test_checkpoint_every_is_a_flag_and_the_config_is_written_atomically(tmp_path: Path):
    out = tmp_path / "run"
    assert _train(tmp_path, out, "--episodes", "2", "--checkpoint-every", "1") == 0
    assert yaml.safe_load((out / "config.yaml").read_text())["checkpoint_every"] == 1
    assert not list(out.glob(".config.yaml.tmp"))


@pytest.mark.parametrize(
    "yaml_text, flags, message",
    [
        ("episodes: 2.7\n", [], "episodes must be an integer"),
        ("env_overrides: {fire_radus: 1.0}\n", [], "env_overrides: unknown override"),
        ("env_overrides: [1, 2]\n", [], "env_overrides must be a mapping"),
        ("", ["--seed", "-1"], "seed must be an integer >= 0"),
    ],
)
def test_a_bad_start_is_one_line_and_leaves_no_folder(tmp_path: Path, capsys, yaml_text, flags, message):
    config = tmp_path / "c.yaml"
    config.write_text(yaml_text)
    out = tmp_path / "run"
    assert main(["train", "--config", str(config), "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_a_failure_while_setting_up_removes_the_new_folder(tmp_path: Path, monkeypatch):
    from uavfire.training import trainer

    def broken(self):
        raise RuntimeError("no simulator")

    monkeypatch.setattr(trainer.Trainer, "_make_env", broken)
    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="no simulator"):
        _train(tmp_path, out, "--episodes", "1")
    assert not out.exists()


# ------------------------------------------------------------------ one-line errors, continued
def _refusing_folder() -> Path:
    """A folder that refuses new files even to root (sysfs), or skip."""
    folder = Path("/sys")
    try:
        (folder / ".uavfire-probe").touch()
    except OSError:
        return folder
    (folder / ".uavfire-probe").unlink()
    pytest.skip("no folder here refuses writes")


def _one_line_error(capsys, code: int) -> str:
    assert code != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.mark.parametrize("where", ["file", "under-file", "refused"])
def test_a_bad_out_folder_is_one_line_and_nothing_is_made(tmp_path: Path, capsys, where):
    afile = tmp_path / "afile"
    afile.write_text("x")
    out = {"file": afile, "under-file": afile / "run", "refused": None}[where]
    if out is None:
        out = _refusing_folder() / "uavfire-run"
    message = _one_line_error(capsys, _train(tmp_path, out, "--episodes", "1"))
    assert "--out" in message and str(out) in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "tiny.yaml"] and afile.read_text() == "x"


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"fire_radius": float("inf")}, "fire_radius must be a finite number > 0"),
        ({"sensor_range": -3}, "sensor_range must be a finite number >= 0"),
        ({"disabled_rewards": "exploration"}, "disabled_rewards must be a list of reward components"),
        ({"disabled_rewards": ["exploraton"]}, "unknown reward component(s) ['exploraton']"),
        ({"crash_probability": "0.1"}, "crash_probability must be a finite number >= 0 and <= 1"),
        ({"max_visible_fires": 2.5}, "max_visible_fires must be an integer"),
        ({"spawn_x": [2, 18, 3]}, "spawn_x must hold 2 values"),
        ({"num_fires": 3}, "num_fires does nothing in scenario 6"),
        ({"layout": "wall", "wall_spacing": 0.1}, "lights 100 fires at reset, more than fire_pool_size 32"),
        ({"dynamics_params": {"max_horizontal_speed": "fast"}}, "max_horizontal_speed must be a number"),
    ],
)
def test_bad_env_overrides_are_one_line_before_any_folder(tmp_path: Path, capsys, overrides, message):
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump({"env_overrides": overrides}))
    out = tmp_path / "run"
    code = main([*ARGS, "--episodes", "1", "--config", str(config), "--out", str(out)])
    line = _one_line_error(capsys, code)
    assert "env_overrides" in line and message in line, line
    assert not out.exists()


def test_overrides_are_checked_where_they_are_declared():
    from uavfire.env import FireTeamEnv, parallel_env
    from uavfire.reward import RewardConfig
    from uavfire.scenarios import get_scenario
    from uavfire.task import TaskConfig

    with pytest.raises(ValueError, match="fire_radius must be a finite number > 0 and <= 5, got inf"):
        get_scenario(1).with_overrides(fire_radius=float("inf"))
    with pytest.raises(ValueError, match="sensor_range must be a finite number >= 0 and <= 1000, got -3"):
        TaskConfig(sensor_range=-3)
    with pytest.raises(ValueError, match="curriculum_level must be an integer >= 1 and <= 5, got True"):
        TaskConfig(curriculum_level=True)
    with pytest.raises(ValueError, match="collision_penalty must be a finite number >= 0, got nan"):
        RewardConfig(collision_penalty=float("nan"))
    with pytest.raises(ValueError, match=r"\(a string: YAML reads 1e-3 as text, write 1.0e-3\)"):
        RewardConfig(energy_weight="1e-3")
    assert RewardConfig(disabled_rewards=["exploration"]).disabled_rewards == ("exploration",)
    # the override example of docs/environment.md: num_fires applies to the layouts that read
    # it, and is refused elsewhere
    with pytest.raises(ValueError, match=r"num_fires does nothing in scenario 2 .*line and random.*3, 4"):
        parallel_env(2, spread_probability=0.01, num_fires=3, fire_radius=0.4)
    env = FireTeamEnv(4, seed=0, num_fires=3, fire_radius=0.4)
    env.reset()
    assert len(env.snapshot()["fire_centers"]) == 3
    env.close()


def test_an_action_for_an_unknown_agent_is_refused():
    from uavfire.env import parallel_env

    env = parallel_env(1, seed=0)
    env.reset(seed=0)
    actions = {agent: [0.0, 0.0, 0.0] for agent in env.agents}
    with pytest.raises(ValueError, match=r"unknown agent\(s\) \['drone_7'\]"):
        env.step({**actions, "drone_7": [1.0, 0.0, 0.0]})
    with pytest.raises(ValueError, match="must be a dict"):
        env.step([[0.0, 0.0, 0.0]] * 2)
    env.step(actions)  # the refused calls changed nothing
    assert env.snapshot()["step"] == 1
    env.close()


def test_make_train_passes_any_flag_through():
    import shutil

    if shutil.which("make") is None:
        pytest.skip("no make here")
    root = Path(__file__).resolve().parent.parent
    result = subprocess.run(
        ["make", "-n", "-s", "train", "SCENARIO=2", "ARGS=--max-steps 40 --no-video"],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    command = result.stdout.strip().splitlines()[-1].split()
    expected = ["train", "--scenario", "2", "--max-steps", "40", "--no-video"]
    assert command[command.index("train") :] == expected


# ------------------------------------------------------------------ render --steps N
def _into_the_fire(obs):
    """Both drones of scenario 6 fly at full speed at its central fire: a crash within ~6 steps."""
    import numpy as np

    actions = np.zeros((len(obs), 3), dtype=np.float32)
    actions[0::2, 0] = 1.0
    actions[1::2, 0] = -1.0
    return actions


def test_render_fills_its_steps_with_the_next_episode_and_says_why(tmp_path: Path, caplog):
    import imageio.v3 as iio

    from uavfire.viz import video

    small = {"options": RenderOptions(64, 48), "env_overrides": {"crash_probability": 0.0}}
    caplog.set_level("INFO", logger="uavfire.viz.video")
    path = video.record_episodes(6, _into_the_fire, tmp_path / "on.mp4", steps=14, **small)
    ends = [r.getMessage() for r in caplog.records if "ended: crash (fire) at step" in r.getMessage()]
    assert ends and "continues the video" in ends[0]
    resets = 1 + sum("continues the video" in message for message in ends)
    assert len(iio.imread(path)) == 14 + resets  # every step, and a frame at each reset
    first = int(ends[0].split("at step ")[1].split(";")[0])
    caplog.clear()
    path = video.record_episodes(
        6, _into_the_fire, tmp_path / "stop.mp4", steps=14, stop_at_episode_end=True, **small
    )
    assert len(iio.imread(path)) == first + 1
    assert [r.getMessage() for r in caplog.records if "ended:" in r.getMessage()] == [
        f"episode 1 ended: crash (fire) at step {first}"
    ]


def test_render_says_when_the_step_limit_ends_an_episode(tmp_path: Path, caplog):
    import imageio.v3 as iio
    import numpy as np

    from uavfire.viz import video

    caplog.set_level("INFO", logger="uavfire.viz.video")
    hover = lambda obs: np.zeros((len(obs), 3), dtype=np.float32)  # noqa: E731
    overrides = {"max_steps": 3, "crash_probability": 0.0}
    path = video.record_episodes(
        1, hover, tmp_path / "v.mp4", steps=5, options=RenderOptions(64, 48), env_overrides=overrides
    )
    assert len(iio.imread(path)) == 5 + 2
    messages = [r.getMessage() for r in caplog.records]
    assert any("episode 1 ended: step limit (3) reached at step 3; episode 2" in m for m in messages)


@pytest.mark.parametrize("where", ["folder", "under-file", "refused"])
def test_an_unwritable_render_path_is_one_line_before_any_frame(tmp_path: Path, capsys, where):
    afile = tmp_path / "afile"
    afile.write_text("x")
    (tmp_path / "x.mp4").mkdir()
    out = {"folder": tmp_path / "x.mp4", "under-file": afile / "v.mp4", "refused": None}[where]
    if out is None:
        out = _refusing_folder() / "v.mp4"
    argv = ["render", "--scenario", "1", "--policy", "orbit", "--out", str(out), "--steps", "2"]
    message = _one_line_error(capsys, main([*argv, "--width", "64", "--height", "48"]))
    assert "--out" in message and str(out) in message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "x.mp4"]
    assert not list((tmp_path / "x.mp4").iterdir())


def test_eval_checks_its_output_files_before_the_episodes(tmp_path: Path, capsys):
    (tmp_path / "adir").mkdir()
    argv = ["eval", "--scenario", "1", "--policy", "random", "--episodes", "100000"]
    message = _one_line_error(capsys, main([*argv, "--json", str(tmp_path / "adir")]))
    assert "--json" in message and "is a folder" in message
    message = _one_line_error(capsys, main([*argv, "--seed", "-2"]))
    assert "--seed must be >= 0" in message


def test_every_train_config_field_has_a_rule():
    from uavfire.models.config import RULES, field_names

    assert set(RULES) | {"scenario", "env_overrides"} == set(field_names())
