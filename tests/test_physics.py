"""Flight and contact physics: hover, velocity response, fire and boundary crashes,
the spread rule and the random crash rate."""

import numpy as np
import pytest

from tests.conftest import fly
from uavfire.fire import FireField
from uavfire.scenarios import SCENARIOS


def test_controller_reads_mass_and_inertia_from_the_model(make_env):
    env = make_env(1)
    dynamics = env.physics.dynamics
    model = env.physics.model
    np.testing.assert_allclose(dynamics.mass, model.body_subtreemass[dynamics.body_ids])
    # Same tensor as the model's principal inertia (the controller rotates it into the body frame).
    np.testing.assert_allclose(
        np.linalg.eigvalsh(dynamics.inertia),
        np.sort(model.body_inertia[dynamics.body_ids], axis=1),
        rtol=1e-9,
    )
    np.testing.assert_allclose(dynamics.inertia[0], np.diag([0.0144424, 0.0144424, 0.0276077]), atol=1e-6)
    # Hover thrust balances the weight the model computes.
    np.testing.assert_allclose(dynamics.hover_thrust().sum(axis=1), dynamics.mass * 9.81)


def test_thrust_is_four_rotor_motors_with_yaw_reaction(make_env):
    model = make_env(1).physics.model
    names = [model.actuator(i).name for i in range(model.nu)]
    assert names[:4] == [f"drone_0/thrust_{r}" for r in ("fl", "fr", "bl", "br")]
    gear = model.actuator_gear[:4]
    np.testing.assert_allclose(gear[:, 2], 1.0)
    assert np.all(np.abs(gear[:, 5]) > 0) and gear[:, 5].sum() == pytest.approx(0.0)


@pytest.mark.parametrize("scenario", [1, 6])
def test_hover_with_zero_command_drifts_less_than_0_3_over_50_steps(make_env, scenario):
    env = make_env(scenario, seed=1)
    env.reset()
    start = env.physics.drone_positions().copy()
    for _ in range(50):
        _, _, terminated, truncated, _ = env.step(np.zeros((2, 3)))
        assert not (terminated or truncated)
    assert np.linalg.norm(env.physics.drone_positions() - start, axis=1).max() < 0.3


def test_hover_recovers_from_a_disturbed_start(make_env):
    env = make_env(1, seed=1)
    env.reset()
    env.physics.data.qvel[env.physics._qvel_index[:, :3]] = (1.0, -1.0, 0.5)
    env.physics.data.qvel[env.physics._qvel_index[:, 3:]] = (2.0, -2.0, 1.0)
    for _ in range(40):
        env.step(np.zeros((2, 3)))
    assert np.abs(env.physics.drone_velocities()).max() < 0.05
    quat = env.physics.drone_quaternions()
    assert np.abs(quat[:, 0]).min() > 0.999  # level, zero yaw


def test_full_command_moves_more_than_threshold_per_step(make_env):
    # Drones start far left in a long corridor so they reach steady state before a wall.
    env = make_env(
        1, seed=0, spawn_x=(0.8, 0.8), spawn_y_left=(1.0, 1.0), spawn_y_right=(9.0, 9.0), spawn_jitter=0.0
    )
    env.reset()
    steps = []
    for _ in range(8):
        before = env.physics.drone_positions().copy()
        _, _, terminated, _, _ = env.step(np.array([[1.0, 0, 0], [1.0, 0, 0]]))
        assert not terminated
        steps.append(np.linalg.norm(env.physics.drone_positions() - before, axis=1))
    # Steady state: between the paper's 0.75-unit movement threshold and 1.5 m per step.
    steady = np.array(steps[-3:])
    assert 0.75 < steady.min() and steady.max() < 1.5, steady
    assert env.task.step_length[0] == pytest.approx(1.0)  # 2.5 m/s × 0.4 s
    # Altitude holds while cruising (the controller tracks vz = 0).
    assert np.abs(env.physics.drone_positions()[:, 2] - 3.0).max() < 0.3
    # A zero command from full speed: below 0.1 m per step within two steps, under 1 m in all.
    stops = []
    for _ in range(2):
        before = env.physics.drone_positions().copy()
        env.step(np.zeros((2, 3)))
        stops.append(np.linalg.norm(env.physics.drone_positions() - before, axis=1))
    assert np.all(stops[1] < 0.1) and np.all(stops[0] + stops[1] < 1.0), stops


