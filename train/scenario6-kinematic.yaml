# Scenario 6 flown by the `kinematic` dynamics plug-in (uavfire.dynamics.REGISTRY); everything else is the default TrainConfig.
scenario: 6
env_overrides:
  dynamics: kinematic
