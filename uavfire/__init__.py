"""uavfire: MuJoCo quadrotor teams monitoring wildfires, and the RL stack that trains them."""

from uavfire.glbackend import select_backend  # imports no mujoco

# Off-screen rendering defaults to EGL (hardware on a GPU, Mesa in software on a CPU), or
# OSMesa where only its library loads; set before MuJoCo or dm_control pick a GL backend.
select_backend()

from uavfire.env import FireParallelEnv, FireTeamEnv, TeamEnv, parallel_env, register_gymnasium_ids  # noqa: E402
from uavfire.scenarios import SCENARIOS, Scenario, get_scenario  # noqa: E402

register_gymnasium_ids()

__all__ = [
    "SCENARIOS",
    "FireParallelEnv",
    "FireTeamEnv",
    "Scenario",
    "TeamEnv",
    "get_scenario",
    "parallel_env",
]
__version__ = "0.1.0"
