"""The VecEnv adapter and APE2-TD3's action selection."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.vec_env import VecCheckNan

import uavfire.agents.ape2 as ape2_module
from uavfire import observation as obs_layout
from uavfire.agents import APE2TD3, FireTeamVecEnv, candidate_predictor
from uavfire.agents.ape2 import (
    NUM_HEURISTICS,
    NUM_SEARCH,
    APE2Settings,
    heuristic_candidates,
    search_candidates,
)
from uavfire.env import FireTeamEnv

TINY = {"net_arch": [16, 16]}
NO_GEOMETRY = APE2Settings(energy_coef=0.0, heuristics=False, search=False)
"""Settings a scorer without geometry can serve: no heuristic or search candidates."""


def make_vec(num_sims: int = 2, **overrides) -> FireTeamVecEnv:
    return FireTeamVecEnv(6, num_sims=num_sims, seed=3, **{"max_steps": 12, **overrides})


# ----------------------------------------------------------------------------- VecEnv
def test_vec_env_rows_spaces_and_autoreset():
    env = make_vec(num_sims=2, crash_probability=0.0)
    assert env.num_envs == 4
    obs = env.reset()
    assert obs.shape == (4, 58) and obs.dtype == np.float32
    assert all(env.observation_space.contains(row) for row in obs)
    hover = np.zeros((4, 3), dtype=np.float32)
    for step in range(1, 13):
        obs, rewards, dones, infos = env.step(hover)
        assert rewards.shape == (4,) and dones.shape == (4,) and len(infos) == 4
        if step < 12:
            assert not dones.any()
    # Hovering reaches the 12-step limit: every row is done, truncated, with its last observation.
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert env.observation_space.contains(info["terminal_observation"])
    assert env.episodes_completed == 2 and env.episodes_started == 4
    summaries = env.pop_episode_summaries()
    assert [s.length for s in summaries] == [12, 12]
    assert all(s.truncated and s.crash is None for s in summaries)
    assert summaries[0].positions.shape == (13, 2, 3)
    assert env.pop_episode_summaries() == []
    # After auto-reset the new observation is a spawn, not the terminal one.
    assert not np.allclose(obs[0], infos[0]["terminal_observation"])


def test_vec_env_crash_ends_all_drones_of_that_sim_only():
    env = make_vec(num_sims=2, max_steps=200, crash_probability=0.0, bounds="solid")
    env.reset()
    actions = np.zeros((4, 3), dtype=np.float32)
    actions[0] = (-1.0, 0.0, 0.0)  # sim 0, drone 0 flies into the x = 0 wall
    for _ in range(60):
        _, _, dones, infos = env.step(actions)
        if dones.any():
            break
    assert dones.tolist() == [True, True, False, False]
    assert infos[0]["TimeLimit.truncated"] is False and infos[1]["TimeLimit.truncated"] is False
    (summary,) = env.pop_episode_summaries()
    assert summary.sim == 0 and summary.crash == "boundary" and summary.terminated and not summary.success


def test_vec_env_curriculum_follows_completed_episodes():
    env = make_vec(num_sims=1, max_steps=2, curriculum=lambda done: min(5, 1 + done // 2))
    env.reset()
    levels = []
    for _ in range(10):
        env.step(np.zeros((2, 3), dtype=np.float32))
        levels += [s.curriculum_level for s in env.pop_episode_summaries()]
    assert levels == [1, 1, 2, 2, 3]


def test_vec_env_passes_nan_check_and_stock_td3_learns():
    env = VecCheckNan(make_vec(num_sims=2), raise_exception=True, check_inf=True)
    model = TD3("MlpPolicy", env, learning_starts=40, batch_size=32, policy_kwargs=TINY, seed=0)
    model.learn(200)
    assert model.num_timesteps >= 200
    assert model.replay_buffer.pos > 0
    # Crashes are stored as terminal, time limits as timeouts (SB3 then bootstraps).
    filled = model.replay_buffer.pos
    assert model.replay_buffer.dones[:filled].any()


def test_vec_env_state_dict_rewinds_to_completed_episodes():
    env = make_vec(num_sims=1, max_steps=3, crash_probability=0.0)
    env.reset()
    for _ in range(3):
        restart, _, dones, _ = env.step(np.zeros((2, 3), dtype=np.float32))
    assert dones.all()  # episode 0 is over; ``restart`` is episode 1's first observation
    other = make_vec(num_sims=1, max_steps=3, crash_probability=0.0)
    other.load_state_dict(env.state_dict())
    assert other.episodes_completed == 1
    np.testing.assert_array_equal(other.reset(), restart)  # episode 1 again, same seed


# ----------------------------------------------------------------------------- APE2
class PreferenceCritic(th.nn.Module):
    """Twin critics that both prefer actions near ``target``: Q = −‖a − target‖²."""

    def __init__(self, target) -> None:
        super().__init__()
        self.target = th.as_tensor(target, dtype=th.float32)

    def forward(self, obs, actions):
        q = -((actions - self.target) ** 2).sum(dim=1, keepdim=True)
        return q, q + 0.0

    def set_training_mode(self, mode: bool) -> None:
        self.train(mode)


class Recorder:
    """Wraps ``build_candidates`` to keep the candidates of each call."""

    def __init__(self) -> None:
        self.calls: list[np.ndarray] = []
        self.original = ape2_module.build_candidates

    def __call__(self, *args, **kwargs):
        candidates, valid = self.original(*args, **kwargs)
        self.calls.append(candidates.copy())
        return candidates, valid


def make_model(env, **kwargs) -> APE2TD3:
    defaults = {"learning_starts": 0, "batch_size": 16, "policy_kwargs": TINY, "seed": 0, "ape2_seed": 1}
    return APE2TD3("MlpPolicy", env, **{**defaults, **kwargs})


def test_ape2_executes_the_argmax_of_a_known_critic(monkeypatch):
    env = make_vec(num_sims=1)
    zero_reward = lambda obs, candidates: np.zeros(candidates.shape[:2])  # noqa: E731
    model = make_model(env, candidate_scorer=zero_reward, ape2=NO_GEOMETRY)
    target = np.array([0.3, -0.5, 0.1], dtype=np.float32)
    model.critic = PreferenceCritic(target)
    recorder = Recorder()
    monkeypatch.setattr(ape2_module, "build_candidates", recorder)
    model._last_obs = env.reset()
    model.num_timesteps = 10
    action, buffer_action = model._sample_action(0, None, env.num_envs)
    (candidates,) = recorder.calls
    # a scorer without geometry, heuristics and search off: neither kind of candidate
    assert candidates.shape == (2, APE2Settings().num_candidates - NUM_HEURISTICS - NUM_SEARCH, 3)
    best = candidates[np.arange(2), np.argmin(((candidates - target) ** 2).sum(axis=2), axis=1)]
    np.testing.assert_allclose(action, best, atol=1e-6)
    np.testing.assert_array_equal(action, buffer_action)
    # With the noise, some candidate beats the actor's own action.
    assert not np.allclose(best, candidates[:, 0])


def test_ape2_adds_the_immediate_reward_and_energy_terms(monkeypatch):
    env = make_vec(num_sims=1)
    target = np.array([0.9, 0.0, 0.0])
    prefer_target = lambda obs, cand: -10.0 * ((cand - target) ** 2).sum(axis=2)  # noqa: E731
    model = make_model(env, candidate_scorer=prefer_target, ape2=NO_GEOMETRY)
    model.critic = PreferenceCritic([-0.9, 0.0, 0.0])  # the critic pulls the other way, 10× weaker
    recorder = Recorder()
    monkeypatch.setattr(ape2_module, "build_candidates", recorder)
    model._last_obs = env.reset()
    model.num_timesteps = 10
    action, _ = model._sample_action(0, None, env.num_envs)
    (candidates,) = recorder.calls
    scores = prefer_target(None, candidates) - ((candidates - np.array([-0.9, 0, 0])) ** 2).sum(axis=2)
    np.testing.assert_allclose(action, candidates[np.arange(2), np.argmax(scores, axis=1)], atol=1e-6)
    # A large energy weight pins the choice to the candidate nearest the previous action.
    model.ape2 = APE2Settings(energy_coef=1e6, heuristics=False, search=False)
    model._previous_actions = np.array([[0.2, 0.2, 0.2]] * 2, dtype=np.float32)
    recorder.calls.clear()
    action, _ = model._sample_action(0, None, env.num_envs)
    (candidates,) = recorder.calls
    nearest = np.argmin(((candidates - 0.2) ** 2).sum(axis=2), axis=1)
    np.testing.assert_allclose(action, candidates[np.arange(2), nearest], atol=1e-6)


def _random_rows(env, model, rng, batch: int):
    """``batch`` observations from real episodes, with random candidates, validity, immediate
    rewards and previous actions."""
    observations = []
    obs = env.reset()
    while len(observations) < batch:
        observations.extend(obs)
        obs, *_ = env.step(rng.uniform(-1, 1, (env.num_envs, 3)).astype(np.float32))
    observations = np.asarray(observations[:batch], dtype=np.float32)
    candidates = rng.uniform(-1, 1, (batch, 7, 3))
    valid = rng.random((batch, 7)) < 0.8
    valid[:, 0] = True
    return observations, candidates, valid, rng.standard_normal((batch, 7)), rng.uniform(-1, 1, (batch, 3))


def test_batched_scoring_equals_the_scoring_of_each_row_and_candidate_alone():
    """One critic call over every row's candidates scores each (row, candidate) as the critic
    module called on that pair alone; the actor's batched action is each row's own."""
    from uavfire.agents.ape2 import actor_forward, score_candidates

    env = make_vec(num_sims=2)
    model = make_model(env)
    rng = np.random.default_rng(5)
    for batch in (1, 5, 23):
        obs, candidates, valid, immediate, previous = _random_rows(env, model, rng, batch)
        tensor = th.as_tensor(obs)
        scores = score_candidates(model.critic, tensor, candidates, valid, immediate, previous, 0.05)
        expected = np.full(candidates.shape[:2], -np.inf)
        with th.no_grad():
            for i in range(batch):
                for j in np.flatnonzero(valid[i]):
                    action = th.as_tensor(candidates[i, j][None], dtype=th.float32)
                    q = th.cat(model.critic(tensor[i : i + 1], action), dim=1).mean().item()
                    energy = 0.05 * np.sum((candidates[i, j] - previous[i]) ** 2)
                    expected[i, j] = q + immediate[i, j] - energy
                np.testing.assert_allclose(
                    actor_forward(model.actor, tensor)[i].numpy(),
                    model.actor(tensor[i : i + 1])[0].numpy(),
                    atol=1e-6,
                )
        assert np.array_equal(np.isinf(scores), ~valid)
        np.testing.assert_allclose(scores[valid], expected[valid], rtol=1e-5, atol=1e-5)


def test_the_lean_forward_is_the_modules_forward_bit_for_bit():
    """The actor and critics run without their module calls give the modules' very bits on the
    same batch (the same kernels), so the training loop's numbers are unchanged."""
    from uavfire.agents.ape2 import actor_forward, critic_values, lean_nets

    env = make_vec(num_sims=1)
    model = make_model(env)
    rng = np.random.default_rng(6)
    obs = th.as_tensor(_random_rows(env, model, rng, 38)[0])
    actions = th.as_tensor(rng.uniform(-1, 1, (38, 3)), dtype=th.float32)
    assert lean_nets(model.actor, [model.actor.mu]) and lean_nets(model.critic, list(model.critic.q_networks))
    with th.no_grad():
        assert th.equal(actor_forward(model.actor, obs), model.actor(obs))
        assert th.equal(
            critic_values(model.critic, obs, actions), th.cat(model.critic(obs, actions), 1).mean(1)
        )
    # another kind of critic is called as it is
    other = PreferenceCritic([0.1, 0.2, 0.3])
    assert lean_nets(other, [th.nn.Sequential(th.nn.Linear(2, 1))]) is None
    assert th.equal(critic_values(other, obs, actions), th.cat(other(obs, actions), 1).mean(1))


