"""Sweeps: every (scenario, configuration, seed) of a grid trained and evaluated as one
Ray Tune trial (``uavfire sweep``, ``uavfire.cli.sweep``), then summarised over seeds.

- ``spec``: the grid, schedule and evaluation (``eval/sweep.yaml``), and the jobs.
- ``jobs``: what a trial does in a worker (train or resume, then evaluate; or the baselines).
- ``runner``: the Ray Tune driver (skip, resume, retry, lock, progress).
- ``results``: ``results.csv``, ``summary.csv`` and ``results.md``, the table the findings show.
- ``stats``: IQM, stratified bootstrap intervals, probability of improvement (scipy).
- ``figures``: Figure 6, the success, distance and trade-off plots of ``DIR/figures/``.

A sweep folder ``DIR``::

    .lock, sweep.json            the lock; the settings every result depends on
    runs/sN/CONFIG/seedS/        each trial's training run folder (``uavfire.training.trainer``)
    evals/sN/CONFIG/seedS.json   its ``uavfire eval`` summary (+ a ``sweep`` block)
    baselines/sN/NAME.json       the heuristic baselines, evaluated once per scenario
    failures.json                trials that failed in the last invocation, with their errors
    results.csv, summary.csv, results.md
    figures/                     ``uavfire.sweep.figures``
    ray/                         Ray Tune's own experiment folders

This package imports Ray only when a sweep runs (``ray`` extra).
"""
