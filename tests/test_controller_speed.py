"""The compiled quadrotor cascade (``uavfire/dynamics/cascade.py``) against the same function
run by the interpreter (``backend="python"``), and its geofence against the numpy one of
``DroneDynamics.fence`` (which the kinematic drone and the baselines use): the same motor
commands, external forces and trajectory to 1e-9 over hundreds of physics steps of random
setpoints, for both airframes, with the fidelity options off and on, and for the drones of two
scenes stacked into one call."""

import copy

import mujoco
import numpy as np
import pytest

from uavfire.dynamics import cascade, load_dynamics
from uavfire.dynamics.quadrotor import QuadrotorDynamics
from uavfire.env import FireTeamEnv
from uavfire.scene import ArenaPhysics, SceneSpec, drone_prefix

pytestmark = pytest.mark.skipif(not cascade.NUMBA, reason="numba is not installed")

STEPS = 400
FENCE = np.array([[0.55, 0.55, 0.55], [19.45, 9.45, 9.45]])  # the task's geofence (box 0.25 + 0.3)
OPTIONS = {
    "plain": {},
    "lag": {"motor_time_constant": 0.03},
    "wind+gusts": {"wind": [1.5, -0.5, 0.2], "gust_intensity": 0.8, "gust_time_constant": 0.5},
    "all": {
        "motor_time_constant": 0.05,
        "wind": [0.0, 2.0, 0.0],
        "gust_intensity": 0.5,
        "ground_effect": True,
    },
}


def physics_pair(name, params, num_drones):
    """Two scenes flying the same airframe: one under the compiled cascade, one under the
    same cascade uncompiled (the Python reference)."""
    compiled = load_dynamics(name, params)
    reference = QuadrotorDynamics(compiled.params, compiled.name, backend="python")
    assert (compiled.backend, reference.backend) == ("compiled", "python")
    spec = SceneSpec(num_drones=num_drones)
    return ArenaPhysics(spec, compiled), ArenaPhysics(spec, reference)


def start(physics, positions, quats, angular, seed):
    physics.reset(np.random.default_rng(seed))
    physics.set_drone_states(positions)
    physics.data.qpos[physics._qpos_index[:, 3:]] = quats
    physics.data.qvel[physics._qvel_index[:, 3:]] = angular
    physics.forward()


def random_start(rng, n, low_altitude=False):
    positions = np.column_stack([rng.uniform(1, 19, n), rng.uniform(1, 9, n), rng.uniform(0.5, 9.5, n)])
    if low_altitude:
        positions[:, 2] = rng.uniform(0.3, 0.6, n)  # rotors inside the ground-effect band
    tilt = rng.normal(size=(n, 3)) * 0.3  # a disturbed attitude: the mixer saturates at first
    quats = np.column_stack([np.ones(n), 0.5 * tilt])
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    return positions, quats, rng.normal(size=(n, 3)) * 2.0


def fly_pair(compiled, reference, rng, fence, steps=STEPS):
    """Random setpoints (new every 25 physics steps, up to 1.5x the top speed so the tilt
    limit binds); the commands and forces must agree at every step.  Returns how many rotor
    commands sat on a thrust limit, and the largest differences seen.  Both run as the scene
    runs them: one ``controller`` per setpoint, called before every physics step; every other
    segment the compiled side goes through ``apply`` (no fence) or ``_apply_cascade``."""
    top = compiled.dynamics.top_speed
    n = compiled.spec.num_drones
    saturated = 0
    worst = 0.0
    for step in range(steps):
        segment, at = divmod(step, 25)
        if at == 0:
            setpoints = rng.uniform(-1.5, 1.5, (n, 3)) * top
            reference_control = reference.dynamics.controller(
                reference.data, setpoints, fence, reference.drone_positions
            )
            compiled_control = compiled.dynamics.controller(compiled.data, setpoints, fence)
        reference_control()
        if segment % 2 == 0:
            compiled_control()
        elif fence is None:
            compiled.dynamics.apply(compiled.data, setpoints)
        else:
            compiled.dynamics._apply_cascade(compiled.data, setpoints, fence)
        for field in ("ctrl", "xfrc_applied"):
            np.testing.assert_allclose(
                getattr(compiled.data, field), getattr(reference.data, field), rtol=0, atol=1e-9
            )
        worst = max(worst, float(np.abs(compiled.data.ctrl - reference.data.ctrl).max()))
        ranges = compiled.model.actuator_ctrlrange
        saturated += int(
            np.isclose(compiled.data.ctrl, ranges[:, 0]).sum()
            + np.isclose(compiled.data.ctrl, ranges[:, 1]).sum()
        )
        mujoco.mj_step(compiled.model, compiled.data)
        mujoco.mj_step(reference.model, reference.data)
    for field in ("qpos", "qvel"):
        np.testing.assert_allclose(
            getattr(compiled.data, field), getattr(reference.data, field), rtol=0, atol=1e-9
        )
    return saturated, worst


