# train/team-roles-coverage.yaml with the coverage input's second ring (5-15 m), where the
# fresh cells on the far side of the fire show, and an APE2 search candidate toward its
# freshest sector (issue 29; docs/reward.md, "Dividing the work").
#   uavfire train --config train/team-roles-coverage2.yaml --scenario 6
env_overrides:
  team_roles: true
  observe_role: true
  observe_coverage: true
  coverage_rings: 2
