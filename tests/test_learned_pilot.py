"""The learned pilot: the actor's distillation of APE2's choice (its loss and gradient on
hand-made batches), the episodes the actor flies alone, where executed actions came from,
and ``--selection`` on a trained model."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch as th
import yaml

from uavfire.agents import APE2TD3, FireTeamVecEnv
from uavfire.agents.ape2 import FAMILIES, APE2Settings, family_shares
from uavfire.agents.lean_td3 import LeanUpdate, lean_train
from uavfire.cli import main

TINY = {"net_arch": [16, 16]}


def make_model(num_sims: int = 1, **kwargs) -> APE2TD3:
    env = FireTeamVecEnv(6, num_sims=num_sims, seed=3, max_steps=12)
    defaults = {"learning_starts": 0, "batch_size": 8, "policy_kwargs": TINY, "seed": 0, "policy_delay": 1}
    return APE2TD3("MlpPolicy", env, **{**defaults, **kwargs})


def test_distill_loss_and_gradient_by_hand():
    model = make_model(distill=2.0, gradient_steps=0)
    model.learn(10)  # fills the buffer (and its labels); no update
    update = LeanUpdate(model, 8)
    obs, *_ = update.batch.draw()
    labels = update.batch.drawn_labels()
    # a hand case: one action 0.5 off its label in one coordinate, the others on theirs
    chosen = labels.clone()
    chosen[0, 1] += 0.5
    loss, grad = update._distill_loss(obs, chosen)
    assert float(loss) == pytest.approx(2.0 * 0.25 / chosen.numel())
    expected = th.zeros_like(chosen)
    expected[0, 1] = 2.0 * 2.0 * 0.5 / chosen.numel()  # d/dμ β·mean (μ − a*)²
    th.testing.assert_close(grad, expected)


@pytest.mark.parametrize("q_weight", [0.0, 2.5])
def test_distill_gradient_matches_autograd(q_weight: float):
    model = make_model(distill=1.5, distill_q_weight=q_weight, gradient_steps=0)
    model.learn(10)
    update = LeanUpdate(model, 8)
    obs, *_ = update.batch.draw()
    labels = update.batch.drawn_labels().clone()
    chosen = model.actor(obs).detach().requires_grad_(True)
    q = model.critic.q1_forward(obs, chosen)
    reference = 1.5 * (chosen - labels).pow(2).mean() - q_weight * q.mean() / q.abs().mean().detach()
    reference.backward()
    loss, grad = update._distill_loss(obs, chosen.detach())
    assert float(loss) == pytest.approx(reference.item(), rel=1e-5)
    th.testing.assert_close(grad, chosen.grad, rtol=1e-4, atol=1e-7)


def test_distilling_actor_moves_toward_apes_choice():
    model = make_model(distill=1.0, gradient_steps=0, learning_rate=1e-3)
    model.learn(40)
    filled = model.replay_buffer.pos
    obs = th.as_tensor(
        model.replay_buffer.observations[:filled].reshape(-1, model.observation_space.shape[0])
    )
    labels = th.as_tensor(model.label_actions[:filled].reshape(-1, 3))

    def error() -> float:
        with th.no_grad():
            return float((model.actor(obs) - labels).pow(2).mean())

    before = error()
    assert lean_train(model, 200, 8)
    assert error() < 0.5 * before


def test_actor_flown_episodes_execute_the_actor_and_store_apes_labels():
    model = make_model(distill=1.0, actor_episode_share=1.0, gradient_steps=0)
    model._actor_rows = np.ones(2, dtype=bool)  # the first episode too
    executed = []
    original = model.env.step_async

    def record(actions):
        executed.append(np.array(actions, copy=True))
        original(actions)

    model.env.step_async = record
    model.learn(24)  # 12 team steps: the episode ends (12-step limit) and the next is drawn
    filled = model.replay_buffer.pos
    stored = model.replay_buffer.actions[:filled]
    with th.no_grad():
        actor = model.actor(th.as_tensor(model.replay_buffer.observations[:filled].reshape(-1, 58))).numpy()
    np.testing.assert_allclose(stored.reshape(-1, 3), actor, atol=1e-6)
    np.testing.assert_allclose(stored, np.stack(executed), atol=1e-6)
    assert not np.allclose(model.label_actions[:filled], stored)  # APE2's choice is the label
    shares, flown = model.take_episode_shares(0)
    assert flown and shares == {f"share_{name}": float(name == "actor") for name in FAMILIES}


def test_shares_of_ape2_steps_sum_to_one_and_warmup_has_none():
    model = make_model(learning_starts=10, gradient_steps=0)
    model.learn(20)  # 10 team steps of 2 rows: 5 of warm-up, then 5 of APE2
    shares, flown = model.take_episode_shares(0)
    assert not flown and sum(shares.values()) == pytest.approx(1.0)
    assert set(shares) == {f"share_{name}" for name in FAMILIES}
    assert model.take_episode_shares(0) == (None, False)  # counts were reset
    assert family_shares(np.zeros(5)) is None
    settings = APE2Settings()
    families = settings.families(noisy=True)
    assert len(families) == settings.num_candidates and list(np.unique(families)) == [0, 1, 2, 3, 4]


def test_distill_needs_ape2_and_a_share_in_range():
    with pytest.raises(ValueError, match="need exploration='ape2'"):
        make_model(exploration="gaussian", distill=1.0)
    with pytest.raises(ValueError, match=r"actor_episode_share must be in \[0, 1\]"):
        make_model(actor_episode_share=1.5)


# ----------------------------------------------------------------- a trained tiny model
@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    """A model of a 6-episode scenario-6 run (short episodes, tiny nets)."""
    tmp_path = tmp_path_factory.mktemp("pilot")
    config = tmp_path / "tiny.yaml"
    config.write_text(
        yaml.safe_dump({"net_arch": [16, 16], "batch_size": 32, "buffer_size": 5000, "validation_every": 0})
    )
    argv = ["train", "--scenario", "6", "--episodes", "6", "--max-steps", "15", "--learning-starts", "40"]
    assert main([*argv, "--no-video", "--config", str(config), "--out", str(tmp_path / "run")]) == 0
    return tmp_path / "run" / "models" / "ep-00006.zip"


def _eval(model: Path, out: Path, *extra: str) -> dict:
    argv = ["eval", "--scenario", "6", "--checkpoint", str(model), "--episodes", "4", "--seed", "9"]
    assert main([*argv, "--max-steps", "40", "--json", str(out), *extra]) == 0
    return json.loads(out.read_text())


def test_selection_actor_and_ape2_both_run_and_differ(tiny_model: Path, tmp_path: Path):
    actor = _eval(tiny_model, tmp_path / "actor.json", "--selection", "actor")
    ape2 = _eval(tiny_model, tmp_path / "ape2.json", "--selection", "ape2")
    default = _eval(tiny_model, tmp_path / "default.json")
    assert actor["selection"] == "actor" and "candidate_shares" not in actor
    assert ape2["selection"] == "ape2" and sum(ape2["candidate_shares"].values()) == pytest.approx(1.0)
    assert {**default, "policy": "x"} == {**ape2, "policy": "x"}  # APE2 is an APE2 model's default
    keys = ("distance_to_fire", "cells_viewed", "episode_length")
    assert [actor[key] for key in keys] != [ape2[key] for key in keys]
    paper = _eval(tiny_model, tmp_path / "paper.json", "--selection", "ape2-paper")
    assert paper["candidate_shares"]["share_heuristic"] == paper["candidate_shares"]["share_search"] == 0.0


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--selection", "best"], "argument --selection: invalid choice: 'best'"),
        (
            ["--policy", "orbit", "--selection", "actor"],
            "--selection goes with --checkpoint or --policy untrained",
        ),
    ],
)
def test_bad_selection_is_one_line(extra: list[str], message: str, capsys):
    try:
        status = main(["eval", "--scenario", "6", "--episodes", "1", *extra])
    except SystemExit as stop:  # argparse's own errors
        status = stop.code
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_render_flies_the_selection(tiny_model: Path, tmp_path: Path):
    out = tmp_path / "actor.mp4"
    argv = ["render", "--scenario", "6", "--checkpoint", str(tiny_model), "--selection", "actor"]
    assert main([*argv, "--steps", "3", "--width", "64", "--height", "48", "--out", str(out)]) == 0
    assert out.stat().st_size > 0


def test_a_plain_td3_model_has_no_ape2_selection(tiny_model: Path):
    from uavfire.agents.policy import team_policy

    model = make_model(exploration="gaussian")
    with pytest.raises(ValueError, match="needs a model trained with APE2"):
        team_policy(model, 6, selection="ape2")
    assert team_policy(model, 6).selection == "actor"


@pytest.mark.parametrize("policy", ["checkpoint", "orbit"])
def test_workers_split_episodes_with_the_same_numbers(tiny_model: Path, tmp_path: Path, policy: str):
    source = ["--checkpoint", str(tiny_model)] if policy == "checkpoint" else ["--policy", "orbit"]
    results = []
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        argv = ["eval", "--scenario", "6", *source, "--episodes", "5", "--seed", "3", "--max-steps", "30"]
        assert main([*argv, "--workers", workers, "--json", f"{out}.json", "--csv", f"{out}.csv"]) == 0
        with open(f"{out}.csv", newline="") as handle:
            # the reward column is normalised by a running normaliser that carries across episodes
            rows = [{k: v for k, v in row.items() if k != "reward"} for row in csv.DictReader(handle)]
        results.append((Path(f"{out}.json").read_text(), rows))
    assert results[0] == results[1]
