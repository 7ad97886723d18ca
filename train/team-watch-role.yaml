# team_watch with the role input (issue 29's third step): the fire-watching terms paid only to
# the drone nearest a fire, and each drone's index / (N - 1) as the observation's last entry,
# so that the shared policy can give the drones different parts (docs/reward.md).
#   uavfire train --config train/team-watch-role.yaml --scenario 6
env_overrides:
  team_watch: true
  observe_role: true
