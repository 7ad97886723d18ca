"""Agents: the SB3 VecEnv adapter and APE2-TD3."""

from uavfire.agents.ape2 import APE2TD3, APE2Policy, APE2Settings, candidate_predictor
from uavfire.agents.policy import team_policy
from uavfire.agents.vec_env import EpisodeSummary, FireTeamVecEnv

__all__ = [
    "APE2TD3",
    "APE2Policy",
    "APE2Settings",
    "EpisodeSummary",
    "FireTeamVecEnv",
    "candidate_predictor",
    "team_policy",
]
