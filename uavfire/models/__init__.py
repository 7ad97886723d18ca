"""A model and the recipe it is trained with, below both training and evaluation: the
``TrainConfig`` (``config``) and the model files that load without unpickling (``files``)."""
