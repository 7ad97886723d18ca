# Scenario 7 (the wind-driven front, docs/fire.md) with the default TrainConfig (uavfire/training/config.py): `uavfire train --config train/scenario7.yaml` uses it.
# Add any TrainConfig field to override its default; explicit command-line flags override this file.
scenario: 7
