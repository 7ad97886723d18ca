"""Reports drawn from a run or a scenario: a training run's figures (``figures``), the
rollout-and-video loop (``video``) and the scenario overview (``scenario_figures``).  One
frame of an arena is drawn by ``uavfire.rendering``, below; a sweep's figures are
``uavfire.sweep.figures``.
"""
