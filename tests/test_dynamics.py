"""Swappable drone models: the registry, the timescale properties every model meets, the
kinematic (paper) drone's exact unit step, a user's own MJCF and its contract, and the
quadrotor's fidelity options (motor lag, wind and gusts, ground effect), each off by default."""

import re

import numpy as np
import pytest

from tests.conftest import fly
from uavfire.dynamics import REGISTRY, available, check_drone_xml, load_dynamics
from uavfire.dynamics.quadrotor import ASSETS

F450 = ASSETS / "drones" / "f450.xml"
CORRIDOR = {
    "spawn_x": (0.8, 0.8),
    "spawn_y_left": (1.0, 1.0),
    "spawn_y_right": (9.0, 9.0),
    "spawn_jitter": 0.0,
}
FULL_X = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])


def step_lengths(env, actions, steps):
    """Per step, the largest distance (m) a drone moved."""
    lengths = []
    for _ in range(steps):
        before = env.physics.drone_positions().copy()
        _, _, terminated, _, _ = env.step(actions)
        assert not terminated
        lengths.append(np.linalg.norm(env.physics.drone_positions() - before, axis=1))
    return np.array(lengths)


def hover_drift(env, steps=50):
    env.reset()
    start = env.physics.drone_positions().copy()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(np.zeros((env.num_drones, 3)))
        assert not (terminated or truncated)
    return env.physics.drone_positions() - start


def heavy_f450(tmp_path, thrust_scale=2.0):
    """f450.xml with every mass doubled (3 kg) and the motors' top thrust scaled."""
    text = F450.read_text()
    text = re.sub(r'mass="([0-9.]+)"', lambda m: f'mass="{2 * float(m.group(1))}"', text)
    text = text.replace('ctrlrange="0 7.85"', f'ctrlrange="0 {7.85 * thrust_scale}"')
    path = tmp_path / "heavy.xml"
    path.write_text(text)
    return path


# ------------------------------------------------------------------ registry
def test_available_lists_the_registry_sorted_and_unknown_names_are_errors(make_env):
    assert available() == sorted(REGISTRY) == ["cf2", "f450", "kinematic"]
    with pytest.raises(ValueError, match=r"unknown dynamics 'x500'.*\['cf2', 'f450', 'kinematic'\]"):
        make_env(1, dynamics="x500")
    for name in available():
        assert make_env(1, dynamics=name).physics.dynamics.name == name


@pytest.mark.parametrize("name", available())
def test_every_model_tops_out_at_one_metre_per_step(make_env, name):
    env = make_env(1, dynamics=name)
    np.testing.assert_allclose(env.physics.dynamics.top_speed, (2.5, 2.5, 1.0))
    np.testing.assert_allclose(env.task.step_length, (1.0, 1.0, 0.4))


@pytest.mark.parametrize("name", available())
def test_every_model_hovers(make_env, name):
    env = make_env(6, seed=1, dynamics=name, crash_probability=0.0)
    assert np.linalg.norm(hover_drift(env), axis=1).max() < 0.3


@pytest.mark.parametrize("name", available())
def test_every_model_meets_the_timescale_properties(make_env, name):
    env = make_env(1, seed=0, dynamics=name, **CORRIDOR)
    env.reset()
    steady = step_lengths(env, FULL_X, 8)[-3:]
    assert 0.75 < steady.min() and steady.max() < 1.5, steady
    stops = step_lengths(env, np.zeros((2, 3)), 2)
    assert np.all(stops[1] < 0.1) and np.all(stops[0] + stops[1] < 1.0), stops


