import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from uavfire.env import FireTeamEnv  # noqa: E402


def fly(env: FireTeamEnv, actions, max_steps: int = 400):
    """Step with constant ``actions`` (N, 3) until the episode ends; returns the last
    step's (obs, rewards, terminated, truncated, infos) and the positions seen."""
    positions = [env.physics.drone_positions().copy()]
    for _ in range(max_steps):
        result = env.step(np.asarray(actions, dtype=np.float64))
        positions.append(env.physics.drone_positions().copy())
        if result[2] or result[3]:
            return result, np.array(positions)
    raise AssertionError("episode did not end")


@pytest.fixture
def make_env():
    envs = []

    def factory(scenario: int, **kwargs) -> FireTeamEnv:
        env = FireTeamEnv(scenario, **kwargs)
        envs.append(env)
        return env

    yield factory
    for env in envs:
        env.close()
