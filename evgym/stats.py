"""Interval estimates of learned results over seeds: the interquartile mean (IQM)
and its stratified-bootstrap confidence interval.

The practice of Agarwal et al., "Deep Reinforcement Learning at the Edge of the
Statistical Precipice" (NeurIPS 2021), as their library ``rliable`` computes it:

- the IQM is the 25 % trimmed mean of all scores, ``scipy.stats.trim_mean(x,
  0.25)`` over every (run, task) score: ``int(0.25 n)`` scores are cut from each
  end of the sorted scores and the rest averaged (n = 4: the middle two; n = 5:
  the middle three; n < 4: nothing is cut, the plain mean);
- the confidence interval is the percentile interval of the statistic over
  bootstrap replicates in which the runs are resampled with replacement
  *within each task* (the stratified bootstrap: every task keeps its number of
  runs), rliable's default ``method="percentile"``.

Here a *task* is a drive cycle and a *run* a training seed. ``rliable`` itself is
not a dependency: it ships no wheel, and it pulls in ``arch``, ``seaborn``,
``pandas`` and ``absl-py`` for the two functions below; these take a seeded
:class:`numpy.random.Generator`, so an interval is reproducible from its seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_REPS = 2000  # bootstrap replicates (rliable's default is 50 000; see the docs page)
DEFAULT_CONFIDENCE = 0.95


def iqm(scores) -> float:
    """Interquartile mean of all ``scores`` (any shape): the 25 % trimmed mean, as
    ``rliable.metrics.aggregate_iqm`` computes it."""
    x = np.sort(np.asarray(scores, dtype=float).ravel())
    if x.size == 0:
        raise ValueError("iqm of no scores")
    cut = int(0.25 * x.size)
    return float(x[cut:x.size - cut].mean())


def _iqm_rows(x: np.ndarray) -> np.ndarray:
    """IQM of each row of a 2-D array (one bootstrap replicate a row)."""
    x = np.sort(x, axis=1)
    cut = int(0.25 * x.shape[1])
    return x[:, cut:x.shape[1] - cut].mean(axis=1)


@dataclass(frozen=True)
class Interval:
    """A point estimate with its confidence interval over ``n`` scores."""

    point: float
    low: float
    high: float
    n: int
    confidence: float


def stratified_bootstrap_ci(scores, *, reps: int = DEFAULT_REPS,
                            confidence: float = DEFAULT_CONFIDENCE,
                            seed: int = 0) -> Interval:
    """IQM of ``scores`` and its stratified-bootstrap percentile interval.

    ``scores``: a 1-D array (runs of one task) or a 2-D array ``(runs, tasks)``;
    each replicate resamples the runs of every task (column) independently with
    replacement. ``seed`` seeds the :class:`numpy.random.Generator`: the same
    scores and seed give the same interval.
    """
    x = np.asarray(scores, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0 or x.shape[1] == 0:
        raise ValueError(f"scores must be a non-empty (runs,) or (runs, tasks) array, "
                         f"got shape {np.shape(scores)}")
    if not np.all(np.isfinite(x)):
        raise ValueError("scores must be finite")
    if isinstance(reps, bool) or int(reps) != reps or reps < 1:
        raise ValueError(f"reps must be a positive integer, got {reps!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    runs, tasks = x.shape
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, runs, size=(int(reps), runs, tasks))  # run drawn per task
    replicates = np.take_along_axis(x[None, :, :], idx, axis=1).reshape(int(reps), -1)
    stats = _iqm_rows(replicates)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.percentile(stats, [100.0 * alpha, 100.0 * (1.0 - alpha)])
    return Interval(point=iqm(x), low=float(low), high=float(high), n=runs,
                    confidence=float(confidence))
