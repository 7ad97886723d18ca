# Fixed parts (issue 29): drone 0 the watcher, paid every fire-watching term; the others
# scouts, paid only fresh cells, moving and the danger ramp, with APE2's search candidates
# kept for them while a fire is known; the role input tells the shared policy which it flies
# (docs/reward.md, "Dividing the work").
#   uavfire train --config train/team-roles.yaml --scenario 6
env_overrides:
  team_roles: true
  observe_role: true
