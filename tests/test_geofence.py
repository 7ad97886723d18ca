"""The geofence under adversarial commands: whatever the policy asks for (actions in [-1, 1]^3),
no drone reaches a face, in every scenario, for both quadrotor airframes; and far from the
faces the fence leaves flight as it was.  ``uavfire/geofence_stress.py`` measures the same
families at length (more sequences, every period, clearances and tilts)."""

import itertools

import numpy as np
import pytest

from uavfire.dynamics import cascade
from uavfire.geofence_stress import stress_env

FACES = [(axis, sign) for axis in range(3) for sign in (-1.0, 1.0)]  # x-, x+, y-, y+, floor, ceiling
PERIODS = (1, 2, 5, 10)
STEPS = 300
DRONES = 16  # the env's largest team: drones do not collide with each other, so one
# simulation flies 16 independent sequences; any boundary contact ends the episode.


def adversarial_sequences(scenario: int) -> list:
    """16 sequences (step → action (3,)): a held full stick at each face; full sticks on all
    three axes flipped every 1, 2, 5 and 10 steps; random full sticks redrawn every step and
    every 2 steps; a full stick held at a face while the two other axes flip every 1, 2, 5
    or 10 steps (the faces rotate with the scenario, so over 1-6 each face gets every period)."""
    rng = np.random.default_rng(scenario)
    out = []
    for axis, sign in FACES:
        action = np.zeros(3)
        action[axis] = sign
        out.append(lambda t, a=action: a)
    for k in PERIODS:
        start = rng.choice((-1.0, 1.0), size=3)
        out.append(lambda t, s=start, k=k: s * (1.0 if (t // k) % 2 == 0 else -1.0))
    for k in (1, 2):
        draws = rng.choice((-1.0, 1.0), size=(STEPS // k + 1, 3))
        out.append(lambda t, d=draws, k=k: d[t // k])
    for j, k in enumerate(PERIODS):
        axis, sign = FACES[(scenario + j) % 6]
        others = [a for a in range(3) if a != axis]
        start = rng.choice((-1.0, 1.0), size=2)

        def held(t, axis=axis, sign=sign, others=others, start=start, k=k):
            action = np.zeros(3)
            action[axis] = sign
            action[others] = start * (1.0 if (t // k) % 2 == 0 else -1.0)
            return action

        out.append(held)
    assert len(out) == DRONES
    return out


@pytest.mark.skipif(not cascade.NUMBA, reason="numba is not installed (uncompiled, too slow here)")
@pytest.mark.parametrize("model", ["f450", "cf2"])
@pytest.mark.parametrize("scenario", [1, 2, 3, 4, 5, 6, 7])
def test_no_command_sequence_reaches_a_face(scenario, model):
    env = stress_env(scenario, model, DRONES, seed=scenario)  # only the faces remain to hit
    try:
        _fly_adversarial(env, scenario)
    finally:
        env.close()


@pytest.mark.parametrize("model", ["f450", "cf2"])
def test_a_hovering_team_holds_its_place_in_the_known_wind_of_scenario_7(model):
    # Scenario 7's steady 3-6 m/s wind is known to the autopilot (Scenario.wind_known): its
    # drag is fed forward, so 16 drones commanded to hover stay put for a whole episode.
    # As an unknown disturbance the same wind carries them through the fence.
    hover = np.zeros((DRONES, 3))
    for known in (True, False):
        env = stress_env(7, model, DRONES, seed=3, wind_known=known)
        try:
            assert np.linalg.norm(env.task.wind) >= 3.0
            start = env.physics.drone_positions().copy()
            crash = None
            for t in range(STEPS):  # noqa: B007 - t counts the steps flown
                _, _, terminated, _, infos = env.step(hover)
                crash = infos[0]["crash"]
                if terminated:
                    break
            drift = np.linalg.norm(env.physics.drone_positions() - start, axis=1).max()
        finally:
            env.close()
        if known:
            assert crash is None and t + 1 == STEPS
            assert drift < 0.1
        else:
            assert crash == "boundary" and t + 1 < STEPS


def _fly_adversarial(env, scenario: int) -> None:
    sequences = adversarial_sequences(scenario)
    size = env.physics.arena_size
    closest = np.inf
    for t in range(STEPS):
        _, _, terminated, truncated, infos = env.step(np.stack([s(t) for s in sequences]))
        crashed = [i for i, info in enumerate(infos) if info["crashed"]]
        assert infos[0]["crash"] is None, f"step {t + 1}: {infos[0]['crash']} crash of drones {crashed}"
        positions = env.physics.drone_positions()
        closest = min(closest, (positions - 0.25).min(), (size - positions - 0.25).min())
        assert not terminated and truncated == (t + 1 == STEPS)
    assert closest > 0.0  # every level box stayed off every face


@pytest.mark.parametrize("model", ["f450", "cf2"])
def test_the_fence_does_not_act_far_from_the_faces(make_env, model):
    """Gentle commands in the middle of the arena, no rotor at a limit: the same trajectory
    with the geofence on and with solid walls (no fence at all), to rounding (the fence's
    mixer adds the yaw torque in a pass of its own; where a rotor saturates it keeps roll and
    pitch before yaw, anywhere under the fence)."""
    envs = [
        make_env(1, num_drones=2, seed=0, dynamics=model, crash_probability=0.0, bounds=bounds)
        for bounds in ("geofence", "solid")
    ]
    start = np.array([[8.0, 4.0, 5.0], [12.0, 6.0, 5.5]])
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.2, 0.2, (15, 2, 3))
    paths = []
    for env in envs:
        env.reset()
        env.physics.set_drone_states(start)
        env.physics.forward()
        path = []
        control = env.physics.dynamics.controller
        ranges = env.physics.model.actuator_ctrlrange

        def watched(data, setpoints, fence=None, positions=None, control=control, ranges=ranges):
            step = control(data, setpoints, fence, positions)

            def run():
                step()
                assert ((data.ctrl > ranges[:, 0] + 1e-9) & (data.ctrl < ranges[:, 1] - 1e-9)).all()

            return run

        env.physics.dynamics.controller = watched
        for action in actions:
            env.step(action)
            path.append(env.physics.data.qpos.copy())
        paths.append(np.array(path))
    fenced, solid = paths
    positions = envs[0].physics.drone_positions()
    assert np.abs(positions - start).max() > 0.3  # the drones flew
    np.testing.assert_allclose(fenced, solid, rtol=0, atol=1e-9)


def test_the_guard_brakes_only_where_the_velocity_would_cross_the_fence_line():
    guard = cascade._guard
    # 9 m of room at 2.5 m/s: off.  0.5 m of room at 2.5 m/s: on, at the limit (the lag alone
    # eats 0.625 m).  Moving away from the face: off.
    assert guard(1.0, 2.5, 0.55, 10.0, 4.8, 6.9, 0.25) == 0.0
    assert guard(9.5, 2.5, 0.55, 10.0, 4.8, 6.9, 0.25) == -6.9
    assert guard(0.6, 2.5, 0.55, 10.0, 4.8, 6.9, 0.25) == 0.0
    assert guard(1.05, -2.5, 0.55, 10.0, 4.8, 6.9, 0.25) == 6.9
    # At or past the line a slow drone is left to the setpoint cap (the room reads as 2 cm).
    assert guard(0.5, -0.2, 0.55, 10.0, 2.8, 4.0, 0.25) == 0.0  # 0.04 / 0.04 = 1 m/s²
    assert guard(0.5, -1.0, 0.55, 10.0, 2.8, 4.0, 0.25) == 4.0
    # In between: the deceleration that stops at the line after the lag, v² / 2(d - v·τ).
    room, speed = 2.0, 2.5
    need = speed**2 / (2 * (room - speed * 0.25))
    assert need > 2.0 and guard(10.0 - room, speed, 0.55, 10.0, 2.0, 6.9, 0.25) == pytest.approx(-need)
    assert guard(10.0 - room, speed, 0.55, 10.0, need + 0.1, 6.9, 0.25) == 0.0
    for position, velocity in itertools.product(np.linspace(0.6, 9.9, 12), np.linspace(-3, 3, 13)):
        brake = guard(position, velocity, 0.55, 10.0, 4.8, 6.9, 0.25)
        assert brake * velocity <= 0.0 and abs(brake) <= 6.9