def test_unknown_bounds_is_an_error_naming_both(make_env):
    with pytest.raises(ValueError, match="geofence.*solid"):
        make_env(1, bounds="walls")


@pytest.mark.parametrize("scenario", [1, 2, 3, 4, 5, 6])
def test_geofence_keeps_random_flight_off_every_face(make_env, scenario):
    env = make_env(scenario, seed=scenario, crash_probability=0.0)
    rng = np.random.default_rng(scenario)
    size = env.physics.arena_size
    env.reset()
    closest = np.inf
    for _ in range(300):
        _, _, terminated, truncated, infos = env.step(rng.uniform(-1.0, 1.0, (2, 3)))
        positions = env.physics.drone_positions()
        closest = min(closest, (positions - 0.25).min(), (size - positions - 0.25).min())
        assert infos[0]["crash"] != "boundary"
        if terminated or truncated:
            env.reset()
    assert closest > 0.0


def test_geofence_stops_a_full_speed_dash_at_each_face(make_env):
    env = make_env(1, num_drones=1, seed=0)
    size = env.physics.arena_size
    for action in ([1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]):
        env.reset()
        for _ in range(30 if action[0] <= 0 else 2):
            _, _, terminated, _, _ = env.step(np.array([action]))
            assert not terminated
        position = env.physics.drone_positions()[0]
        assert (position - 0.25).min() > 0.05 and (size - position - 0.25).min() > 0.05


def test_vertical_command_climbs(make_env):
    env = make_env(1, seed=0)
    env.reset()
    z0 = env.physics.drone_positions()[:, 2].copy()
    for _ in range(10):
        env.step(np.array([[0, 0, 1.0], [0, 0, 1.0]]))
    assert (env.physics.drone_positions()[:, 2] - z0).min() > 1.0


def test_flying_into_a_fire_crashes_before_passing_through(make_env):
    env = make_env(1, seed=0, spawn_jitter=0.0)
    env.reset()
    (obs, rewards, terminated, truncated, infos), path = fly(env, [[1.0, 0, 0], [0, 0, 0]])
    assert terminated and not truncated
    assert infos[0]["crash"] == "fire" and infos[0]["crashed"] and not infos[1]["crashed"]
    # The box stopped at the cylinder's surface, never inside or past it.
    assert path[:, 0, 0].max() <= 10.0 - 0.25 - 0.25 + 0.05
    assert infos[0]["reward_terms"]["collision"] < 0


@pytest.mark.parametrize("y", [0.3, 2.5, 5.0, 5.25, 7.5, 9.7])
def test_scenario_5_firewall_is_impassable(make_env, y):
    # Aim at a fire centre and at the seams between fires: every approach ends in the wall.
    env = make_env(
        5,
        seed=0,
        crash_probability=0.0,
        spawn_jitter=0.0,
        spawn_y_left=(2 * y - 10.0, 10.0) if y > 5 else (0.0, 2 * y),
    )
    env.reset()
    assert env.physics.drone_positions()[0, 1] == pytest.approx(y)
    (_, _, terminated, _, infos), path = fly(env, [[1.0, 0, 0], [0, 0, 0]])
    assert terminated and infos[0]["crash"] == "fire"
    assert path[:, 0, 0].max() < 10.0


@pytest.mark.parametrize(
    "action, axis",
    [([-1.0, 0, 0], 0), ([0, 1.0, 0], 1), ([0, 0, 1.0], 2), ([0, 0, -1.0], 2)],
)
def test_leaving_the_arena_is_a_boundary_crash(make_env, action, axis):
    env = make_env(1, seed=0, bounds="solid")
    env.reset()
    (_, _, terminated, truncated, infos), path = fly(env, [action, [0, 0, 0]])
    assert terminated and not truncated and infos[0]["crash"] == "boundary"
    assert path[:, 0, axis].min() >= -0.05 and path[:, 0, axis].max() <= (20, 10, 10)[axis] + 0.05