def test_a_scorer_without_geometry_is_refused_where_heuristics_or_search_are_on():
    env = make_vec(num_sims=1)
    zero_reward = lambda obs, candidates: np.zeros(candidates.shape[:2])  # noqa: E731
    model = make_model(env, candidate_scorer=zero_reward, ape2=APE2Settings(heuristics=False))
    model._last_obs = env.reset()
    model.num_timesteps = 10
    with pytest.raises(ValueError, match="need the fire geometry"):
        model._sample_action(0, None, env.num_envs)  # search is on
    model.geometry = env.reward_predictor  # given: the search candidates are built
    action, _ = model._sample_action(0, None, env.num_envs)
    assert action.shape == (2, 3)


def test_ape2_replay_buffer_stores_the_executed_actions():
    env = make_vec(num_sims=1, max_steps=30)
    model = make_model(env, gradient_steps=0)  # no update: the critic keeps its preference
    model.critic = PreferenceCritic([0.5, 0.5, 0.0])
    executed: list[np.ndarray] = []
    original = env.step_async

    def record(actions):
        executed.append(np.array(actions, copy=True))
        original(actions)

    env.step_async = record
    model.learn(40)
    stored = model.replay_buffer.actions[: model.replay_buffer.pos]
    np.testing.assert_allclose(stored, np.stack(executed), atol=1e-6)
    # Not the actor's output: the critic's favourite neighbourhood was chosen.
    assert np.mean(np.linalg.norm(stored - np.array([0.5, 0.5, 0.0]), axis=2)) < 0.9


