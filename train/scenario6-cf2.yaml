# Scenario 6 flown by the `cf2` dynamics plug-in (uavfire.dynamics.REGISTRY); everything else is the default TrainConfig.
scenario: 6
env_overrides:
  dynamics: cf2
