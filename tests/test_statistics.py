"""IQM and bootstrap intervals on data with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from brachium.statistics import bootstrap_ci, describe, describe_each, iqm


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(range(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm([1.0, 2.0, 3.0, 4.0, 1000.0, math.nan]) == pytest.approx(2.75, abs=0.3)
    assert math.isnan(iqm([math.nan]))


def test_bootstrap_interval_of_the_mean_covers_the_truth_about_95_percent_of_the_time():
    rng = np.random.default_rng(1)
    hits = 0
    trials = 200
    for k in range(trials):
        sample = rng.normal(3.0, 2.0, size=40)
        low, high = bootstrap_ci(sample, "mean", resamples=999, seed=k)
        hits += low <= 3.0 <= high
    assert 0.88 <= hits / trials <= 0.99  # percentile bootstrap: a little under 95 % at n=40


def test_bootstrap_interval_shrinks_with_more_data_and_degenerates_cleanly():
    rng = np.random.default_rng(2)
    small = bootstrap_ci(rng.normal(size=10))
    large = bootstrap_ci(rng.normal(size=1000))
    assert (large[1] - large[0]) < 0.4 * (small[1] - small[0])
    assert bootstrap_ci([2.0, 2.0, 2.0]) == (2.0, 2.0)
    assert all(math.isnan(v) for v in bootstrap_ci([1.0]))
    assert bootstrap_ci([1.0, 5.0, 2.0, 8.0], seed=3) == bootstrap_ci([1.0, 5.0, 2.0, 8.0],
                                                                      seed=3)


def test_describe_each_summarises_every_key_over_the_rows_that_have_it():
    rows = [{"a": 1.0, "b": 2.0}, {"a": 3.0}, {"a": math.nan, "b": 4.0}]
    out = describe_each(rows)
    assert out["a"]["n"] == 2 and out["a"]["mean"] == 2.0 and out["a"]["median"] == 2.0
    assert out["b"]["n"] == 2 and out["b"]["iqm_ci_low"] <= 3.0 <= out["b"]["iqm_ci_high"]
    assert describe([]) == {"n": 0}