def test_warmup_is_uniform_random_and_gaussian_mode_is_stock_td3():
    env = make_vec(num_sims=1)
    model = make_model(env, learning_starts=1000)
    model._last_obs = env.reset()
    actions = np.concatenate([model._sample_action(1000, None, 2)[0] for _ in range(200)])
    assert actions.min() < -0.9 and actions.max() > 0.9 and abs(actions.mean()) < 0.1
    with pytest.raises(ValueError, match="exploration"):
        make_model(env, exploration="softmax")


def test_heuristics_toward_when_far_away_when_near_retreat_inside_margin():
    env = FireTeamEnv(6, seed=0)
    geometry = env.reward_predictor
    fire = np.array([10.0, 5.0, 5.0])
    centre_gap = geometry.fire_radius + geometry.box_half_extent
    optimal = geometry.config.optimal_distance
    surface = (5.0, optimal, (optimal + geometry.safety_margin) / 2 + 0.0, geometry.safety_margin / 2)
    positions = np.array([[10.0 - centre_gap - distance, 5.0, 3.0] for distance in surface])
    spec = env.observation_spec
    obs = obs_layout.encode(spec, positions, np.zeros(4), positions, np.tile(fire, (4, 1, 1)))
    candidates, known = heuristic_candidates(obs, geometry)
    assert candidates.shape == (4, 4, 3) and known.all()
    assert np.all(candidates[0, :, 0] > 0.0)  # far: every candidate closes in (+x)
    assert np.all(np.abs(candidates[1, :, 0]) < 1e-6)  # at d*: no radial command
    assert np.abs(candidates[1, 1, 1]) == pytest.approx(0.3)  # ... only the patrol component
    assert candidates[2, 0, 0] < 0.0  # nearer than d*: backs off
    assert np.all(candidates[3, :, 0] < 0.0)  # inside the safety margin: retreats
    # The approach is gentle: closing 10 % of a 4 m gap per step is a 0.4 command, not 1.
    assert candidates[0, 0, 0] == pytest.approx(0.1 * (5.0 - optimal) / geometry.step_length[0], rel=1e-3)
    assert np.all(np.linalg.norm(candidates[..., :2], axis=2) <= 1.0 + 1e-9)
    assert np.all(candidates[..., 2] == 0.0)
    obs = obs_layout.encode(spec, positions, np.zeros(4), positions, np.zeros((4, 0, 3)))
    assert not heuristic_candidates(obs, geometry)[1].any()


