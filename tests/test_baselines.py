"""Non-learned baselines do what their names say."""

import numpy as np
import pytest

from uavfire.baselines import BASELINES, make_baseline


def run_episode(env, policy, seed=0):
    obs, _ = env.reset(seed=seed)
    policy.reset()
    distances = []
    for _ in range(env.config.max_steps):
        obs, _, terminated, truncated, infos = env.step(policy(obs))
        distances.append(np.mean([info["distance_to_fire"] for info in infos]))
        if terminated or truncated:
            break
    return infos, truncated, np.array(distances)


@pytest.mark.parametrize("scenario", [1, 6])
def test_orbit_circles_the_fire_near_the_optimal_distance(make_env, scenario):
    env = make_env(scenario, seed=0)
    env.set_curriculum_level(5)
    infos, truncated, distances = run_episode(env, make_baseline("orbit", env))
    assert truncated and infos[0]["crash"] is None and infos[0]["fires_seen"] == 1
    assert abs(np.mean(distances[100:]) - env.reward_config.optimal_distance) < 0.75


def test_lawnmower_sweeps_the_floor(make_env):
    env = make_env(1, seed=0)
    infos, truncated, _ = run_episode(env, make_baseline("lawnmower", env))
    assert truncated and infos[0]["tiles_viewed"] > 120


def test_random_is_seeded(make_env):
    env = make_env(1, seed=0)
    a = make_baseline("random", env, seed=3)(np.zeros((2, 58)))
    b = make_baseline("random", env, seed=3)(np.zeros((2, 58)))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a).max() <= 1


def test_unknown_baseline_lists_the_names(make_env):
    with pytest.raises(ValueError, match="lawnmower"):
        make_baseline("spiral", make_env(1))
    assert BASELINES == ("random", "lawnmower", "orbit", "divided")


@pytest.mark.parametrize("scenario", [3, 6])
def test_divided_team_watches_the_fire_and_sweeps_around_it(make_env, scenario):
    """Drone 0 holds the fire near d*, drone 1 crosses the line of fires (3) or flies round
    the large one (6) without touching either, and the team views most of the floor."""
    env = make_env(scenario, seed=0, curriculum_level=5)
    policy = make_baseline("divided", env)
    obs, _ = env.reset(seed=0)
    policy.reset()
    nearest, watched = [], []
    for _ in range(env.config.max_steps):
        obs, _, terminated, truncated, infos = env.step(policy(obs))
        distances = env.known_fire_distances()
        nearest.append(distances[0])
        watched.append(distances.min() <= env.reward_config.optimal_distance + 0.5)
        if terminated or truncated:
            break
    assert truncated and infos[0]["crash"] is None
    assert np.mean(watched) > 0.9 and abs(np.median(nearest) - env.reward_config.optimal_distance) < 0.5
    assert infos[0]["tiles_viewed"] > 170  # orbit alone: ~100 to 120
