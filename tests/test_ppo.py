"""The comparison learner, RLlib's multi-agent PPO (``uavfire ppo``): one tiny real iteration
end to end (train, the policy file, ``uavfire eval`` flying it), the policy file's round trip
against the module it came from, the curriculum of its env, and its refusals."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from uavfire.cli import main
from uavfire.models.config import TrainConfig
from uavfire.models.files import network_env
from uavfire.models.rllib import PolicyFile, load_policy, module_spec, save_policy
from uavfire.training.ppo import CurriculumParallelEnv, PPOSettings

TINY = ["--max-steps", "12", "--train-batch-size", "48", "--minibatch-size", "24", "--num-epochs", "1"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A ``uavfire ppo`` run of one iteration on scenario 6 (48 env steps, tiny nets)."""
    folder = tmp_path_factory.mktemp("ppo")
    (folder / "tiny.yaml").write_text(yaml.safe_dump({"net_arch": [16, 16]}))
    argv = ["ppo", "--scenario", "6", "--iterations", "1", *TINY, "--config", str(folder / "tiny.yaml")]
    assert main([*argv, "--quiet", "--out", str(folder / "run")]) == 0
    return folder / "run"


def test_one_iteration_trains_and_eval_flies_the_policy(tiny_run: Path, tmp_path: Path):
    rows = list(csv.DictReader((tiny_run / "progress.csv").open()))
    assert len(rows) == 1 and rows[0]["iteration"] == "1" and int(rows[0]["env_steps"]) == 48
    stored = yaml.safe_load((tiny_run / "config.yaml").read_text())
    assert stored["learner"] == "rllib-ppo" and stored["recipe"]["net_arch"] == [16, 16]
    assert stored["ppo"]["train_batch_size"] == 48 and stored["recipe"]["max_steps"] == 12
    policy = tiny_run / "models" / "policy.pt"
    out = tmp_path / "eval.json"
    argv = ["eval", "--scenario", "6", "--checkpoint", str(policy), "--episodes", "2", "--max-steps", "10"]
    assert main([*argv, "--workers", "1", "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert summary["episodes"] == 2 and summary["episode_length"]["mean"] <= 10
    assert "candidate_shares" not in summary


def test_the_policy_flies_the_modules_mean_clipped(tmp_path: Path):
    config = TrainConfig(scenario=6, net_arch=(8, 8))
    size = network_env(config).observation_space.shape[0]
    torch.manual_seed(0)
    module = module_spec(config, size).build()
    with torch.no_grad():  # a large output bias, so that clipping shows
        next(p for n, p in module.named_parameters() if n.startswith("pi.") and n.endswith("bias"))[:3] = 3.0
    save_policy(tmp_path / "policy.pt", module, config, PPOSettings().to_dict())
    team, policy_file = load_policy(tmp_path / "policy.pt", 6)
    assert policy_file.recipe == config and policy_file.ppo["lr"] == PPOSettings().lr
    obs = np.random.default_rng(1).uniform(0, 1, (5, size)).astype(np.float32)
    with torch.no_grad():
        inputs = module.forward_inference({"obs": torch.as_tensor(obs)})["action_dist_inputs"].numpy()
    assert inputs.shape == (5, 6)  # mean and log-std of 3 actions
    expected = np.clip(inputs[:, :3], -1.0, 1.0)
    np.testing.assert_array_equal(team(obs), expected)
    assert (team(obs) == 1.0).any()  # the bias pushed some past the box


def test_the_env_follows_the_recipes_curriculum():
    config = TrainConfig(scenario=6, max_steps=2, episodes_per_level=2)
    env = CurriculumParallelEnv(config, seed=0)
    levels = []
    for _ in range(5):
        _, infos = env.reset()
        levels.append(infos["drone_0"]["curriculum_level"])
        while env.agents:
            env.step({agent: np.zeros(3, np.float32) for agent in env.agents})
    env.close()
    assert levels == [1, 1, 2, 2, 3] == [config.level(k) for k in range(5)]


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"minibatch_size": 100, "train_batch_size": 50}, "minibatch_size (100) must be at most"),
        ({"minutes": 0.0}, "minutes must be a positive number"),
        ({"iterations": 0}, "iterations must be an int of at least 1"),
        ({"clip_param": -0.1}, "clip_param must be a positive number"),
    ],
)
def test_bad_settings_are_refused(changes: dict, message: str):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        PPOSettings(**changes)


def _one_line_error(argv: list[str], capsys) -> str:
    try:
        status = main(argv)
    except SystemExit as stop:
        status = stop.code
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


class _Runs:
    """An object whose unpickling would run code: what a crafted file could carry."""

    def __reduce__(self):
        return (Path("/tmp/uavfire-ppo-pwned").touch, ())


@pytest.mark.parametrize("kind", ["junk", "foreign", "pickle"])
def test_bad_policy_files_are_one_line_and_never_run(kind: str, tmp_path: Path, capsys):
    path = tmp_path / "policy.pt"
    if kind == "junk":
        path.write_bytes(b"not a torch file")
    elif kind == "foreign":
        torch.save({"learner": "something-else", "format": 1}, path)
    else:
        torch.save({"learner": "rllib-ppo", "format": 1, "payload": _Runs()}, path)
    marker = Path("/tmp/uavfire-ppo-pwned")
    marker.unlink(missing_ok=True)
    line = _one_line_error(["eval", "--scenario", "6", "--checkpoint", str(path), "--episodes", "1"], capsys)
    assert str(path) in line and "uavfire ppo" in line
    assert not marker.exists()
    with pytest.raises(ValueError):
        PolicyFile.read(path)


def test_a_policy_flies_as_its_actor_on_its_own_scenario(tiny_run: Path, capsys):
    policy = str(tiny_run / "models" / "policy.pt")
    base = ["eval", "--checkpoint", policy, "--episodes", "1"]
    line = _one_line_error([*base, "--scenario", "6", "--selection", "ape2"], capsys)
    assert "has no APE2 candidates" in line
    line = _one_line_error([*base, "--scenario", "5"], capsys)
    assert "was trained on scenario 6, not 5" in line


def test_a_folder_of_other_files_is_refused(tmp_path: Path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    argv = ["ppo", "--scenario", "6", "--iterations", "1", *TINY, "--out", str(tmp_path)]
    line = _one_line_error(argv, capsys)
    assert "holds other files ('notes.txt')" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]  # nothing written


def test_render_flies_the_policy(tiny_run: Path, tmp_path: Path):
    out = tmp_path / "ppo.mp4"
    argv = ["render", "--scenario", "6", "--checkpoint", str(tiny_run / "models" / "policy.pt")]
    assert main([*argv, "--steps", "3", "--width", "64", "--height", "48", "--out", str(out)]) == 0
    assert out.stat().st_size > 0
