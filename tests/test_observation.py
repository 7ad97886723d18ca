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
