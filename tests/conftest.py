import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from uavfire.env import FireTeamEnv  # noqa: E402

# The test files by their share of the suite's time (measured with --durations=60, longest
# first); under `--dist loadfile --no-loadscope-reorder` xdist hands the files out in this
# order, then the rest in collection order.
SLOWEST_FILES = (
    "test_sweep.py",
    "test_run_safety.py",
    "test_overlap.py",
    "test_hostile_inputs.py",
    "test_train.py",
    "test_returns.py",
    "test_selection.py",
    "test_speed.py",
)


def pytest_collection_modifyitems(items):
    """Put the slowest files' tests first (a stable sort: each file keeps its own order)."""
    rank = {name: index for index, name in enumerate(SLOWEST_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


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
