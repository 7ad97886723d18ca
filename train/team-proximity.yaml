# The team's proximity counted once (issue 29's reward change): the default recipe with the
# proximity term paid only to the drone nearest a fire (RewardConfig.team_proximity, docs/reward.md).
#   uavfire train --config train/team-proximity.yaml --scenario 6
env_overrides:
  team_proximity: true
