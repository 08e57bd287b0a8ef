"""Statistics of a sweep table over seeds: median, interquartile range, ok count (§11).

A sweep's table (:func:`benchmarks.store.read_runs`) has one row per run; these helpers
group it by axis values and summarise each metric over the runs of a group whose status is
``ok`` (a diverged run's metrics cover only part of its horizon). Infinite values (a mass
estimate that never settled, §8) are kept: the quantiles then take sample values instead of
interpolating, so a median may be ``inf``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

#: Above this many distinct values an axis is binned (a space-filling design).
MAX_LEVELS = 12
#: Number of bins of a binned axis.
BINS = 8


@dataclass(frozen=True)
class Spread:
    """Median and quartiles of a metric over a group, and its run counts."""

    median: float
    q25: float
    q75: float
    ok: int
    runs: int


def spread(values: Sequence[float] | np.ndarray, ok: Sequence[bool] | np.ndarray) -> Spread:
    """:class:`Spread` of ``values`` over the entries where ``ok`` (NaN values left out)."""
    v = np.asarray(values, dtype=float)
    mask = np.asarray(ok, dtype=bool)
    runs, n_ok = int(v.size), int(mask.sum())
    v = v[mask & ~np.isnan(v)]
    if not v.size:
        return Spread(np.nan, np.nan, np.nan, n_ok, runs)
    method = "nearest" if np.isinf(v).any() else "linear"
    q25, med, q75 = np.quantile(v, [0.25, 0.5, 0.75], method=method)
    return Spread(float(med), float(q25), float(q75), n_ok, runs)


def levels_of(series: pd.Series) -> list[Any]:
    """The distinct non-null values of a column: sorted numbers, or strings in order."""
    vals = series.dropna().unique().tolist()
    try:
        return sorted(vals)
    except TypeError:
        return vals


def is_binned(series: pd.Series) -> bool:
    """Whether an axis has too many distinct values to take each as a level."""
    return len(series.dropna().unique()) > MAX_LEVELS


def bin_edges(values: pd.Series, log: bool, bins: int = BINS) -> np.ndarray:
    """Edges of ``bins`` equal-count bins of a numeric axis (on a log scale when ``log``)."""
    v = values.dropna().to_numpy(dtype=float)
    x = np.log(v) if log else v
    edges = np.quantile(x, np.linspace(0.0, 1.0, bins + 1))
    edges = np.unique(edges)
    return np.exp(edges) if log else edges


def level_key(series: pd.Series, log: bool) -> tuple[pd.Series, list[Any]]:
    """Each row's level of an axis, and the levels in order.

    A grid axis is its own levels; a binned axis (:func:`is_binned`) maps each value to the
    median of its bin.
    """
    if not is_binned(series) or series.dtype == object:
        return series, levels_of(series)
    edges = bin_edges(series, log)
    idx = np.clip(np.searchsorted(edges, series.to_numpy(dtype=float), side="right") - 1, 0,
                  len(edges) - 2)
    centers = {}
    for i in range(len(edges) - 1):
        inside = series[(idx == i) & series.notna().to_numpy()]
        if len(inside):
            centers[i] = float(np.median(inside))
    key = pd.Series([centers.get(int(i)) if pd.notna(v) else None
                     for i, v in zip(idx, series, strict=True)], index=series.index,
                    dtype=float)
    return key, sorted(centers.values())


def group_spreads(df: pd.DataFrame, by: Sequence[str], metric: str) -> dict[tuple, Spread]:
    """``group values -> Spread`` of ``metric`` for the groups of ``df`` by the columns ``by``."""
    out: dict[tuple, Spread] = {}
    if df.empty:
        return out
    ok = df["status"].eq("ok").to_numpy()
    for key, idx in df.groupby(list(by), dropna=False, sort=False).indices.items():
        key = key if isinstance(key, tuple) else (key,)
        out[tuple(None if _isnull(k) else k for k in key)] = spread(
            df[metric].to_numpy(dtype=float)[idx], ok[idx])
    return out


def _isnull(v: Any) -> bool:
    try:
        return bool(pd.isna(v))
    except (TypeError, ValueError):
        return False


def varying(df: pd.DataFrame, axes: Sequence[str]) -> list[str]:
    """The axes of ``axes`` with at least two distinct values in ``df``."""
    return [a for a in axes if a in df and df[a].dropna().nunique() >= 2]


def log_axis(info: Mapping[str, Any], values: Sequence[Any]) -> bool:
    """Whether to draw an axis on a log scale: declared so, or positive over >= 2 decades."""
    if info.get("log"):
        return True
    nums = [float(v) for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    return bool(nums) and len(nums) == len(values) and min(nums) > 0 and (
        max(nums) / min(nums) >= 100)


__all__ = ["BINS", "MAX_LEVELS", "Spread", "bin_edges", "group_spreads", "is_binned",
           "level_key", "levels_of", "log_axis", "spread", "varying"]