def test_time_limit_truncates(make_env):
    env = make_env(1, seed=0, max_steps=25)
    env.reset()
    (_, _, terminated, truncated, infos), path = fly(env, [[0, 0, 0], [0, 0, 0]])
    assert truncated and not terminated and len(path) == 26 and infos[0]["crash"] is None


def test_spread_rule_rate_and_geometry():
    scenario = SCENARIOS[2].with_overrides(spread_probability=0.3)
    rng = np.random.default_rng(0)
    trials, ignitions = 4000, 0
    for _ in range(trials):
        field = FireField(8, scenario.fire_radius)
        field.ignite_layout(np.array([[10.0, 5.0]]))
        ignitions += field.spread(scenario, rng, keep_clear=np.zeros((0, 2)), clearance=0.0)
        if field.count == 2:
            child = field.lit_centres()[1]
            distance = np.linalg.norm(child - (10.0, 5.0))
            assert 1.5 <= distance <= 5.0
            assert 0.25 <= child[1] <= 9.75
    # Expected rate: p × P(proposal kept).  A proposal is uniform in the 5 m disk; it is
    # kept when ≥ 1.5 m from the parent and the fire lies inside the arena.
    samples = np.random.default_rng(1).uniform(-5, 5, (400_000, 2))
    samples = samples[np.linalg.norm(samples, axis=1) <= 5]
    kept = (np.linalg.norm(samples, axis=1) >= 1.5) & (np.abs(samples[:, 1]) <= 4.75)
    expected = 0.3 * kept.mean() * trials
    sigma = np.sqrt(expected * (1 - 0.3 * kept.mean()))
    assert abs(ignitions - expected) < 4 * sigma, (ignitions, expected)


def test_spread_respects_pool_cap_and_separation(make_env):
    env = make_env(2, seed=0, spread_probability=0.5, fire_pool_size=6, max_steps=200)
    env.reset()
    for _ in range(60):
        _, _, terminated, truncated, _ = env.step(np.zeros((2, 3)))
        if terminated or truncated:
            break
    centres = env.snapshot()["fire_centers"]
    assert len(centres) == 6
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2) + np.eye(len(centres)) * 99
    assert gaps.min() >= 1.5
    # Lit pool fires are where the physics puts them; parked ones are far away.
    mocap = env.physics.data.mocap_pos
    np.testing.assert_allclose(np.sort(mocap[mocap[:, 2] > 0][:, :2], axis=0), np.sort(centres, axis=0))


def test_random_crash_rate(make_env):
    p = 0.05
    env = make_env(5, seed=0, crash_probability=p, max_steps=300)
    lengths = []
    for _ in range(300):
        env.reset()
        (_, _, terminated, _, infos), path = fly(env, np.zeros((2, 3)))
        assert terminated and infos[0]["crash"] == "random"
        lengths.append(len(path) - 1)
    per_step = 1 - (1 - p) ** 2  # either of two drones
    mean = 1 / per_step
    std_of_mean = np.sqrt((1 - per_step) / per_step**2 / len(lengths))
    assert abs(np.mean(lengths) - mean) < 4 * std_of_mean, (np.mean(lengths), mean)


def test_dynamics_params_override_the_plug_in(make_env):
    env = make_env(1, seed=0, dynamics_params={"max_horizontal_speed": 5.0, "velocity_gain": 3.0})
    assert env.physics.dynamics.max_horizontal_speed == 5.0
    assert env.physics.dynamics.params.gains.velocity_gain == 3.0
    np.testing.assert_allclose(env.task.step_length[:2], 2.0)  # 5 m/s × 0.4 s
    with pytest.raises(ValueError, match="bogus.*max_tilt_deg"):
        make_env(1, dynamics_params={"bogus": 1.0})