@pytest.mark.parametrize("name", ["f450", "cf2"])
@pytest.mark.parametrize("option", sorted(OPTIONS))
@pytest.mark.parametrize("fenced", [False, True], ids=["free", "geofence"])
def test_compiled_cascade_reproduces_the_python_cascade(name, option, fenced):
    rng = np.random.default_rng([sorted(OPTIONS).index(option), int(fenced), len(name)])
    compiled, reference = physics_pair(name, OPTIONS[option], num_drones=3)
    state = random_start(rng, 3, low_altitude=option == "all")
    start(compiled, *state, seed=11)
    start(reference, *state, seed=11)
    saturated, _ = fly_pair(compiled, reference, rng, FENCE if fenced else None)
    if "motor_time_constant" not in OPTIONS[option]:  # a lagged rotor only nears its limit
        assert saturated > 0  # the collective-first desaturation ran, not only the linear mixer
    moved = np.abs(compiled.drone_positions() - state[0]).max()
    assert moved > 0.5  # the drones flew: the trajectory comparison is not of a hover


def test_the_kernels_fence_is_the_numpy_fence():
    """``cascade._fenced``, axis by axis, gives ``DroneDynamics.fence``'s setpoints: inside,
    near and past every face, at and beyond the top speed."""
    dynamics = physics_pair("f450", {}, num_drones=1)[0].dynamics
    rng = np.random.default_rng(2)
    positions = rng.uniform(FENCE[0] - 0.3, FENCE[1] + 0.3, (400, 3))
    positions[:100] = np.clip(positions[:100], FENCE[0], FENCE[0] + 0.5)  # close to the low faces
    setpoints = rng.uniform(-1.5, 1.5, (400, 3)) * dynamics.top_speed
    expected = dynamics.fence(positions, setpoints, *FENCE)
    lag, gain = dynamics.velocity_time_constant, 0.5 / dynamics.velocity_time_constant
    braking = dynamics.braking_acceleration
    fenced = [
        [cascade._fenced(s[a], p[a], FENCE[0, a], FENCE[1, a], braking[a], lag, gain) for a in range(3)]
        for p, s in zip(positions, setpoints)
    ]
    np.testing.assert_allclose(fenced, expected, rtol=0, atol=1e-12)
    assert (np.abs(expected - setpoints) > 1e-3).mean() > 0.1  # the fence bound many of them


def test_fence_on_the_compiled_path_matches_the_reference_near_every_face():
    """Drones started just inside each face, commanded outward at full speed."""
    compiled, reference = physics_pair("f450", {}, num_drones=6)
    positions = np.array(
        [[0.7, 5, 5], [19.3, 5, 5], [10, 0.7, 5], [10, 9.3, 5], [10, 5, 0.7], [10, 5, 9.3]], dtype=float
    )
    outward = np.sign(positions - np.array([10.0, 5.0, 5.0])) * (np.abs(positions - [10, 5, 5]) > 1)
    quats = np.tile([1.0, 0, 0, 0], (6, 1))
    for physics in (compiled, reference):
        start(physics, positions, quats, np.zeros((6, 3)), seed=0)
    limited = reference.dynamics.fence(positions, outward * compiled.dynamics.top_speed, *FENCE)
    assert np.abs(limited).max() < 0.5 * compiled.dynamics.top_speed.max()  # the fence binds here
    setpoints = outward * compiled.dynamics.top_speed
    reference_control = reference.dynamics.controller(
        reference.data, setpoints, FENCE, reference.drone_positions
    )
    compiled_control = compiled.dynamics.controller(compiled.data, setpoints, FENCE)
    for _ in range(200):
        reference_control()
        compiled_control()
        np.testing.assert_allclose(compiled.data.ctrl, reference.data.ctrl, rtol=0, atol=1e-9)
        mujoco.mj_step(compiled.model, compiled.data)
        mujoco.mj_step(reference.model, reference.data)
    inside = (compiled.drone_positions() > FENCE[0] - 0.05) & (compiled.drone_positions() < FENCE[1] + 0.05)
    assert inside.all()
    np.testing.assert_allclose(compiled.data.qpos, reference.data.qpos, rtol=0, atol=1e-9)


