"""The overlapped loop (``uavfire train --overlap``): gradient steps in a learner process while
the main process collects.  It trains (every requested gradient step is run, and its losses
come back), checkpoints the learner's state, and a run killed mid-way resumes without losing or
repeating an episode; the replay rows reach the learner exactly as stored."""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch as th
import yaml

from uavfire.cli import main
from uavfire.models.config import TrainConfig, load_yaml
from uavfire.models.files import gradient_updates, load_model, network_env
from uavfire.training.checkpoints import latest_checkpoint

TINY = {
    "net_arch": [8, 8],
    "batch_size": 16,
    "buffer_size": 3000,
    "checkpoint_every": 2,
    "min_updates_per_episode": 10,
    "episodes_per_level": 3,
    "overlap": True,
}
ARGS = ["train", "--scenario", "6", "--max-steps", "8", "--learning-starts", "16", "--no-video"]
EPISODES = 12


def _config(tmp_path: Path) -> Path:
    path = tmp_path / "overlap.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return path


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "metrics.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def _episodes(out: Path) -> list[int]:
    return [int(row["episode"]) for row in _rows(out)] if (out / "metrics.csv").exists() else []


def _children(pid: int) -> list[int]:
    """The process ids of ``pid``'s children (Linux ``/proc``)."""
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(child) for child in (task / "children").read_text().split()]
    return found


def _adam_steps(model) -> int:
    """The critic optimizer's step count: the gradient steps its learner actually ran."""
    state = model.critic.optimizer.state
    return int(next(iter(state.values()))["step"].item())


def test_an_overlapped_run_trains_and_checkpoints_the_learners_state(tmp_path: Path):
    out = tmp_path / "run"
    args = [*ARGS, "--config", str(_config(tmp_path)), "--out", str(out), "--episodes", str(EPISODES)]
    assert main(args) == 0
    rows = _rows(out)
    assert [int(row["episode"]) for row in rows] == list(range(EPISODES))
    losses = [float(row["critic_loss"]) for row in rows]
    assert all(math.isfinite(x) and x > 0 for x in losses[-4:]), losses
    config = load_yaml(out / "config.yaml", complete=True)
    assert config.overlap is True
    final = latest_checkpoint(out) / "model.zip"
    model = load_model(final, config, network_env(config))
    updates = gradient_updates(final)
    assert updates is not None and updates > 0
    # every requested step ran in the learner process, and its optimizer state came back
    assert _adam_steps(model) == updates


def test_a_killed_overlapped_run_resumes_without_losing_an_episode(tmp_path: Path):
    out = tmp_path / "run"
    config = _config(tmp_path)
    command = [sys.executable, "-m", "uavfire.cli", *ARGS, "--config", str(config), "--out", str(out)]
    command += ["--episodes", str(EPISODES), "--checkpoint-every", "1"]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    process = subprocess.Popen(command, stderr=subprocess.DEVNULL, env=env)
    deadline = time.time() + 180
    while time.time() < deadline and process.poll() is None and len(_episodes(out)) < 4:
        time.sleep(0.1)
    assert process.poll() is None, "the child finished before the test could kill it"
    learners = _children(process.pid)
    assert learners, "the overlapped run started no learner process"
    process.kill()
    process.wait(timeout=60)
    deadline = time.time() + 30  # the learner sees its pipe close and exits: no orphan
    while time.time() < deadline and any(Path(f"/proc/{pid}").exists() for pid in learners):
        time.sleep(0.1)
    assert not any(Path(f"/proc/{pid}").exists() for pid in learners)
    done = int(latest_checkpoint(out).name.split("-")[1])
    assert 1 <= done < EPISODES
    resumed = [*ARGS, "--config", str(config), "--out", str(out), "--episodes", str(EPISODES), "--resume"]
    assert main(resumed) == 0
    assert _episodes(out) == list(range(EPISODES))  # each episode once, none lost
    final = latest_checkpoint(out)
    assert final.name == f"ep-{EPISODES:05d}"
    config = load_yaml(out / "config.yaml", complete=True)
    model = load_model(final / "model.zip", config, network_env(config))
    assert _adam_steps(model) == gradient_updates(final / "model.zip")


def test_the_learner_receives_the_replay_rows_as_stored():
    """The learner's buffer is the collector's: rows sent in pieces (including a wrap past the
    buffer's end) land where the collector stored them, and the weights it publishes are its own."""
    from stable_baselines3.common.logger import configure

    from uavfire.models.files import build_model
    from uavfire.training.overlap import REPLAY_ARRAYS, OverlappedLearner

    config = TrainConfig(scenario=6, net_arch=(8, 8), batch_size=8, buffer_size=40, learning_starts=0)
    env = network_env(config)
    model = build_model(config, env)
    model.set_logger(configure(None, []))
    buffer = model.replay_buffer
    rng = np.random.default_rng(3)

    def add(count: int) -> None:
        for _ in range(count):
            obs = rng.standard_normal((2, env.observation_space.shape[0])).astype(np.float32)
            actions, rewards = rng.uniform(-1, 1, (2, 3)), rng.standard_normal(2)
            buffer.add(obs, obs + 1, actions, rewards, np.zeros(2), [{}, {}])

    add(12)
    learner = OverlappedLearner(model, config)
    try:
        for count in (3, 7, 9):  # 31 rows in a buffer of 20 positions: the last piece wraps
            add(count)
            learner.request(8)  # a hand-over each
        before = [p.detach().clone() for p in model.actor.parameters()]
        learner.sync()
        assert model._n_updates == 24 == _adam_steps(model)
        assert any(not th.equal(a, b) for a, b in zip(before, model.actor.parameters()))
        learner._send(("replay",))
        _, rows = learner._receive()
        assert buffer.full and rows["pos"] == buffer.pos == 11
        for name in REPLAY_ARRAYS:
            np.testing.assert_array_equal(rows[name], getattr(buffer, name))
    finally:
        learner.close()
    assert not learner.process.is_alive()


@pytest.mark.parametrize("value", ["--overlap", "--no-overlap"])
def test_overlap_is_a_flag_and_a_resumable_setting(tmp_path: Path, value: str):
    out = tmp_path / "run"
    sync = {**TINY, "overlap": False}
    path = tmp_path / "sync.yaml"
    path.write_text(yaml.safe_dump(sync))
    assert main([*ARGS, "--config", str(path), "--out", str(out), "--episodes", "2"]) == 0
    assert main([*ARGS, "--out", str(out), "--episodes", "3", "--resume", value]) == 0
    assert _episodes(out) == [0, 1, 2]
    assert load_yaml(out / "config.yaml", complete=True).overlap is (value == "--overlap")
