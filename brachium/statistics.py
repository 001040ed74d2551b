"""Aggregates over episodes, instances and seeds, with intervals.

A claim about learning rests on several seeds and unseen instances, reported with the
interquartile mean (IQM) and a 95 % bootstrap confidence interval (Agarwal et al. 2021, "Deep
reinforcement learning at the edge of the statistical precipice", NeurIPS): the IQM, the mean of
the middle 50 % of the values, is robust to a few outlying runs yet uses more of the data than
the median. Intervals are percentile bootstraps (:func:`scipy.stats.bootstrap`) with an
explicit seed, so a report is reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
from scipy import stats

#: confidence level of every interval
CONFIDENCE = 0.95
#: bootstrap resamples per interval
RESAMPLES = 2000


def finite(values: Iterable[float]) -> np.ndarray:
    """The finite values of ``values`` as a float array (NaN and infinities dropped)."""
    a = np.asarray(list(values), dtype=float).ravel()
    return a[np.isfinite(a)]


def iqm(values: Iterable[float], axis: int | None = None) -> float | np.ndarray:
    """Interquartile mean: the mean of the values between the 25th and 75th percentiles
    (``scipy.stats.trim_mean`` with 25 % cut at each end); NaN for no finite value."""
    if axis is not None:
        return stats.trim_mean(np.asarray(values, dtype=float), 0.25, axis=axis)
    a = finite(values)
    return float(stats.trim_mean(a, 0.25)) if a.size else math.nan


def bootstrap_ci(values: Iterable[float], statistic: str = "iqm", *,
                 confidence: float = CONFIDENCE, resamples: int = RESAMPLES, seed: int = 0
                 ) -> tuple[float, float]:
    """The percentile-bootstrap confidence interval of ``statistic`` (``iqm``, ``mean`` or
    ``median``) of the finite ``values``: (NaN, NaN) for fewer than 2 values, (v, v) when
    they are all equal."""
    a = finite(values)
    if a.size < 2:
        return math.nan, math.nan
    if np.all(a == a[0]):
        return float(a[0]), float(a[0])
    fn = {"iqm": lambda x, axis: iqm(x, axis=axis), "mean": np.mean, "median": np.median}[
        statistic]
    result = stats.bootstrap((a,), fn, confidence_level=confidence, n_resamples=resamples,
                             method="percentile", vectorized=True,
                             rng=np.random.default_rng(seed))
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def describe(values: Iterable[float], *, seed: int = 0) -> dict[str, float]:
    """``n``, ``mean``, ``std``, ``median``, ``q25``, ``q75``, ``p05``, ``p95``, ``min``,
    ``max``, ``iqm`` and its 95 % bootstrap interval (``iqm_ci_low``, ``iqm_ci_high``) of the
    finite ``values``; only ``n = 0`` for none."""
    a = finite(values)
    if not a.size:
        return {"n": 0}
    low, high = bootstrap_ci(a, seed=seed)
    q05, q25, q50, q75, q95 = np.percentile(a, [5, 25, 50, 75, 95])
    return {"n": int(a.size), "mean": float(a.mean()), "std": float(a.std()),
            "median": float(q50), "q25": float(q25), "q75": float(q75), "p05": float(q05),
            "p95": float(q95), "min": float(a.min()), "max": float(a.max()),
            "iqm": iqm(a), "iqm_ci_low": low, "iqm_ci_high": high}


def describe_each(rows: Sequence[Mapping[str, float]], *, seed: int = 0
                  ) -> dict[str, dict[str, float]]:
    """:func:`describe` of every key that occurs in ``rows`` (one dict of metrics per
    episode, instance or seed), over the rows that have it."""
    keys = sorted({k for row in rows for k in row})
    out = {}
    for key in keys:
        summary = describe([row[key] for row in rows if key in row], seed=seed)
        if summary["n"]:
            out[key] = summary
    return out


__all__ = ["CONFIDENCE", "RESAMPLES", "bootstrap_ci", "describe", "describe_each", "finite",
           "iqm"]
