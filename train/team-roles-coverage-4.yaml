# train/team-roles-coverage.yaml with four drones: drone 0 watches, drones 1-3 scout (issue 29,
# "Bigger teams" in docs/reward.md).
#   uavfire train --config train/team-roles-coverage-4.yaml --scenario 6
num_drones: 4
env_overrides:
  team_roles: true
  observe_role: true
  observe_coverage: true
