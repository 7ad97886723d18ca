"""The public faces: PettingZoo, Gymnasium ids, SB3 compatibility, bad input."""

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import uavfire
from uavfire.env import FireTeamEnv

SCENARIO_NUMBERS = [1, 2, 3, 4, 5, 6]


@pytest.mark.parametrize("scenario", SCENARIO_NUMBERS)
def test_pettingzoo_parallel_api(scenario):
    env = uavfire.parallel_env(scenario, seed=0, max_steps=60)
    parallel_api_test(env, num_cycles=100)
    env.close()


def test_agents_and_spaces():
    env = uavfire.parallel_env(1, num_drones=3, seed=0)
    obs, infos = env.reset(seed=0)
    assert env.agents == ["drone_0", "drone_1", "drone_2"]
    for agent in env.agents:
        assert env.action_space(agent) == gym.spaces.Box(-1, 1, (3,), np.float32)
        assert obs[agent].shape == (58,) and obs[agent].dtype == np.float32
        assert env.observation_space(agent).contains(obs[agent])
        for key in ("distance_to_fire", "crash", "fires_seen", "tiles_viewed", "reward_terms"):
            assert key in infos[agent]


def test_episode_end_removes_all_agents():
    env = uavfire.parallel_env(1, seed=0, max_steps=3)
    env.reset()
    for _ in range(3):
        _, _, terminations, truncations, _ = env.step({a: np.zeros(3) for a in env.agents})
    assert all(truncations.values()) and not any(terminations.values()) and env.agents == []


@pytest.mark.parametrize("scenario", SCENARIO_NUMBERS)
def test_gymnasium_ids_pass_both_checkers(scenario):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(f"uavfire/Scenario{scenario}-v0")
    gym_check(env.unwrapped, skip_render_check=True)
    sb3_check(env.unwrapped, warn=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (116,)
    _, reward, _, _, info = env.step(env.action_space.sample())
    assert reward == pytest.approx(sum(info["reward_terms"].values()))
    env.close()


def test_stock_ppo_trains_a_few_hundred_steps():
    from stable_baselines3 import PPO

    env = gym.make("uavfire/Scenario1-v0", max_steps=50)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=128,
        batch_size=64,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [32, 32]},
    )
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert action.shape == (6,)


@pytest.mark.parametrize("num_drones", [1, 2, 3, 5, 8])
def test_any_team_size(num_drones):
    env = FireTeamEnv(4, num_drones=num_drones, seed=0)
    obs, infos = env.reset()
    assert obs.shape == (num_drones, 58) and len(infos) == num_drones
    left = env.snapshot()["drone_positions"][0::2, 0]
    right = env.snapshot()["drone_positions"][1::2, 0]
    assert (left < 5).all() and (right > 15).all()
    obs, rewards, *_ = env.step(np.zeros((num_drones, 3)))
    assert np.isfinite(obs).all() and rewards.shape == (num_drones,)


def test_observation_is_58_finite_floats_in_layout(make_env):
    env = make_env(3, seed=0)
    obs, _ = env.reset()
    positions = env.physics.drone_positions()
    assert obs.shape == (2, 58) and np.isfinite(obs).all()
    np.testing.assert_allclose(obs[:, 0:3], positions / (20, 10, 10), rtol=1e-6)
    np.testing.assert_allclose(obs[0, 4:7], obs[1, 0:3])  # the other drone's position
    np.testing.assert_allclose(obs[1, 4:7], obs[0, 0:3])


def test_fires_seen_by_one_drone_appear_for_the_team(make_env):
    # Drone 0 starts next to the centre fire, drone 1 far away: both see it in their obs.
    env = make_env(1, seed=0, spawn_x=(7.0, 18.0), spawn_jitter=0.0)
    obs, infos = env.reset()
    assert infos[0]["fires_seen"] == 1
    for drone in (0, 1):
        np.testing.assert_allclose(obs[drone, 7:10], (0.5, 0.5, 0.5))
        np.testing.assert_allclose(obs[drone, 10:14], (0.5, 0.5, 0.5, 1.0))
        assert (obs[drone, 14:] == 0).all()
    far = make_env(1, seed=0, spawn_jitter=0.0)
    obs, infos = far.reset()
    assert infos[0]["fires_seen"] == 0 and (obs[:, 7:] == 0).all()


def test_known_fires_nearest_first(make_env):
    env = make_env(3, seed=0, sensor_range=30.0)
    obs, infos = env.reset()
    assert infos[0]["fires_seen"] == 8
    slots = obs[0, 10:].reshape(12, 4)
    assert (slots[:8, 3] == 1).all() and (slots[8:] == 0).all()
    xy = slots[:8, :2] * (20, 10)
    own = env.physics.drone_positions()[0, :2]
    distances = np.linalg.norm(xy - own, axis=1)
    assert (np.diff(distances) >= -1e-6).all()


def test_snapshot_and_curriculum(make_env):
    env = make_env(6, seed=0)
    env.reset()
    snap = env.snapshot()
    assert snap["drone_positions"].shape == (2, 3) and snap["step"] == 0
    for level, margin in zip(range(1, 6), (0.9, 0.8, 0.7, 0.6, 0.5)):
        env.set_curriculum_level(level)
        assert env.snapshot()["curriculum_level"] == level
        assert env.snapshot()["safety_margin"] == pytest.approx(margin)
        assert env.reward_predictor.safety_margin == pytest.approx(margin)
    for bad in (0, 6, 2.5, True):
        with pytest.raises(ValueError, match="1, 2, 3, 4, 5"):
            env.set_curriculum_level(bad)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_raise(make_env, bad):
    env = make_env(1, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([[bad, 0, 0], [0, 0, 0]]))


def test_out_of_range_actions_are_clipped(make_env):
    results = []
    for scale in (1.0, 7.0):
        env = make_env(1, seed=0)
        env.reset()
        for _ in range(5):
            obs, *_ = env.step(np.array([[scale, -scale, scale], [-scale, 0, 0]]))
        results.append(obs)
    np.testing.assert_array_equal(results[0], results[1])


def test_step_before_reset_raises(make_env):
    env = make_env(1)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 3)))


def test_bad_render_mode_and_scenario():
    with pytest.raises(ValueError, match="render_mode"):
        uavfire.parallel_env(1, render_mode="human")
    with pytest.raises(ValueError, match=r"\[1, 2, 3, 4, 5, 6, 7\]"):
        uavfire.parallel_env(9)


def test_observe_velocity_appends_three_entries(make_env):
    env = make_env(1, seed=0, observe_velocity=True, spawn_jitter=0.0)
    obs, _ = env.reset()
    assert obs.shape == (2, 61) and env.observation_size == 61
    np.testing.assert_allclose(obs[:, 58:], 0.5)  # at rest
    for _ in range(4):
        obs, *_ = env.step(np.array([[1.0, 0, 0], [0, 0, 0]]))
    velocity = env.physics.drone_velocities()[0]
    assert obs[0, 58] == pytest.approx((velocity[0] / 2.5 + 1) / 2, rel=1e-5) and obs[0, 58] > 0.9
    assert uavfire.parallel_env(1, observe_velocity=True).observation_space("drone_0").shape == (61,)
