# Fixed parts with the coverage input (issue 29): team_roles (drone 0 watches, the others
# scout) and, in the observation, where the fresh cells lie around each drone (eight 45°
# sectors of the exploration grid), with APE2's search candidates toward the freshest ones
# (docs/reward.md, "Dividing the work").
#   uavfire train --config train/team-roles-coverage.yaml --scenario 6
env_overrides:
  team_roles: true
  observe_role: true
  observe_coverage: true
