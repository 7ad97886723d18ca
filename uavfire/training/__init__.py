"""Training APE2-TD3 (or plain TD3) into a run folder: the training loop (``trainer``),
checkpoints and the run folder's lock (``checkpoints``), the per-episode metrics
(``metrics``) and the choice of the run's best kept model (``selection``).  The recipe and
the model files are ``uavfire.models``'; ``uavfire train`` (``uavfire.cli.train``) drives it."""
