"""The observation contract: encode/decode, the spec, and sensor noise."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uavfire import observation as obs_layout
from uavfire.observation import ObservationSpec, decode, encode


def test_decode_inverts_encode(make_env):
    spec = make_env(6, observe_velocity=True).observation_spec
    rng = np.random.default_rng(0)
    positions = rng.uniform(0.5, 9.5, (3, 3))
    teammates = positions[[1, 0, 0]]
    fires = rng.uniform(1.0, 9.0, (3, 2, 3))
    velocities = rng.uniform(-1.0, 1.0, (3, 3))
    obs = encode(spec, positions, np.array([True, False, True]), teammates, fires, velocities)
    assert obs.shape == (3, spec.size) and obs.dtype == np.float32
    seen = decode(spec, obs)
    np.testing.assert_allclose(seen.position, positions, atol=1e-5)
    np.testing.assert_allclose(seen.teammate, teammates, atol=1e-5)
    np.testing.assert_allclose(seen.nearest_fire, fires[:, 0], atol=1e-5)
    np.testing.assert_allclose(seen.fires[:, :2], fires, atol=1e-5)
    np.testing.assert_allclose(seen.velocity, velocities, atol=1e-5)
    assert seen.fire_below.tolist() == [True, False, True]
    assert seen.fire_known.all() and seen.fires_known[:, :2].all() and not seen.fires_known[:, 2:].any()
    nothing = encode(spec, positions, np.zeros(3), teammates, np.zeros((3, 0, 3)), velocities)
    none_known = decode(spec, nothing)
    assert not none_known.fire_known.any() and not none_known.fires_known.any()
    with pytest.raises(ValueError, match="pass velocities"):
        encode(spec, positions, np.zeros(3), teammates, fires)
    with pytest.raises(ValueError, match=f"\\(B, {spec.size}\\)"):
        decode(spec, obs[:, :10])


def test_env_observations_decode_to_the_true_state(make_env):
    env = make_env(6, seed=3, observe_velocity=True)
    obs, _ = env.reset()
    for _ in range(4):
        obs, *_ = env.step(np.tile([[0.6, 0.2, 0.0]], (2, 1)))
    seen = decode(env.observation_spec, obs)
    np.testing.assert_allclose(seen.position, env.physics.drone_positions(), atol=1e-5)
    np.testing.assert_allclose(seen.teammate, env.physics.drone_positions()[::-1], atol=1e-5)
    np.testing.assert_allclose(seen.velocity, env.physics.drone_velocities(), atol=1e-4)
    assert seen.fire_known.tolist() == [env.task.known.any()] * 2


def test_the_spec_round_trips_through_json_and_names_its_differences(make_env):
    spec = make_env(5).observation_spec
    assert spec.size == obs_layout.observation_size(12) == 58
    assert spec.safety_margin(1) == pytest.approx(0.9) and spec.safety_margin(5) == pytest.approx(0.5)
    again = ObservationSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert again == spec and again.differences(spec) == []
    assert spec.differences(make_env(5, fire_radius=0.4).observation_spec) == ["fire_radius: 0.25 vs 0.4"]
    assert spec.differences(make_env(5, observe_velocity=True).observation_spec) == [
        "observe_velocity: False vs True"
    ]
    for bad in ({}, [], {**spec.to_dict(), "extra": 1}, {**spec.to_dict(), "fire_radius": "x"}):
        with pytest.raises(ValueError, match="observation spec"):
            ObservationSpec.from_dict(bad)


def test_observation_noise_is_off_by_default_and_leaves_the_physics_alone(make_env):
    actions = np.tile([[0.5, -0.3, 0.1]], (2, 1))

    def run(**noise):
        env = make_env(6, seed=11, observe_velocity=True, crash_probability=0.0, **noise)
        obs, _ = env.reset(seed=11)
        errors, velocity_errors, positions = [], [], []
        for _ in range(30):
            obs, *_ = env.step(actions)
            seen = decode(env.observation_spec, obs)
            errors.append(seen.position - env.physics.drone_positions())
            velocity_errors.append(seen.velocity - env.physics.drone_velocities())
            positions.append(env.physics.drone_positions().copy())
        return np.array(errors), np.array(velocity_errors), np.array(positions)

    clean, clean_v, truth = run()
    assert np.abs(clean).max() < 1e-5 and np.abs(clean_v).max() < 1e-4
    noisy, noisy_v, same_truth = run(position_noise=0.2, velocity_noise=0.3)
    np.testing.assert_array_equal(truth, same_truth)  # the noise draws touch no other random stream
    inside = (same_truth > 0.3) & (same_truth < 9.7)  # clipping at the arena's faces aside
    assert 0.15 < noisy[inside].std() < 0.25 and 0.2 < noisy_v.std() < 0.4
    with pytest.raises(ValueError, match="position_noise"):
        make_env(6, position_noise=-1.0)
    with pytest.raises(ValueError, match="velocity_noise"):
        make_env(6, velocity_noise=float("inf"))


# ----------------------------------------------------------------- the role input
@pytest.mark.parametrize("drones, roles", [(1, [0.0]), (2, [0.0, 1.0]), (3, [0.0, 0.5, 1.0])])
def test_the_role_is_the_last_entry_and_leaves_the_rest_as_it_was(make_env, drones: int, roles: list):
    plain = make_env(6, num_drones=drones, seed=4, observe_velocity=True)
    role = make_env(6, num_drones=drones, seed=4, observe_velocity=True, observe_role=True)
    assert role.observation_spec.size == plain.observation_spec.size + 1 == 62
    for _ in range(3):
        with_role, _ = role.reset()
        without, _ = plain.reset()
        for _ in range(3):
            action = np.tile([[0.5, -0.3, 0.1]], (drones, 1))
            with_role, *_ = role.step(action)
            without, *_ = plain.step(action)
        np.testing.assert_array_equal(with_role[:, :-1], without)  # velocity and all before it
        assert with_role[:, -1].tolist() == roles
        seen = decode(role.observation_spec, with_role)
        assert seen.role.tolist() == roles and decode(plain.observation_spec, without).role is None
        np.testing.assert_allclose(seen.velocity, role.physics.drone_velocities(), atol=1e-4)


def test_the_role_encodes_decodes_and_is_needed(make_env):
    spec = make_env(6, observe_role=True).observation_spec  # no velocity: the role follows the fires
    assert spec.size == 59 and spec.differences(make_env(6).observation_spec) == [
        "observe_role: True vs False"
    ]
    positions = np.array([[2.0, 5.0, 3.0], [18.0, 5.0, 3.0]])
    obs = encode(
        spec, positions, np.zeros(2), positions[::-1], np.zeros((2, 0, 3)), roles=np.array([0.0, 1.0])
    )
    assert obs[:, 58].tolist() == [0.0, 1.0] and decode(spec, obs).role.tolist() == [0.0, 1.0]
    with pytest.raises(ValueError, match="pass roles"):
        encode(spec, positions, np.zeros(2), positions[::-1], np.zeros((2, 0, 3)))


def test_a_spec_stored_before_the_role_input_reads_as_without_it(make_env):
    spec = make_env(5).observation_spec
    stored = {k: v for k, v in spec.to_dict().items() if k != "observe_role"}
    assert ObservationSpec.from_dict(stored) == spec and not spec.observe_role
    assert ObservationSpec.from_dict({**spec.to_dict(), "observe_role": True}).size == spec.size + 1


def test_a_model_of_a_role_recipe_sees_the_role(tmp_path):
    from uavfire.models.config import TrainConfig
    from uavfire.models.files import build_model, network_env

    config = TrainConfig(scenario=6, net_arch=(8, 8), env_overrides={"observe_role": True})
    model = build_model(config, network_env(config), buffer_size=1)
    assert model.actor.mu[0].in_features == 62 == model.critic.qf0[0].in_features - 3


# ----------------------------------------------------------------- the coverage input
def test_coverage_sectors_average_the_cells_in_each_sector_within_range():
    # cells at 1 m along +x, +y and -x of the drone at (5, 5); one beyond the range at +y
    cell_x = np.array([6.0, 5.0, 4.0, 5.0, 7.0])
    cell_y = np.array([5.2, 6.0, 5.0, 5.0 + obs_layout.COVERAGE_RANGES[0] + 0.1, 5.3])
    values = np.array([0.2, 0.5, 1.0, 0.0, 0.6])
    sectors = obs_layout.coverage_sectors(np.array([[5.0, 5.0, 3.0]]), cell_x, cell_y, values)
    expected = np.zeros(obs_layout.COVERAGE_SECTORS)
    expected[0] = (0.2 + 0.6) / 2  # both within 45° of +x
    expected[2] = 0.5  # +y is the start of the third sector (90°); the far cell is out of range
    expected[4] = 1.0  # -x: 180°
    np.testing.assert_allclose(sectors[0], expected)


def test_the_coverage_input_sits_before_the_role_and_follows_the_flown_cells(make_env):
    plain = make_env(6, seed=2, observe_velocity=True, observe_role=True)
    cover = make_env(6, seed=2, observe_velocity=True, observe_role=True, observe_coverage=True)
    spec = cover.observation_spec
    assert spec.size == plain.observation_spec.size + obs_layout.COVERAGE_SECTORS == 70
    with_cover, _ = cover.reset()
    without, _ = plain.reset()
    np.testing.assert_array_equal(with_cover[:, :61], without[:, :61])
    np.testing.assert_array_equal(with_cover[:, -1], without[:, -1])  # the role stays last
    assert np.all(decode(spec, with_cover).coverage == 1.0)  # nothing flown over at reset
    for _ in range(6):  # along +y, away from the central fire
        with_cover, *_ = cover.step(np.tile([[0.0, 0.7, 0.0]], (2, 1)))
        without, *_ = plain.step(np.tile([[0.0, 0.7, 0.0]], (2, 1)))
    np.testing.assert_array_equal(with_cover[:, :61], without[:, :61])
    seen = decode(spec, with_cover)
    behind = seen.coverage[:, 5:7].min(axis=1)  # the sectors down the flown track (225°–315°)
    ahead = seen.coverage[:, 0]
    assert np.all(behind < 1.0) and np.all(ahead == 1.0)
    # the decoded coverage is what the reward's grid holds around each drone
    task = cover.task
    expected = obs_layout.coverage_sectors(
        seen.position, task._cell_x, task._cell_y, task.reward.grid.values.ravel()
    )
    np.testing.assert_allclose(seen.coverage, expected, atol=1e-6)


def test_the_coverage_input_encodes_is_needed_and_is_off_in_old_specs(make_env):
    spec = make_env(6, observe_coverage=True).observation_spec
    positions = np.array([[3.0, 3.0, 3.0], [9.0, 5.0, 3.0]])
    with pytest.raises(ValueError, match="pass coverage"):
        encode(spec, positions, np.zeros(2), positions[::-1], np.zeros((2, 0, 3)))
    stored = {k: v for k, v in spec.to_dict().items() if k != "observe_coverage"}
    old = ObservationSpec.from_dict(stored)
    assert not old.observe_coverage and old.size == spec.size - obs_layout.COVERAGE_SECTORS
    assert spec.differences(old) == ["observe_coverage: True vs False"]


def test_ape2_steers_a_searching_drone_for_its_freshest_sectors(make_env):
    from uavfire.agents.ape2 import NUM_FRONTIER, NUM_SEARCH, APE2Settings, search_candidates, search_count

    env = make_env(6, observe_coverage=True)
    spec, predictor = env.observation_spec, env.reward_predictor
    positions = np.array([[5.0, 5.0, 3.0]])
    coverage = np.array([[0.1, 0.2, 0.9, 0.3, 0.0, 0.95, 0.1, 0.2]])
    obs = encode(spec, positions, np.zeros(1), positions + 3.0, np.zeros((1, 0, 3)), coverage=coverage)
    candidates, searching = search_candidates(obs, predictor)
    assert search_count(spec) == NUM_SEARCH + NUM_FRONTIER == candidates.shape[1] and searching.all()
    for k, sector in enumerate((5, 2)):  # the freshest first
        angle = (sector + 0.5) * np.pi / 4
        planar = candidates[0, NUM_SEARCH + k, :2]
        np.testing.assert_allclose(planar / np.linalg.norm(planar), [np.cos(angle), np.sin(angle)], atol=1e-6)
    families = APE2Settings().families(noisy=False, search=search_count(spec))
    assert (families == 4).sum() == NUM_SEARCH + NUM_FRONTIER
    assert search_count(make_env(6).observation_spec) == NUM_SEARCH


def test_a_second_coverage_ring_sees_past_the_first_and_steers_a_candidate():

    near, far = obs_layout.COVERAGE_RANGES
    cell_x = np.array([6.0, 5.0 - (near + 1.0), 5.0, 5.0 + far + 1.0])
    cell_y = np.array([5.0, 5.0, 5.0 + near, 5.0])
    values = np.array([0.2, 0.9, 0.4, 1.0])
    sectors = obs_layout.coverage_sectors(np.array([[5.0, 5.0]]), cell_x, cell_y, values, rings=2)
    expected = np.zeros(2 * obs_layout.COVERAGE_SECTORS)
    expected[0] = 0.2  # +x, 1 m: the near ring
    expected[2] = 0.4  # +y at exactly the near range: still the near ring
    expected[obs_layout.COVERAGE_SECTORS + 4] = 0.9  # -x, 6 m: the far ring; the cell 16 m away is in neither
    np.testing.assert_allclose(sectors[0], expected)
    np.testing.assert_allclose(
        obs_layout.coverage_sectors(np.array([[5.0, 5.0]]), cell_x, cell_y, values)[0], expected[:8]
    )


def test_two_rings_in_the_env_the_spec_and_ape2(make_env):
    from uavfire.agents.ape2 import NUM_FRONTIER, NUM_SEARCH, search_candidates, search_count

    env = make_env(6, observe_coverage=True, coverage_rings=2)
    spec = env.observation_spec
    assert spec.size == 58 + 16 and spec.coverage_rings == 2
    obs, _ = env.reset(seed=0)
    assert decode(spec, obs).coverage.shape == (2, 16)
    stored = {k: v for k, v in spec.to_dict().items() if k != "coverage_rings"}
    assert ObservationSpec.from_dict(stored).coverage_rings == 1  # a spec stored before the rings
    positions = np.array([[5.0, 5.0, 3.0]])
    coverage = np.zeros((1, 16))
    coverage[0, 3], coverage[0, 6], coverage[0, 8 + 1] = 0.5, 0.4, 1.0
    seen = encode(spec, positions, np.zeros(1), positions + 3.0, np.zeros((1, 0, 3)), coverage=coverage)
    candidates, _ = search_candidates(seen, env.reward_predictor)
    assert search_count(spec) == NUM_SEARCH + NUM_FRONTIER + 1 == candidates.shape[1]
    headings = np.arctan2(candidates[0, NUM_SEARCH:, 1], candidates[0, NUM_SEARCH:, 0]) % (2 * np.pi)
    np.testing.assert_allclose(headings, (np.array([3, 6, 1]) + 0.5) * np.pi / 4, atol=1e-6)
    with pytest.raises(ValueError, match="coverage_rings"):
        make_env(6, observe_coverage=True, coverage_rings=3)