# ----------------------------------------------------------------- kinematic
def test_kinematic_moves_exactly_the_commanded_displacement(make_env):
    """Tolerance 1e-9 m (it is exact to rounding, ~1e-13 m): the setpoint is the free joint's
    velocity and no net force acts, so each physics step moves setpoint × timestep."""
    env = make_env(
        1, seed=0, dynamics="kinematic", spawn_x=(4.0, 4.0), spawn_y_left=(3.0, 3.0), spawn_y_right=(7.0, 7.0)
    )
    env.reset()
    period = env.task.control_period
    top = env.physics.dynamics.top_speed
    for action in ([1.0, 0, 0], [0, 1.0, 0], [0.6, 0.8, 0], [0, 0, 1.0], [0.3, -0.2, -0.5]):
        before = env.physics.drone_positions().copy()
        env.step(np.array([action, action]))
        expected = env.physics.dynamics.setpoints_from_actions(np.array([action]))[0] * period
        np.testing.assert_allclose(
            env.physics.drone_positions() - before, [expected, expected], rtol=0, atol=1e-9
        )
    assert top[0] * period == pytest.approx(1.0)
    # A zero command stops it at once; attitude stays level.
    before = env.physics.drone_positions().copy()
    env.step(np.zeros((2, 3)))
    np.testing.assert_allclose(env.physics.drone_positions(), before, rtol=0, atol=1e-9)
    np.testing.assert_allclose(env.physics.drone_quaternions(), [[1, 0, 0, 0]] * 2, atol=1e-12)


def test_kinematic_drone_collides_like_the_quadrotor(make_env):
    env = make_env(1, seed=0, dynamics="kinematic", spawn_jitter=0.0)
    env.reset()
    (_, _, terminated, _, infos), path = fly(env, [[1.0, 0, 0], [0, 0, 0]])
    assert terminated and infos[0]["crash"] == "fire" and not infos[1]["crashed"]
    assert path[:, 0, 0].max() <= 10.0 - 0.25 - 0.25 + 0.05
    env = make_env(1, seed=0, dynamics="kinematic", bounds="solid")
    env.reset()
    (_, _, terminated, _, infos), path = fly(env, [[0, 0, -1.0], [0, 0, 0]])
    assert terminated and infos[0]["crash"] == "boundary" and path[:, 0, 2].min() >= 0.25 - 0.05


def test_kinematic_geofence_keeps_random_flight_inside(make_env):
    env = make_env(6, seed=6, dynamics="kinematic", crash_probability=0.0)
    rng = np.random.default_rng(6)
    size = env.physics.arena_size
    inset = env.task.fence[0][0]
    env.reset()
    for _ in range(200):
        _, _, terminated, truncated, infos = env.step(rng.uniform(-1.0, 1.0, (2, 3)))
        positions = env.physics.drone_positions()
        assert infos[0]["crash"] != "boundary"
        assert (positions >= inset - 1e-9).all() and (positions <= size - inset + 1e-9).all()
        if terminated or truncated:
            env.reset()


# ----------------------------------------------------------------------- cf2
def test_cf2_is_a_micro_quadrotor_read_from_its_model(make_env):
    env = make_env(1, dynamics="cf2")
    dynamics = env.physics.dynamics
    np.testing.assert_allclose(dynamics.mass, 0.027)
    np.testing.assert_allclose(np.diag(dynamics.inertia[0]), (1.6572e-5, 1.6656e-5, 2.9262e-5))
    np.testing.assert_allclose(dynamics.thrust_range[0, :, 1], 0.1597)
    assert dynamics.max_collective_thrust[0] / (0.027 * 9.81) == pytest.approx(2.41, abs=0.01)
    np.testing.assert_allclose(env.physics.box_half_extent, 0.25)  # the paper's cube
    np.testing.assert_allclose(dynamics.hover_thrust().sum(axis=1), 0.027 * 9.81)
    assert dynamics.params.drag_coefficient == pytest.approx(0.0053)


@pytest.mark.parametrize("name", ["f450.xml", "cf2.xml"])
def test_shipped_models_meet_the_contract(name):
    assert check_drone_xml(ASSETS / "drones" / name) == (ASSETS / "drones" / name).resolve()


# ----------------------------------------------------------------- user MJCF
def test_a_user_mjcf_hovers_and_flies(make_env, tmp_path):
    path = heavy_f450(tmp_path)
    env = make_env(6, seed=1, drone_xml=str(path), crash_probability=0.0)
    np.testing.assert_allclose(env.physics.dynamics.mass, 3.0)
    assert env.physics.dynamics.mjcf_path == path.resolve()
    assert np.linalg.norm(hover_drift(env), axis=1).max() < 0.3
    env = make_env(1, seed=0, drone_xml=path, **CORRIDOR)
    env.reset()
    steady = step_lengths(env, FULL_X, 8)[-3:]
    assert steady.min() > 0.75, steady
    # The kinematic plug-in flies a user file too (only its body, box and mass matter).
    env = make_env(1, seed=0, dynamics="kinematic", drone_xml=path, **CORRIDOR)
    env.reset()
    np.testing.assert_allclose(step_lengths(env, FULL_X, 2), 1.0, atol=1e-9)


