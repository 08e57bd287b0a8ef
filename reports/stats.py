r"""Statistics over seeds: paired comparisons, confidence intervals, rankings (docs/model.md §8.2).

Every estimator of a (case, seed) sees the same noise stream (§6), so the metrics of two
estimators on the same seeds are *paired*: their per-seed differences
``d_s = m_a(s) - m_b(s)`` remove the part of the spread that the noise draw causes in both.
For each pair this module gives the median paired difference with a bootstrap confidence
interval (:func:`scipy.stats.bootstrap`) and the Wilcoxon signed-rank p-value
(:func:`scipy.stats.wilcoxon`) of "the median difference is 0"; for each estimator alone the
mean with its Student-t confidence interval,

.. math::

    \bar m \pm t_{1 - \alpha/2,\, n-1} \frac{s}{\sqrt n},

and a ranking in which estimators whose intervals overlap share a rank.

All resampling is seeded: the same table gives the same intervals.

References
----------
.. [1] B. Efron, R. J. Tibshirani, *An Introduction to the Bootstrap*, Chapman & Hall, 1993.
.. [2] F. Wilcoxon, "Individual comparisons by ranking methods", Biometrics Bulletin 1(6),
   80–83, 1945.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.stats

#: Confidence level of every interval.
CONFIDENCE = 0.95
#: Bootstrap resamples and the seed of their generator.
N_RESAMPLES = 9999
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class Interval:
    """A point estimate with its confidence interval over ``n`` seeds."""

    value: float
    low: float
    high: float
    n: int

    def overlaps(self, other: Interval) -> bool:
        """Whether the two intervals share a point."""
        return self.low <= other.high and other.low <= self.high


@dataclass(frozen=True)
class PairedComparison:
    """``a - b`` over the seeds both finished: median, its bootstrap CI, Wilcoxon p-value."""

    a: str
    b: str
    median: Interval
    p_value: float


def mean_ci(values: Sequence[float], confidence: float = CONFIDENCE) -> Interval:
    """Mean and Student-t confidence interval of the finite ``values``.

    One value: the interval is the value itself, width 0, with ``n = 1`` (no spread known);
    none: NaN.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    mean = float(v.mean())
    if v.size == 1:
        return Interval(mean, mean, mean, 1)
    half = float(scipy.stats.t.ppf(0.5 + confidence / 2, v.size - 1) * v.std(ddof=1)
                 / math.sqrt(v.size))
    return Interval(mean, mean - half, mean + half, int(v.size))


def paired_differences(df: pd.DataFrame, case: str, mode: str, metric: str, a: str,
                       b: str) -> np.ndarray:
    """``metric(a) - metric(b)`` per seed of (case, mode) where both runs are ok, seed order."""
    sel = df[(df["case"].astype(str) == case) & (df["mode"].astype(str) == mode)
             & (df["status"].astype(str) == "ok")]
    pivot = sel.pivot_table(index="seed", columns="estimator", values=metric, aggfunc="first")
    if a not in pivot or b not in pivot:
        return np.zeros(0)
    d = (pivot[a] - pivot[b]).to_numpy(dtype=float)
    return d[np.isfinite(d)]


def compare(diff: np.ndarray, a: str, b: str, confidence: float = CONFIDENCE,
            seed: int = BOOTSTRAP_SEED) -> PairedComparison:
    """Median of the paired differences, its bootstrap CI and the Wilcoxon p-value.

    Fewer than two differences: the interval is NaN (nothing to resample). All differences
    equal: the interval is that single value (the bootstrap has no spread to resample); all
    zero: ``p = 1`` (identical runs).
    """
    d = np.asarray(diff, dtype=float)
    if d.size < 2:
        m = float(d[0]) if d.size else math.nan
        return PairedComparison(a, b, Interval(m, math.nan, math.nan, int(d.size)), math.nan)
    median = float(np.median(d))
    if np.all(d == d[0]):
        interval = Interval(median, median, median, int(d.size))
    else:
        res = scipy.stats.bootstrap((d,), np.median, confidence_level=confidence,
                                    n_resamples=N_RESAMPLES, method="percentile",
                                    rng=np.random.default_rng(seed))
        interval = Interval(median, float(res.confidence_interval.low),
                            float(res.confidence_interval.high), int(d.size))
    if np.all(d == 0):
        p = 1.0
    else:
        p = float(scipy.stats.wilcoxon(d, zero_method="wilcox").pvalue)
    return PairedComparison(a, b, interval, p)


def rank(intervals: dict[str, Interval], direction: str = "lower") -> list[tuple[int, str]]:
    """Ranks of estimators by a metric; overlapping intervals share a rank.

    Sorted by the point value, an estimator whose interval overlaps that of the first
    estimator of the current rank shares its rank; otherwise it starts the next one.

    Parameters
    ----------
    intervals : dict
        Estimator label -> :class:`Interval` of a metric.
    direction : {"lower", "higher"}
        Which way is better.

    Returns
    -------
    list of (rank, label)
        Best first; labels with a NaN value come last, unranked (rank 0).
    """
    sign = 1.0 if direction == "lower" else -1.0
    known = sorted((k for k, v in intervals.items() if math.isfinite(v.value)),
                   key=lambda k: (sign * intervals[k].value, k))
    out: list[tuple[int, str]] = []
    current, leader = 0, None
    for label in known:
        if leader is None or not intervals[label].overlaps(intervals[leader]):
            current += 1
            leader = label
        out.append((current, label))
    out += [(0, k) for k in sorted(intervals) if k not in known]
    return out