def test_policy_predict_with_ape2_selection_uses_the_critic():
    env = make_vec(num_sims=1)
    model = make_model(env)
    model.policy.critic = PreferenceCritic([-0.7, 0.7, 0.0])
    predictor = FireTeamEnv(6, seed=0).reward_predictor
    model.policy.candidate_scorer = candidate_predictor(lambda o, a: np.zeros(len(o)))
    model.policy.geometry = predictor
    obs = env.reset()
    model.policy.selection = "actor"
    actor_action, _ = model.predict(obs, deterministic=True)
    model.policy.selection = "ape2"
    chosen, _ = model.predict(obs, deterministic=True)
    # No fire known, no noise: the actor's action, its shrunk copies or a search candidate,
    # whichever the critic likes best.
    target = np.array([-0.7, 0.7, 0.0])
    shrunk = actor_action[:, None, :] * np.array([1.0, 0.5, 0.25])[None, :, None]
    search, searching = search_candidates(obs, predictor)
    assert searching.all()
    options = np.concatenate([shrunk, search], axis=1)
    best = np.argmin(((options - target) ** 2).sum(axis=2), axis=1)
    np.testing.assert_allclose(chosen, options[np.arange(2), best], atol=1e-6)
    stochastic, _ = model.predict(obs, deterministic=False)
    assert (
        np.linalg.norm(stochastic - target, axis=1).sum()
        <= np.linalg.norm(actor_action - target, axis=1).sum()
    )
    model.policy.selection = "bogus"
    with pytest.raises(ValueError, match="selection"):
        model.predict(obs)


