"""evgym.stats: the interquartile mean and its stratified-bootstrap interval."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from evgym.stats import iqm, stratified_bootstrap_ci


@pytest.mark.parametrize("scores, expected", [
    ([1.0, 2.0, 3.0, 4.0], 2.5),             # n = 4: the middle two
    ([1.0, 2.0, 3.0, 4.0, 100.0], 3.0),      # n = 5: the middle three, the outlier cut
    ([5.0, 1.0, 3.0], 3.0),                  # n < 4: nothing cut, the mean
    ([7, 6, 5, 4, 3, 2, 1, 0], 3.5),         # n = 8: 2 cut each end, mean of 2..5
    ([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0], [3.0, 13.0]], 6.5),  # 2-D: 2, 3, 10, 11
])
def test_iqm_by_hand(scores, expected):
    assert iqm(scores) == pytest.approx(expected, abs=1e-12)


def test_iqm_is_rliables_trimmed_mean():
    rng = np.random.default_rng(3)
    for n in (4, 5, 7, 10, 33):
        x = rng.standard_cauchy(n)
        assert iqm(x) == pytest.approx(sps.trim_mean(x, 0.25), rel=1e-12)


def test_interval_of_a_normal_sample_has_the_asymptotic_width():
    # the 25 % trimmed mean of N(mu, 1) has asymptotic variance 1.195 / n (the
    # winsorized variance 0.2988 over (1 - 2 * 0.25)^2); the 95 % interval is about
    # +-1.96 of its standard error around the estimate
    n = 400
    x = np.random.default_rng(11).normal(2.0, 1.0, n)
    ci = stratified_bootstrap_ci(x, reps=4000, seed=0)
    half = 1.96 * np.sqrt(1.195 / n)
    assert ci.low < ci.point < ci.high
    assert ci.high - ci.low == pytest.approx(2 * half, rel=0.15)
    assert ci.low < 2.0 < ci.high
    assert ci.n == n and ci.confidence == 0.95


def test_interval_covers_the_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(5)
    trials, hits = 200, 0
    for i in range(trials):
        x = rng.normal(0.0, 1.0, 20)
        ci = stratified_bootstrap_ci(x, reps=1000, seed=i)
        hits += ci.low <= 0.0 <= ci.high
    # percentile intervals under-cover a little at n = 20; a broken bootstrap (no
    # resampling, a one-sided interval, the wrong percentiles) lands far outside
    assert 0.85 <= hits / trials <= 0.995


def test_resampling_is_stratified_by_task():
    # task 0 scores 0 in every run, task 1 scores 100: a stratified replicate always
    # holds five of each, so its IQM (the middle six of ten) is 50, every time; a
    # bootstrap that pooled the tasks would vary
    scores = np.column_stack([np.zeros(5), np.full(5, 100.0)])
    ci = stratified_bootstrap_ci(scores, reps=500, seed=1)
    assert (ci.point, ci.low, ci.high) == (50.0, 50.0, 50.0)
    assert ci.n == 5


def test_same_seed_same_interval_other_seed_other_interval():
    x = np.random.default_rng(2).exponential(1.0, 9)
    a = stratified_bootstrap_ci(x, seed=7)
    b = stratified_bootstrap_ci(x, seed=7)
    c = stratified_bootstrap_ci(x, seed=8)
    assert a == b
    assert (a.low, a.high) != (c.low, c.high)


def test_confidence_widens_the_interval():
    x = np.random.default_rng(4).normal(0.0, 1.0, 30)
    narrow = stratified_bootstrap_ci(x, confidence=0.5, seed=0)
    wide = stratified_bootstrap_ci(x, confidence=0.99, seed=0)
    assert wide.low < narrow.low < narrow.high < wide.high


@pytest.mark.parametrize("kwargs, match", [
    ({"scores": []}, "non-empty"),
    ({"scores": [1.0, np.nan]}, "finite"),
    ({"scores": [1.0, 2.0], "reps": 0}, "reps"),
    ({"scores": [1.0, 2.0], "confidence": 1.0}, "confidence"),
    ({"scores": np.zeros((2, 2, 2))}, "shape"),
])
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        stratified_bootstrap_ci(**kwargs)
    if "scores" in kwargs and np.size(kwargs["scores"]) == 0:
        with pytest.raises(ValueError, match="no scores"):
            iqm(kwargs["scores"])
