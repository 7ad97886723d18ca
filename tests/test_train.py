"""The training pipeline: a tiny real run, its artefacts, resume, figures and bad input."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from uavfire.cli import main
from uavfire.models.config import TrainConfig, from_mapping, load_yaml
from uavfire.training.checkpoints import latest_checkpoint
from uavfire.training.metrics import METRIC_COLUMNS

TINY = {
    "net_arch": [16, 16],
    "batch_size": 32,
    "checkpoint_every": 2,
    "trajectory_every": 2,
    "buffer_size": 5000,
    "env_overrides": {"crash_probability": 0.0},
}


def tiny_config(tmp_path: Path, **extra) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump({**TINY, **extra}))
    return path


def train(tmp_path: Path, out: Path, *extra: str) -> int:
    args = ["train", "--scenario", "6", "--max-steps", "15", "--learning-starts", "40", "--no-video"]
    return main([*args, "--config", str(tiny_config(tmp_path)), "--out", str(out), *extra])


def read_metrics(out: Path) -> list[dict[str, str]]:
    with open(out / "metrics.csv", newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    tmp_path = tmp_path_factory.mktemp("tiny")
    out = tmp_path / "run"
    assert train(tmp_path, out, "--episodes", "5") == 0
    return out


def test_tiny_run_writes_every_artefact(tiny_run: Path):
    config = yaml.safe_load((tiny_run / "config.yaml").read_text())
    assert config["scenario"] == 6 and config["episodes"] == 5 and config["max_steps"] == 15
    assert config["net_arch"] == [16, 16]
    rows = read_metrics(tiny_run)
    assert list(rows[0]) == list(METRIC_COLUMNS)
    assert [int(row["episode"]) for row in rows] == [0, 1, 2, 3, 4]
    for row in rows:
        assert 1 <= int(row["length"]) <= 15
        assert row["crash"] in ("", "fire", "boundary", "random")
        success = int(row["success"]) == 1
        assert success == (int(row["length"]) == 15 and row["crash"] == "" and int(row["fires_seen"]) > 0)
        terms = sum(float(value) for key, value in row.items() if key.startswith("reward_"))
        assert terms == pytest.approx(float(row["reward"]), abs=1e-6)
    # Updates start after the 40-transition warm-up: later episodes carry losses.
    assert np.isfinite(float(rows[-1]["critic_loss"]))
    # Executed actions by APE2 candidate family: empty in the random warm-up, then summing to 1;
    # an episode the actor flew alone executed the actor's action only.
    shares = [name for name in METRIC_COLUMNS if name.startswith("share_")]
    assert shares == [f"share_{name}" for name in ("actor", "scaled", "noisy", "heuristic", "search")]
    assert all(rows[0][name] == "" for name in [*shares, "actor_flown"])
    for row in rows[2:]:
        assert sum(float(row[name]) for name in shares) == pytest.approx(1.0, abs=1e-5)
        assert row["actor_flown"] in ("0", "1")
        if row["actor_flown"] == "1":
            assert float(row["share_actor"]) == 1.0
    checkpoint = latest_checkpoint(tiny_run)
    assert checkpoint is not None and checkpoint.name == "ep-00005"
    assert {p.name for p in checkpoint.iterdir()} == {"model.zip", "replay.npz", "state.json", "rng.npz"}
    assert not list((tiny_run / "checkpoints").glob(".*tmp"))
    assert any((tiny_run / "tensorboard").glob("events.out.tfevents.*"))
    figures = {p.name for p in (tiny_run / "figures").glob("*.png")}
    assert figures == {"fig2_losses.png", "fig3_training.png", "fig4_distance.png", "fig5_trajectories.png"}
    trajectories = sorted(p.name for p in (tiny_run / "trajectories").glob("*.npz"))
    assert trajectories == ["episode_00000.npz", "episode_00002.npz", "episode_00004.npz"]
    with np.load(tiny_run / "trajectories" / "episode_00000.npz") as data:
        assert data["positions"].shape[1:] == (2, 3)
    assert "checkpoint" in (tiny_run / "train.log").read_text()


def test_every_checkpoint_keeps_its_policy(tiny_run: Path):
    from uavfire.models.files import load_team_policy

    kept = sorted(p.name for p in (tiny_run / "models").iterdir())
    assert {"ep-00002.zip", "ep-00004.zip", "ep-00005.zip"} <= set(kept)
    assert [p.name for p in (tiny_run / "checkpoints").glob("ep-*")] == [latest_checkpoint(tiny_run).name]
    policy = load_team_policy(tiny_run / "models" / "ep-00002.zip", 6)
    assert policy(np.zeros((2, 61), dtype=np.float32)).shape == (2, 3)


def test_resume_appends_each_episode_once(tiny_run: Path, tmp_path: Path):
    # As if a run had been killed after writing episodes past its checkpoint:
    with open(tiny_run / "metrics.csv", "a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=METRIC_COLUMNS)
        writer.writerow({name: 5 if name == "episode" else 0 for name in METRIC_COLUMNS})
    assert train(tmp_path, tiny_run, "--episodes", "8", "--resume") == 0
    episodes = [int(row["episode"]) for row in read_metrics(tiny_run)]
    assert episodes == list(range(8))
    assert latest_checkpoint(tiny_run).name == "ep-00008"
    assert "resumed from" in (tiny_run / "train.log").read_text()
    assert yaml.safe_load((tiny_run / "config.yaml").read_text())["episodes"] == 8


def test_resume_continues_the_curriculum_and_normaliser(tmp_path: Path):
    out = tmp_path / "run"
    extra = ("--episodes-per-level", "2")
    assert train(tmp_path, out, "--episodes", "3", *extra) == 0
    import json

    state = json.loads((latest_checkpoint(out) / "state.json").read_text())
    assert state["episode"] == 3
    assert state["env"]["sims"][0]["reward"]["normalizer"]["count"] > 0
    assert train(tmp_path, out, "--episodes", "6", "--resume", *extra) == 0
    levels = [int(row["curriculum_level"]) for row in read_metrics(out)]
    assert levels == [1, 1, 2, 2, 3, 3]


def test_plain_td3_and_video_failure_keep_the_run(tmp_path: Path, monkeypatch):
    import uavfire.viz.video

    def broken(*args, **kwargs):
        raise RuntimeError("no GL here")

    monkeypatch.setattr(uavfire.viz.video, "record_episodes", broken)
    out = tmp_path / "run"
    args = ["train", "--scenario", "6", "--max-steps", "10", "--learning-starts", "20", "--episodes", "2"]
    assert main([*args, "--no-ape2", "--config", str(tiny_config(tmp_path)), "--out", str(out)]) == 0
    assert yaml.safe_load((out / "config.yaml").read_text())["ape2"] is False
    assert len(read_metrics(out)) == 2
    assert "video failed" in (out / "train.log").read_text()


def test_figures_command_redraws_a_run(tiny_run: Path, capsys):
    for png in (tiny_run / "figures").glob("*.png"):
        png.unlink()
    assert main(["figures", "run", str(tiny_run)]) == 0
    assert len(list((tiny_run / "figures").glob("*.png"))) == 4


def test_a_model_file_is_read_once_and_its_networks_built_without_a_simulator(tiny_run: Path, monkeypatch):
    import uavfire.models.files as files
    from uavfire.evaluation import checkpoint_policy

    reads = []
    read_metadata = files._read_metadata
    monkeypatch.setattr(files, "_read_metadata", lambda path: reads.append(path) or read_metadata(path))

    def no_simulator(*args, **kwargs):
        raise AssertionError("a simulator was built for the networks")

    monkeypatch.setattr(files, "make_vec_env", no_simulator)
    model = files.ModelFile.read(latest_checkpoint(tiny_run) / "model.zip")
    assert model.config.scenario == 6 and model.spec is not None
    assert model.env_overrides == {"observe_velocity": True, "crash_probability": 0.0}
    factory, overrides = checkpoint_policy(model.path, 6, max_steps=15)
    assert len(reads) == 2  # ModelFile.read above, and once for the policy
    assert overrides == {**model.env_overrides, "max_steps": 15}
    assert factory(None, 0).model.observation_space.shape == (model.spec.size,)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--scenario", "9"], "scenario must be one of"),
        (["train", "--config", "/no/such/file.yaml"], "config file not found"),
        (["train", "--resume", "--out", "{tmp}/empty"], "no checkpoint to resume from"),
        (["train", "--resume"], "--resume needs --out"),
        (["train", "--config", "{tmp}/bad.yaml"], "unknown config key(s) ['colour']"),
        (["figures", "run", "{tmp}/empty"], "no metrics.csv"),
    ],
)
def test_bad_input_is_one_line_and_nonzero(tmp_path: Path, argv, message):
    (tmp_path / "empty").mkdir()
    (tmp_path / "bad.yaml").write_text("colour: red\nepisodes: 3\n")
    argv = [arg.replace("{tmp}", str(tmp_path)) for arg in argv]
    result = subprocess.run(
        [sys.executable, "-c", "import sys; from uavfire.cli import main; sys.exit(main())", *argv],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def test_existing_run_folder_needs_resume(tiny_run: Path, capsys):
    assert main(["train", "--scenario", "6", "--out", str(tiny_run)]) == 2
    assert "--resume" in capsys.readouterr().err


def test_config_curriculum_and_validation(tmp_path: Path):
    config = TrainConfig()
    assert [config.level(e) for e in (0, 199, 200, 799, 800, 999, 5000)] == [1, 1, 2, 4, 5, 5, 5]
    assert config.learning_starts == 20_000 and config.episodes == 1000 and config.max_steps == 300
    with pytest.raises(ValueError, match="unknown config key"):
        from_mapping({"epsiodes": 3})
    with pytest.raises(ValueError, match="device"):
        from_mapping({"device": "tpu"})
    path = tmp_path / "c.yaml"
    path.write_text("episodes: 7\nnet_arch: [8, 8]\n")
    loaded = load_yaml(path)
    assert loaded.episodes == 7 and loaded.net_arch == (8, 8)


def test_checkpoint_loads_as_a_team_policy(tiny_run: Path):
    from uavfire.env import FireTeamEnv
    from uavfire.models.files import load_team_policy

    model_zip = latest_checkpoint(tiny_run) / "model.zip"
    # The run observed the env's velocity (the default); its config says so.
    env = FireTeamEnv(6, seed=0, max_steps=15, observe_velocity=True)
    assert env.observation_size == 61
    obs, _ = env.reset()
    for scenario in (6, None):  # APE2 selection, then the actor alone
        policy = load_team_policy(model_zip, scenario)
        for _ in range(3):
            actions = policy(obs)
            assert actions.shape == (2, 3) and np.all(np.abs(actions) <= 1.0)
            obs, _, terminated, truncated, _ = env.step(actions)
            if terminated or truncated:
                obs, _ = env.reset()
    with pytest.raises(FileNotFoundError):
        load_team_policy(tiny_run / "no-such-model.zip")


def test_a_model_carries_its_observation_spec_and_refuses_another(tiny_run: Path, tmp_path: Path):
    import shutil

    from uavfire.env import FireTeamEnv
    from uavfire.models.files import ModelFile, load_team_policy

    alone = tmp_path / "elsewhere" / "model.zip"
    alone.parent.mkdir()
    shutil.copy2(latest_checkpoint(tiny_run) / "model.zip", alone)
    spec = ModelFile.read(alone).spec
    trained = FireTeamEnv(6, max_steps=15, observe_velocity=True, crash_probability=0.0)
    assert spec == trained.observation_spec
    policy = load_team_policy(alone, 6)
    assert policy.observation_spec == spec
    with pytest.raises(ValueError) as error:
        load_team_policy(alone, 6, env_overrides={"observe_velocity": True, "fire_radius": 0.5})
    message = str(error.value)
    assert "\n" not in message and "fire_radius: 2.5 vs 0.5" in message and str(alone) in message
    with pytest.raises(ValueError, match="observe_velocity: True vs False"):
        load_team_policy(alone, 6, env_overrides={})