def test_search_candidates_head_for_the_centre_round_it_and_apart_until_a_fire_is_known():
    from uavfire.agents.ape2 import SEARCH_COMMAND
    from uavfire.observation import decode

    env = FireTeamEnv(1, seed=0, observe_velocity=True)
    obs, _ = env.reset(seed=0)
    predictor = env.reward_predictor
    candidates, searching = search_candidates(obs, predictor)
    assert candidates.shape == (2, NUM_SEARCH, 3) and searching.all()
    seen = decode(predictor.spec, obs)
    centre = np.asarray(predictor.spec.arena_size[:2]) / 2
    toward = centre - seen.position[:, :2]
    toward /= np.linalg.norm(toward, axis=1, keepdims=True)
    np.testing.assert_allclose(candidates[:, 0, :2], SEARCH_COMMAND * toward, atol=1e-9)
    np.testing.assert_allclose(np.sum(candidates[:, 1, :2] * toward, axis=1), 0.0, atol=1e-9)
    np.testing.assert_allclose(candidates[:, 2, :2], -candidates[:, 1, :2], atol=1e-9)
    apart = seen.position[:, :2] - seen.teammate[:, :2]
    assert np.all(np.sum(candidates[:, 3, :2] * apart, axis=1) > 0)
    np.testing.assert_allclose(np.linalg.norm(candidates[..., :2], axis=2), SEARCH_COMMAND, atol=1e-9)
    assert np.all(candidates[..., 2] == 0.0)  # 3 m altitude: outside the 2 m bands, held
    # Near the ceiling a search candidate sinks; once a fire is known none is valid.
    from uavfire.observation import FIRST_FIRE_KNOWN, OWN_POSITION

    high = obs.copy()
    high[:, OWN_POSITION.stop - 1] = 1.0 - 0.5 / predictor.spec.arena_size[2]
    assert np.all(search_candidates(high, predictor)[0][..., 2] < 0)
    known = obs.copy()
    known[:, FIRST_FIRE_KNOWN] = 1.0
    assert not search_candidates(known, predictor)[1].any()


def test_ape2_noise_is_seeded_from_seed_unless_given():
    env = make_vec(num_sims=1)
    derived = make_model(env, seed=5, ape2_seed=None).ape2_rng.random(4)
    np.testing.assert_array_equal(derived, np.random.default_rng(6).random(4))
    explicit = make_model(env, seed=5, ape2_seed=11).ape2_rng.random(4)
    np.testing.assert_array_equal(explicit, np.random.default_rng(11).random(4))


def test_the_train_eval_switch_keeps_only_the_flag_where_no_layer_depends_on_it():
    # SB3 switches the mode every collected step and the update switches it back: with only
    # Linear/ReLU/Tanh layers the walk over the modules is skipped, the policy's flag kept.
    policy = make_model(make_vec(num_sims=1)).policy
    policy.set_training_mode(False)
    assert policy.training is False and policy.actor.training and policy.critic.training
    policy.set_training_mode(True)
    assert policy.training is True
    # a layer that does depend on it (dropout) makes it the full walk again
    policy.actor.mu.append(th.nn.Dropout(0.5))
    policy._mode_free = None
    policy.set_training_mode(False)
    assert not policy.actor.training and not policy.actor.mu[-1].training and not policy.critic.training
    policy.set_training_mode(True)
    assert policy.actor.mu[-1].training
