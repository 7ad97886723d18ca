"""Statistics over seeds, as the field now reports them (Agarwal et al., 2021, "Deep RL at
the edge of the statistical precipice"): the interquartile mean, its stratified bootstrap
confidence interval and the probability of improvement.

rliable, the reference implementation, does not run on this project's stack (its newest
allowed ``arch`` 7.x fails at import under pandas 3), so these are scipy's own routines:
``scipy.stats.trim_mean`` (25 % cut from each end: rliable's ``aggregate_iqm``),
``scipy.stats.bootstrap`` with one sample per stratum (each resampled on its own: the
stratified bootstrap; percentile intervals, rliable's default) and
``scipy.stats.mannwhitneyu`` (U / (n·m) = P(X > Y) + ½·P(X = Y), rliable's
``probability_of_improvement`` per task).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

IQM_CUT = 0.25
CONFIDENCE = 0.95
RESAMPLES = 2000
SEED = 0


def _samples(groups: Sequence[Sequence[float]] | np.ndarray) -> tuple[np.ndarray, ...]:
    if len(groups) and np.ndim(groups[0]) == 0:  # a flat sequence of values is one group
        groups = [groups]
    samples = tuple(np.asarray(group, dtype=np.float64).ravel() for group in groups)
    if not samples or any(len(sample) == 0 for sample in samples):
        raise ValueError("need at least one non-empty group of values")
    if any(not np.isfinite(sample).all() for sample in samples):
        raise ValueError("values must be finite")
    return samples


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: the mean of what is left after cutting 25 % from each end
    (``scipy.stats.trim_mean``; of n values, ⌊n/4⌋ are cut from each end)."""
    from scipy.stats import trim_mean

    (sample,) = _samples([values])
    return float(trim_mean(sample, IQM_CUT))


def iqm_ci(
    groups: Sequence[Sequence[float]] | np.ndarray,
    *,
    confidence: float = CONFIDENCE,
    resamples: int = RESAMPLES,
    seed: int = SEED,
) -> tuple[float, float, float]:
    """(IQM, low, high): the IQM of all values and its percentile bootstrap interval,
    resampling each group (stratum, e.g. one scenario's seeds) separately.  A flat array is
    one group.  With a stratum of fewer than two values there is no interval: (IQM, nan,
    nan).  ``seed`` fixes the resampling, so the same values give the same bounds."""
    from scipy.stats import bootstrap, trim_mean

    samples = _samples(groups)
    centre = float(trim_mean(np.concatenate(samples), IQM_CUT))
    if any(len(sample) < 2 for sample in samples):
        return centre, float("nan"), float("nan")

    def statistic(*resampled: np.ndarray, axis: int = -1) -> np.ndarray:
        return trim_mean(np.concatenate(resampled, axis=axis), IQM_CUT, axis=axis)

    result = bootstrap(
        samples,
        statistic,
        n_resamples=resamples,
        confidence_level=confidence,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    low, high = result.confidence_interval
    return centre, float(low), float(high)


def probability_of_improvement(
    x: Sequence[float] | Sequence[Sequence[float]], y: Sequence[float] | Sequence[Sequence[float]]
) -> float:
    """P(X > Y) + ½·P(X = Y) of a random run of X against one of Y (the Mann-Whitney U
    statistic over n·m), averaged over strata when both are given as lists of groups."""
    from scipy.stats import mannwhitneyu

    x_groups, y_groups = _samples(x), _samples(y)
    if len(x_groups) != len(y_groups):
        raise ValueError(f"x has {len(x_groups)} strata, y {len(y_groups)}")
    values = []
    for a, b in zip(x_groups, y_groups):
        values.append(float(mannwhitneyu(a, b).statistic) / (len(a) * len(b)))
    return float(np.mean(values))
