# train/team-roles-coverage.yaml with the cells' regeneration off (issue 29): a cell pays the
# exploration term once an episode, so a scout is paid for new ground only, and the coverage
# input shows where the unvisited cells lie (docs/reward.md, "Dividing the work").
#   uavfire train --config train/team-roles-coverage-noregen.yaml --scenario 6
env_overrides:
  team_roles: true
  observe_role: true
  observe_coverage: true
  disabled_rewards: [regeneration]