def _edit(tmp_path, old, new, name="broken.xml"):
    text = F450.read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def _not_xml(tmp_path):
    path = tmp_path / "junk.xml"
    path.write_text("<mujoco><worldbody>")
    return path


def _no_actuators(tmp_path):
    text = F450.read_text()
    block = text[text.index("<actuator>") : text.index("</actuator>") + len("</actuator>")]
    return _edit(tmp_path, block, "")


BROKEN = {
    "missing": (lambda tmp: tmp / "missing.xml", "no such file"),
    "not-xml": (_not_xml, "not XML"),
    "no-compile": (lambda tmp: _edit(tmp, "<worldbody>", "<worldbody><bogus/>"), "MuJoCo cannot compile"),
    "no-free-joint": (lambda tmp: _edit(tmp, '<freejoint name="root"/>', ""), "a <freejoint/>"),
    "no-drone-body": (
        lambda tmp: _edit(tmp, 'body name="drone"', 'body name="quad"'),
        "no body named 'drone'",
    ),
    "no-box": (lambda tmp: _edit(tmp, 'name="collision_box"', 'name="box"'), "no geom named 'collision_box'"),
    "no-thrust": (_no_actuators, "needs exactly four thrust <motor> actuators"),
    "misnamed-rotor": (lambda tmp: _edit(tmp, 'name="thrust_br"', 'name="thrust_rear"'), "thrust_rear"),
    "colliding-geom": (
        lambda tmp: _edit(tmp, 'contype="0" conaffinity="0" group="2" material', 'group="2" material'),
        "only 'collision_box' may collide",
    ),
    "too-weak": (lambda tmp: heavy_f450(tmp, thrust_scale=1.0), "too weak: thrust-to-weight 1.07"),
}


@pytest.mark.parametrize("case", BROKEN)
def test_a_broken_user_mjcf_is_a_clear_error_before_any_episode(make_env, tmp_path, case):
    make, message = BROKEN[case]
    path = make(tmp_path)
    with pytest.raises(ValueError, match=re.escape(message)) as error:
        make_env(1, drone_xml=str(path))
    assert str(path) in str(error.value)


def test_drone_xml_must_be_a_path(make_env):
    with pytest.raises(ValueError, match="drone_xml must be a file path"):
        make_env(1, drone_xml=3)


# ------------------------------------------------------------------- fidelity
def trajectory(make_env, steps=30, **overrides):
    env = make_env(1, seed=4, crash_probability=0.0, **overrides)
    rng = np.random.default_rng(4)
    env.reset()
    out = []
    for _ in range(steps):
        env.step(rng.uniform(-1.0, 1.0, (2, 3)))
        out.append(np.concatenate([env.physics.data.qpos, env.physics.data.qvel]))
    return np.array(out)


@pytest.mark.parametrize("name", ["f450", "cf2"])
def test_fidelity_options_are_off_by_default(make_env, name):
    params = load_dynamics(name).params
    assert (params.motor_time_constant, params.wind, params.gust_intensity, params.ground_effect) == (
        0.0,
        (0.0, 0.0, 0.0),
        0.0,
        False,
    )
    off = {"motor_time_constant": 0.0, "wind": [0, 0, 0], "gust_intensity": 0.0, "ground_effect": False}
    np.testing.assert_array_equal(
        trajectory(make_env, dynamics=name), trajectory(make_env, dynamics=name, dynamics_params=off)
    )


@pytest.mark.parametrize("name", ["f450", "cf2"])
def test_wind_pushes_a_hovering_drone_downwind(make_env, name):
    calm = hover_drift(make_env(1, seed=1, dynamics=name, crash_probability=0.0), steps=20)
    assert np.abs(calm).max() < 1e-3
    windy = hover_drift(
        make_env(1, seed=1, dynamics=name, crash_probability=0.0, dynamics_params={"wind": [0.0, 2.0, 0.0]}),
        steps=20,
    )
    assert windy[:, 1].min() > 0.05 and np.abs(windy[:, [0, 2]]).max() < 0.05, windy


