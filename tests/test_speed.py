"""The lean TD3 update against SB3's own ``TD3.train()``, and ``uavfire bench``'s report."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.logger import configure
from stable_baselines3.common.noise import NormalActionNoise

from uavfire.agents import APE2TD3, FireTeamVecEnv
from uavfire.agents.lean_td3 import LeanUpdate, lean_train, unsupported

BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


@pytest.fixture(scope="module")
def env():
    vec = FireTeamVecEnv(6, num_drones=2, seed=0, max_steps=40)
    yield vec
    vec.close()


def _td3(cls, env, **kwargs):
    settings = {"learning_starts": 1000, "batch_size": 64, "buffer_size": 2000, "seed": 0}
    settings["policy_kwargs"] = {"net_arch": [32, 32]}
    model = cls("MlpPolicy", env, **{**settings, **kwargs})
    model.set_logger(configure(None, []))
    return model


@pytest.fixture(scope="module")
def stock_and_lean(env):
    """A stock SB3 TD3 whose buffer holds real transitions (120 random team steps, episodes
    ending by time limit included) and an APE2TD3 (plain-TD3 exploration) with the same
    weights and buffer."""
    stock = _td3(TD3, env, action_noise=NormalActionNoise(np.zeros(3), np.full(3, 0.1)))
    stock.learn(240)  # 120 team steps, all below learning_starts: random actions, no update yet
    lean = _td3(APE2TD3, env, exploration="gaussian")
    lean.policy.load_state_dict(stock.policy.state_dict())
    for name in BUFFER_ARRAYS:
        getattr(lean.replay_buffer, name)[:] = getattr(stock.replay_buffer, name)
    lean.replay_buffer.pos, lean.replay_buffer.full = stock.replay_buffer.pos, stock.replay_buffer.full
    assert stock.replay_buffer.timeouts.any() and stock.replay_buffer.pos == 120
    return stock, lean


def _train(model, steps: int, seed: int) -> dict[str, float]:
    np.random.seed(seed)  # noqa: NPY002 - SB3 samples its replay batches from numpy's global generator
    th.manual_seed(seed)
    model.train(steps, model.batch_size)
    return {k: float(v) for k, v in model.logger.name_to_value.items() if k.startswith("train/")}


def _assert_same_state(stock, lean) -> None:
    stock_params, lean_params = stock.policy.state_dict(), lean.policy.state_dict()
    assert list(stock_params) == list(lean_params)
    for name, value in stock_params.items():  # actor, critics and both targets
        th.testing.assert_close(lean_params[name], value, rtol=1e-5, atol=1e-6, msg=name)
    for net in ("actor", "critic"):
        a, b = getattr(stock, net).optimizer, getattr(lean, net).optimizer
        for p, q in zip(a.param_groups[0]["params"], b.param_groups[0]["params"]):
            assert set(a.state[p]) == set(b.state[q])
            for key, value in a.state[p].items():
                th.testing.assert_close(b.state[q][key], value, rtol=1e-5, atol=1e-7)


def test_lean_update_matches_sb3_train_on_the_same_batch_and_seed(stock_and_lean):
    stock, lean = stock_and_lean
    assert unsupported(lean) is None
    before = {k: v.clone() for k, v in stock.policy.state_dict().items()}
    # Five steps: actor and targets move at steps 2 and 4 (policy_delay 2).
    stock_log, lean_log = _train(stock, 5, seed=3), _train(lean, 5, seed=3)
    assert isinstance(lean._lean_update, LeanUpdate)  # the lean path ran, not SB3's
    assert stock._n_updates == lean._n_updates == 5
    assert set(stock_log) == set(lean_log) >= {"train/actor_loss", "train/critic_loss"}
    for key, value in stock_log.items():
        assert lean_log[key] == pytest.approx(value, rel=1e-5, abs=1e-7), key
    _assert_same_state(stock, lean)
    moved = stock.policy.state_dict()
    for prefix in ("actor.", "critic.", "actor_target.", "critic_target."):
        names = [k for k in moved if k.startswith(prefix)]
        assert all(not th.equal(moved[k], before[k]) for k in names), prefix
    # A second call reuses the cached update; one more actor step (update 6) and a lone critic step.
    stock_log, lean_log = _train(stock, 2, seed=4), _train(lean, 2, seed=4)
    assert lean_log["train/actor_loss"] == pytest.approx(stock_log["train/actor_loss"], rel=1e-5, abs=1e-7)
    assert lean_log["train/critic_loss"] == pytest.approx(stock_log["train/critic_loss"], rel=1e-5)
    _assert_same_state(stock, lean)


def test_lean_update_follows_loaded_parameters_and_optimizer_state(stock_and_lean, tmp_path: Path):
    stock, lean = stock_and_lean
    _train(stock, 1, seed=5)
    _train(lean, 1, seed=5)
    cached = lean._lean_update
    # Loading a model file replaces the optimizer state: the cache must follow, not step stale tensors.
    lean.save(tmp_path / "lean.zip")
    lean.set_parameters(str(tmp_path / "lean.zip"), exact_match=True)
    assert not cached.valid(lean, lean.batch_size)
    stock_log, lean_log = _train(stock, 3, seed=6), _train(lean, 3, seed=6)
    assert lean._lean_update is not cached
    assert lean_log["train/critic_loss"] == pytest.approx(stock_log["train/critic_loss"], rel=1e-5)
    _assert_same_state(stock, lean)


def test_unsupported_setups_fall_back_to_sb3_train(env):
    model = _td3(APE2TD3, env, exploration="gaussian")
    model.learn(200)
    tanh = _td3(
        APE2TD3, env, exploration="gaussian", policy_kwargs={"net_arch": [16], "activation_fn": th.nn.Tanh}
    )
    tanh.replay_buffer = model.replay_buffer
    assert "ReLU" in unsupported(tanh)
    assert lean_train(tanh, 1, 16) is False and tanh._n_updates == 0
    tanh.train(2, 16)  # SB3's train() runs instead
    assert tanh._n_updates == 2 and tanh._lean_update is None
    off = _td3(APE2TD3, env, exploration="gaussian", lean=False)
    off.replay_buffer = model.replay_buffer
    off.train(1, 16)
    assert off._n_updates == 1 and off._lean_update is None
    with pytest.raises(ValueError, match="does not support"):
        LeanUpdate(tanh, 16)


def _leaves(value, path=""):
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _leaves(item, f"{path}.{key}" if path else key)
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _leaves(item, f"{path}[{index}]")
    else:
        yield path, value


def test_bench_quick_json_has_every_key_positive_and_finite(tmp_path: Path, capsys):
    from uavfire.benchmark import DYNAMICS_KEYS, REQUIRED_KEYS, SCALING
    from uavfire.cli import main
    from uavfire.dynamics import available

    out = tmp_path / "bench.json"
    argv = ["bench", "--quick", "--json", str(out), "--env-steps", "20", "--updates", "8", "--repeats", "1"]
    argv += ["--frames", "2", "--scaling-steps", "2", "--learn-steps", "4", "--dynamics-steps", "4"]
    argv += ["--physics-steps", "80", "--resets", "2"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    report = json.loads(out.read_text())
    for key in REQUIRED_KEYS:
        value = report[key]
        assert isinstance(value, (int, float)) and math.isfinite(value) and value > 0, (key, value)
        assert key in printed
    assert report["ape2_time_over_td3"] == pytest.approx(
        report["learner_updates_per_s_td3"] / report["learner_updates_per_s_ape2"]
    )
    for axis, counts in SCALING.items():
        assert [row[axis] for row in report["scaling"][axis]] == list(counts)
        for row in report["scaling"][axis]:
            assert row["step_us"] > 0 and row["steps_per_s"] > 0 and math.isfinite(row["step_us"])
    assert sorted(report["dynamics"]) == available()
    for name, row in report["dynamics"].items():
        assert set(row) == set(DYNAMICS_KEYS), name
        for key, value in row.items():
            # Hovering may hold position exactly and the kinematic drone stops at once: those are >= 0.
            zero_ok = key in ("hover_drift_m", "stopping_distance_m")
            assert math.isfinite(value) and (value >= 0 if zero_ok else value > 0), (name, key)
        assert 0.5 < row["step_length_m"] < 1.5, (name, row)
    for path, value in _leaves({k: v for k, v in report.items() if k != "meta"}):
        assert isinstance(value, (int, float)) and math.isfinite(value), path


def test_bench_rejects_bad_counts(capsys):
    from uavfire.cli import main

    assert main(["bench", "--quick", "--updates", "0"]) == 2
    assert "--updates" in capsys.readouterr().err
