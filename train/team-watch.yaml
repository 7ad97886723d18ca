# Every fire-watching term counted once (issue 29's reward change, the second step): the
# default recipe with proximity, optimal distance and lateral patrol paid only to the drone
# nearest a fire (RewardConfig.team_watch, docs/reward.md).
#   uavfire train --config train/team-watch.yaml --scenario 6
env_overrides:
  team_watch: true
