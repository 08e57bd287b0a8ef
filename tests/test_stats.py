"""Statistics over seeds (reports/stats.py): paired comparisons, intervals, ranks."""

import math

import numpy as np
import pandas as pd
import pytest
import scipy.stats

from reports.stats import Interval, compare, mean_ci, paired_differences, rank


def _table(a, b, status_b=None):
    rows = []
    for s, (va, vb) in enumerate(zip(a, b, strict=True)):
        rows.append({"case": "c", "mode": "shadow", "seed": s, "estimator": "a",
                     "status": "ok", "m": va})
        rows.append({"case": "c", "mode": "shadow", "seed": s, "estimator": "b",
                     "status": (status_b or {}).get(s, "ok"), "m": vb})
    return pd.DataFrame(rows)


def test_pairing_removes_the_shared_noise():
    rng = np.random.default_rng(1)
    shared = rng.normal(0.0, 10.0, 20)          # the noise draw of each seed, seen by both
    a, b = shared + 1.0 + rng.normal(0, 0.01, 20), shared
    d = paired_differences(_table(a, b), "c", "shadow", "m", "a", "b")
    res = compare(d, "a", "b")
    assert res.median.low < 1.0 < res.median.high and res.median.high - res.median.low < 0.05
    assert res.p_value < 1e-4
    # unpaired, the same data cannot tell the two apart
    assert mean_ci(a).overlaps(mean_ci(b))


def test_no_difference_gives_a_large_p_and_an_interval_around_zero():
    rng = np.random.default_rng(2)
    d = rng.normal(0.0, 1.0, 30)
    res = compare(d, "a", "b")
    assert res.median.low < 0.0 < res.median.high and res.p_value > 0.05
    assert compare(d, "a", "b") == res  # seeded: the same intervals every time


def test_runs_that_did_not_finish_are_not_paired():
    d = paired_differences(_table([1, 2, 3], [0, 0, 0], {1: "diverged"}), "c", "shadow", "m",
                           "a", "b")
    np.testing.assert_array_equal(d, [1.0, 3.0])


def test_degenerate_inputs():
    assert compare(np.zeros(5), "a", "b").p_value == 1.0
    one = compare(np.array([2.0]), "a", "b")
    assert one.median.value == 2.0 and math.isnan(one.median.low) and math.isnan(one.p_value)
    assert mean_ci([3.0]) == Interval(3.0, 3.0, 3.0, 1)


def test_mean_ci_is_the_student_t_interval():
    v = np.array([1.0, 2.0, 4.0, 7.0])
    ci = mean_ci(v)
    half = scipy.stats.t.ppf(0.975, 3) * v.std(ddof=1) / 2.0
    assert ci.value == pytest.approx(3.5) and ci.high - ci.value == pytest.approx(half)


def test_overlapping_intervals_share_a_rank():
    iv = {"x": Interval(1.0, 0.9, 1.1, 5), "y": Interval(1.05, 1.0, 1.2, 5),
          "z": Interval(2.0, 1.9, 2.1, 5), "w": Interval(math.nan, math.nan, math.nan, 0)}
    assert rank(iv) == [(1, "x"), (1, "y"), (2, "z"), (0, "w")]
    assert rank(iv, "higher")[:3] == [(1, "z"), (2, "y"), (2, "x")]
