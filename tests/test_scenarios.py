"""Each scenario's layout is what the README's scenario table says; resets are seeded."""

import numpy as np
import pytest

from uavfire.scenarios import SCENARIOS, get_scenario


def test_seven_scenarios_numbered_one_to_seven():
    assert sorted(SCENARIOS) == [1, 2, 3, 4, 5, 6, 7]  # the paper's six and the wind-driven front
    assert all(SCENARIOS[k].number == k for k in SCENARIOS)


@pytest.mark.parametrize("bad", [0, 8, -1, "5", 5.0, True, None])
def test_bad_scenario_lists_the_valid_ones(bad):
    with pytest.raises(ValueError, match=r"\[1, 2, 3, 4, 5, 6, 7\]"):
        get_scenario(bad)


def test_scenario_1_static_centre_fire(make_env):
    env = make_env(1, seed=0)
    env.reset()
    snap = env.snapshot()
    np.testing.assert_allclose(snap["fire_centers"], [[10.0, 5.0]])
    np.testing.assert_allclose(snap["fire_radii"], [0.25])
    assert env.scenario.spread_probability == 0 and env.scenario.crash_probability == 0


def test_scenario_2_spreads_from_one_centre_fire(make_env):
    env = make_env(2, seed=0)
    env.reset()
    np.testing.assert_allclose(env.snapshot()["fire_centers"], [[10.0, 5.0]])
    assert env.scenario.spread_probability == pytest.approx(0.0002)
    assert env.scenario.spread_radius == 5.0 and env.scenario.spread_min_separation == 1.5


def test_scenario_3_line_of_eight_and_spawns_clear_of_it(make_env):
    env = make_env(3, seed=0)
    env.reset()
    centres = env.snapshot()["fire_centers"]
    np.testing.assert_allclose(centres[:, 0], 1.25 + 2.5 * np.arange(8))
    np.testing.assert_allclose(centres[:, 1], 5.0)
    nominal = env.scenario.spawn_points(2)
    np.testing.assert_allclose(nominal[:, :2], [[2.0, 2.5], [18.0, 7.5]])


def test_scenario_4_random_fires_separated_and_clear_of_spawns(make_env):
    env = make_env(4)
    spawns = env.scenario.spawn_points(2)[:, :2]
    layouts = []
    for seed in range(20):
        env.reset(seed=seed)
        centres = env.snapshot()["fire_centers"]
        assert len(centres) == 5
        gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2) + np.eye(5) * 99
        assert gaps.min() >= 2.0
        assert np.linalg.norm(spawns[:, None] - centres[None], axis=2).min() >= 2.5
        assert (centres - 0.25 >= 0).all() and (centres[:, 0] + 0.25 <= 20).all()
        assert (centres[:, 1] + 0.25 <= 10).all()
        layouts.append(centres)
    assert not np.allclose(layouts[0], layouts[1])


def test_scenario_5_wall_leaves_no_gap_for_a_box(make_env):
    env = make_env(5, seed=0)
    env.reset()
    centres = env.snapshot()["fire_centers"]
    np.testing.assert_allclose(centres[:, 0], 10.0)
    ys = np.sort(centres[:, 1])
    radius = env.scenario.fire_radius
    gaps = np.diff(ys) - 2 * radius
    box = 2 * env.physics.box_half_extent[0]
    assert gaps.max() < box and ys[0] - radius < box and 10 - (ys[-1] + radius) < box
    assert env.scenario.crash_probability == pytest.approx(0.0006)


def test_scenario_6_large_central_fire(make_env):
    env = make_env(6, seed=0)
    env.reset()
    np.testing.assert_allclose(env.snapshot()["fire_centers"], [[10.0, 5.0]])
    np.testing.assert_allclose(env.snapshot()["fire_radii"], [2.5])


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_spawns_default_left_right_with_small_jitter(make_env, scenario):
    env = make_env(scenario)
    for seed in range(5):
        env.reset(seed=seed)
        positions = env.snapshot()["drone_positions"]
        nominal = env.scenario.spawn_points(2)
        assert np.linalg.norm(positions[:, :2] - nominal[:, :2], axis=1).max() <= 0.5 + 1e-9
        assert positions[0, 0] < 10 < positions[1, 0]
        distance = min(info["distance_to_fire"] for info in env.reset(seed=seed)[1])
        assert distance > env.snapshot()["safety_margin"]


def test_seeded_resets_reproduce_and_seeds_differ(make_env):
    env = make_env(4)
    first = env.reset(seed=7)[0]
    snap = env.snapshot()
    again = env.reset(seed=7)[0]
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(snap["fire_centers"], env.snapshot()["fire_centers"])
    other = env.reset(seed=8)[0]
    assert not np.array_equal(first, other)
    assert not np.array_equal(snap["fire_centers"], env.snapshot()["fire_centers"])


def test_seeded_episodes_reproduce_step_by_step(make_env):
    runs = []
    for _ in range(2):
        env = make_env(2, seed=3, spread_probability=0.05)
        env.reset()
        rng = np.random.default_rng(0)
        trace = []
        for _ in range(40):
            obs, rewards, terminated, truncated, _ = env.step(rng.uniform(-0.4, 0.4, (2, 3)))
            trace.append(np.concatenate([obs.ravel(), rewards]))
            if terminated or truncated:
                break
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_every_number_is_an_override(make_env):
    env = make_env(3, num_fires=4, fire_radius=0.4, line_y=3.0, seed=0)
    env.reset()
    snap = env.snapshot()
    assert len(snap["fire_centers"]) == 4
    np.testing.assert_allclose(snap["fire_centers"][:, 1], 3.0)
    np.testing.assert_allclose(snap["fire_radii"], 0.4)


@pytest.mark.parametrize("name", ["spred_probability", "maxsteps"])
def test_unknown_override_is_named(make_env, name):
    with pytest.raises(TypeError, match=name):
        make_env(2, **{name: 0.1})


def test_bad_override_values_raise():
    from uavfire.env import FireTeamEnv

    with pytest.raises(ValueError, match="crash_probability"):
        FireTeamEnv(5, crash_probability=1.5)
    with pytest.raises(ValueError, match="max_steps"):
        FireTeamEnv(1, max_steps=0)
    with pytest.raises(ValueError, match="num_drones"):
        FireTeamEnv(1, num_drones=0)
