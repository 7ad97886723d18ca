# The paper's reward with the coverage input (issue 29's control for team-roles-coverage.yaml):
# where the fresh cells lie around each drone, and APE2's search candidates toward them.
#   uavfire train --config train/coverage.yaml --scenario 6
env_overrides:
  observe_coverage: true