def test_gusts_are_seeded_by_the_episode_and_leave_its_draws_alone(make_env):
    gusty = {"dynamics_params": {"gust_intensity": 1.0}}

    def run(seed, **overrides):
        env = make_env(1, seed=seed, crash_probability=0.0, **overrides)
        drift = hover_drift(env, steps=10)
        env.reset()
        return drift, env.physics.drone_positions().copy()

    drift_a, spawns_a = run(5, **gusty)
    drift_b, spawns_b = run(5, **gusty)
    drift_c, _ = run(6, **gusty)
    calm_drift, calm_spawns = run(5)
    np.testing.assert_array_equal(drift_a, drift_b)
    assert not np.allclose(drift_a, drift_c)
    assert np.abs(drift_a).max() > 0.05 and np.abs(calm_drift).max() < 1e-3
    np.testing.assert_array_equal(spawns_a, calm_spawns)  # the episode generator is not advanced


@pytest.mark.parametrize("name", ["f450", "cf2"])
def test_motor_lag_slows_the_response(make_env, name):
    def first_step(**params):
        env = make_env(1, seed=0, dynamics=name, dynamics_params=params, **CORRIDOR)
        env.reset()
        return step_lengths(env, FULL_X, 1)[0].max()

    prompt, lagged = first_step(), first_step(motor_time_constant=0.1)
    assert lagged < prompt - 0.01, (prompt, lagged)


def test_ground_effect_adds_thrust_near_the_floor(make_env):
    env = make_env(1, seed=0, dynamics_params={"ground_effect": True})
    dynamics = env.physics.dynamics
    assert dynamics._rotor_radius == pytest.approx(0.09)  # from the prop_* geoms
    assert dynamics.ground_effect_gain(0.09) == pytest.approx(1 / (1 - 1 / 16))
    assert dynamics.ground_effect_gain(0.0) == pytest.approx(4 / 3)
    assert dynamics.ground_effect_gain(3.0) == pytest.approx(1.0, abs=1e-4)

    def climb(**params):
        env = make_env(1, seed=0, dynamics_params=params)
        env.reset()
        low = env.physics.drone_positions().copy()
        low[:, 2] = 0.3  # rotors 0.34 m up, the box 5 cm above the floor
        env.physics.set_drone_states(low)
        env.physics.forward()
        start = env.physics.drone_positions()[:, 2].copy()
        env.step(np.zeros((2, 3)))
        return (env.physics.drone_positions()[:, 2] - start).min()

    assert climb(ground_effect=True) > climb() + 1e-4
    assert make_env(
        1, dynamics="cf2", dynamics_params={"ground_effect": True}
    ).physics.dynamics._rotor_radius == (pytest.approx(0.0225))


@pytest.mark.parametrize(
    "params, message",
    [
        ({"motor_time_constant": -0.01}, "motor_time_constant must be >= 0"),
        ({"gust_intensity": -1.0}, "gust_intensity must be >= 0"),
        ({"gust_time_constant": 0.0}, "gust_time_constant must be > 0"),
        ({"wind": [1.0, 2.0]}, "wind must be a 3-vector"),
        ({"wind": "east"}, "wind must be a 3-vector"),
        ({"ground_effect": "yes"}, "ground_effect must be true or false"),
        ({"rotor_radius": -0.1}, "rotor_radius must be >= 0"),
        ({"velocity_gain": 0.0}, "velocity_gain must be > 0"),
    ],
)
def test_bad_fidelity_parameters_are_value_errors(params, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        load_dynamics("f450", params)


def test_kinematic_rejects_quadrotor_parameters():
    with pytest.raises(ValueError, match=r"unknown dynamics parameter\(s\) \['wind'\]"):
        load_dynamics("kinematic", {"wind": [1, 0, 0]})
    assert load_dynamics("kinematic", {"max_horizontal_speed": 5.0}).max_horizontal_speed == 5.0


def test_ground_effect_without_a_rotor_radius_is_an_error(make_env, tmp_path):
    path = _edit(tmp_path, 'name="prop_fl"', 'name="blade_fl"', name="no_props.xml")
    with pytest.raises(ValueError, match="rotor_radius"):
        make_env(1, drone_xml=path, dynamics_params={"ground_effect": True})
    assert make_env(1, drone_xml=path, dynamics_params={"ground_effect": True, "rotor_radius": 0.1})