def test_the_env_flies_the_compiled_cascade_and_matches_the_reference_env(make_env):
    """Whole env steps (the scene's loop, the task's fence) give the same episode either way."""
    env = make_env(6, num_drones=2, seed=3, dynamics_params={"motor_time_constant": 0.02})
    reference = make_env(6, num_drones=2, seed=3, dynamics_params={"motor_time_constant": 0.02})
    assert env.physics.dynamics.backend == "compiled"
    physics = reference.physics
    python = QuadrotorDynamics(physics.dynamics.params, "f450", backend="python")
    frames = [mujoco.mj_name2id(physics.model, mujoco.mjtObj.mjOBJ_BODY, drone_prefix(i)) for i in range(2)]
    python.bind(
        physics.model,
        [drone_prefix(i) for i in range(2)],
        [int(physics.model.body_jntadr[f]) for f in frames],
    )
    physics.dynamics = python
    obs_a, _ = env.reset()
    obs_b, _ = reference.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        actions = rng.uniform(-1, 1, (2, 3))
        obs_a, reward_a, term_a, trunc_a, _ = env.step(actions)
        obs_b, reward_b, term_b, trunc_b, _ = reference.step(actions)
        np.testing.assert_allclose(env.physics.data.qpos, physics.data.qpos, rtol=0, atol=1e-9)
        np.testing.assert_allclose(reward_a, reward_b, rtol=0, atol=1e-9)
        assert (term_a, trunc_a) == (term_b, trunc_b)
        if term_a or trunc_a:
            break
    np.testing.assert_array_equal(obs_a, obs_b)


def test_one_call_serves_the_drones_of_stacked_scenes():
    """The kernel's scene axis: two scenes' states stacked, their drones' rows concatenated,
    give the same commands as one call per scene."""
    scenes = [physics_pair("f450", {"motor_time_constant": 0.03}, num_drones=2)[0] for _ in range(2)]
    rng = np.random.default_rng(5)
    for seed, physics in enumerate(scenes):
        start(physics, *random_start(rng, 2), seed=seed)
    setpoints = [rng.uniform(-1, 1, (2, 3)) * scenes[0].dynamics.top_speed for _ in scenes]
    state_before = [p.dynamics._kernel_state.copy() for p in scenes]
    stacked = {
        f: np.stack([getattr(p.data, f) for p in scenes]) for f in ("qpos", "qvel", "ctrl", "xfrc_applied")
    }
    for physics, sp in zip(scenes, setpoints):
        physics.dynamics.controller(physics.data, sp, FENCE)()
    dynamics = [p.dynamics for p in scenes]
    index = np.concatenate([d._kernel_index for d in dynamics])
    index[2:, cascade.I_SCENE] = 1
    state = np.concatenate(state_before)
    cascade.kernel()(
        stacked["qpos"],
        stacked["qvel"],
        stacked["ctrl"],
        stacked["xfrc_applied"],
        np.concatenate(setpoints),
        index,
        np.concatenate([d._kernel_const for d in dynamics]),
        dynamics[0]._kernel_gains,
        state,
        cascade.empty_noise(4),
        0,
        FENCE,
        dynamics[0]._kernel_flags | cascade.FENCE,
    )
    for k, physics in enumerate(scenes):
        np.testing.assert_array_equal(stacked["ctrl"][k], physics.data.ctrl)
        np.testing.assert_array_equal(stacked["xfrc_applied"][k], physics.data.xfrc_applied)
        np.testing.assert_array_equal(state[2 * k : 2 * k + 2], physics.dynamics._kernel_state)


def test_bad_backend_setpoints_and_data_are_value_errors():
    with pytest.raises(ValueError, match=r"backend must be one of \('auto', 'compiled', 'python'\)"):
        QuadrotorDynamics(backend="numpy")
    compiled, _ = physics_pair("f450", {}, num_drones=2)
    with pytest.raises(ValueError, match=r"velocity setpoints must be \(2, 3\), got shape \(3,\)"):
        compiled.dynamics.controller(compiled.data, np.zeros(3))
    with pytest.raises(ValueError, match=r"velocity setpoints must be \(2, 3\), got shape \(2, 2\)"):
        compiled.dynamics.apply(compiled.data, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"fence must be \(low, high\), each \(3,\), got shape \(2, 2\)"):
        compiled.dynamics.controller(compiled.data, np.zeros((2, 3)), np.zeros((2, 2)))
    other = ArenaPhysics(SceneSpec(num_drones=1), load_dynamics("f450"))
    with pytest.raises(ValueError, match="not of the model the quadrotor controller was bound to"):
        compiled.dynamics.apply(other.data, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="a geofence needs the drones' positions"):
        load_dynamics("kinematic").controller(compiled.data, np.zeros((2, 3)), FENCE)


def test_a_deep_copied_env_flies_its_own_data():
    """The cached (1, …) views of MjData's buffers are dropped on copy: the copy's controller
    writes into the copy's MjData, and both fly the same."""
    env = FireTeamEnv(6, num_drones=2, seed=1)
    env.reset()
    env.step(np.full((2, 3), 0.5))
    twin = copy.deepcopy(env)
    for _ in range(3):
        env.step(np.full((2, 3), 0.5))
        twin.step(np.full((2, 3), 0.5))
    assert twin.physics.dynamics._views[0] is twin.physics.data
    np.testing.assert_array_equal(twin.physics.data.qpos, env.physics.data.qpos)
    np.testing.assert_array_equal(twin.physics.data.ctrl, env.physics.data.ctrl)
