"""Markdown tables of a ``results.csv`` (docs/model.md §8): a small renderer and the tables.

Aggregates over seeds use the runs whose status is ``ok`` only: the metrics of a diverged run
cover the part before divergence and are not comparable; such runs are counted in the
``ok/total`` column and listed by :func:`failed_runs_table`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence

import numpy as np
import pandas as pd

from benchmarks.metrics import METRIC_BY_NAME, METRIC_LIST, Metric
from benchmarks.series import RunSeries
from reports.stats import Interval, compare, mean_ci, paired_differences, rank

#: Headline metrics of the summary table (§8), in column order.
SUMMARY: tuple[str, ...] = ("track_x_rms", "psi_max", "mass_end_err_pct", "mass_final_err_pct",
                            "mass_settle_s", "update_us_mean")
MODE_TITLES: dict[str, str] = {"closed": "closed loop", "shadow": "shadow"}


def heading(metric: Metric | str) -> str:
    """Column heading of a metric: its title and unit (``x RMS (m)``) from its record.

    The unit is not repeated when the title already says it (``mass err end (%)``,
    ``µs/update``) and left out for pure numbers (unit ``-``). A name without a record
    (a column of a newer or older suite) is its own heading.
    """
    m = METRIC_BY_NAME.get(metric) if isinstance(metric, str) else metric
    if m is None:
        return str(metric)
    says_unit = m.title.endswith(f"({m.unit})") or m.title.startswith(f"{m.unit}/")
    return m.title if says_unit or m.unit == "-" else f"{m.title} ({m.unit})"


def shown_metrics(df: pd.DataFrame) -> list[Metric]:
    """The metric records of the columns of ``df``, in the records' order."""
    return [m for m in METRIC_LIST if m.name in df.columns]


def legend(metrics: Iterable[Metric]) -> list[str]:
    """One markdown list line per metric: title, column, unit, window and what it measures."""
    return [f"- **{m.title}** (`{m.name}`, {m.unit}, {m.window}): {m.doc}" for m in metrics]


def escape(cell: object) -> str:
    """Text of a table cell: pipes escaped, line breaks removed."""
    return str(cell).replace("|", "\\|").replace("\r", " ").replace("\n", " ")


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[object]],
                   align: Sequence[str] | None = None) -> str:
    """Render a GitHub-flavoured markdown table.

    Parameters
    ----------
    header : sequence of str
        Column titles.
    rows : iterable of sequences
        Cells, converted with ``str`` and escaped; each row must have ``len(header)`` cells.
    align : sequence of {"l", "r", "c"}, optional
        Alignment per column (default: first column left, the others right).

    Returns
    -------
    str
        The table, one line per row, without a trailing newline.
    """
    n = len(header)
    align = list(align) if align is not None else ["l", *["r"] * (n - 1)]
    if len(align) != n:
        raise ValueError(f"align has {len(align)} entries for {n} columns")
    marks = {"l": ":---", "r": "---:", "c": ":---:"}
    lines = ["| " + " | ".join(escape(h) for h in header) + " |",
             "| " + " | ".join(marks[a] for a in align) + " |"]
    for row in rows:
        cells = list(row)
        if len(cells) != n:
            raise ValueError(f"row {cells!r} has {len(cells)} cells, expected {n}")
        lines.append("| " + " | ".join(escape(c) for c in cells) + " |")
    return "\n".join(lines)


def fmt(value: object, digits: int = 4) -> str:
    """A number with ``digits`` significant digits; ``—`` for NaN or None, ``∞`` for inf."""
    if value is None:
        return "—"
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return str(int(value))
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(v):
        return "—"
    if math.isinf(v):
        return "∞" if v > 0 else "-∞"
    return f"{v:.{digits}g}"


def mean_std(values: Iterable[float], digits: int = 4) -> str:
    """``mean ± h`` over seeds, ``h`` the half-width of the 95 % Student-t interval (§8.2).

    NaN values are left out. Infinite values (a mass estimate that never settled, §8) are
    counted apart: ``"1.2 ± 0.3 (+2 ∞)"``, or ``"∞"`` when every value is infinite. One
    finite value: the value alone (no interval from one seed).
    """
    v = np.asarray([float(x) for x in values], dtype=float)
    v = v[~np.isnan(v)]
    if v.size == 0:
        return "—"
    n_inf = int(np.isinf(v).sum())
    finite = v[np.isfinite(v)]
    if finite.size == 0:
        return "∞"
    ci = mean_ci(finite)
    text = fmt(ci.value, digits)
    if finite.size > 1:
        half = ci.high - ci.value
        # round-off differences between identical runs are not a spread
        text += f" ± {fmt(0.0 if half <= 1e-12 * abs(ci.value) else half, 2)}"
    if n_inf:
        text += f" (+{n_inf} ∞)"
    return text


#: The metrics of the statistics section (§8.2): mass accuracy and noise, tracking.
STAT_METRICS = ("mass_end_err_pct", "mass_std_after10", "track_x_rms")


def _interval_text(iv: Interval) -> str:
    if not math.isfinite(iv.low):
        return fmt(iv.value)
    return f"{fmt(iv.value)} [{fmt(iv.low, 3)}, {fmt(iv.high, 3)}]"


def ranking_table(df: pd.DataFrame, case: str, mode: str,
                  metrics: Sequence[str] = STAT_METRICS) -> str | None:
    """Per metric, the estimators ranked by their mean over the ok seeds (§8.2).

    Cells are ``rank: mean [95 % CI]``; estimators whose intervals overlap share a rank.
    ``None`` when (case, mode) has fewer than two seeds.
    """
    sub = df[(df["case"].astype(str) == case) & (df["mode"].astype(str) == mode)]
    if sub.empty or sub["seed"].nunique() < 2:
        return None
    ok = sub[sub["status"].astype(str) == "ok"]
    ests = ordered(sub["estimator"])
    rows = []
    for m in metrics:
        if m not in ok:
            continue
        intervals = {e: mean_ci(ok.loc[ok["estimator"].astype(str) == e, m]) for e in ests}
        ranks = dict((lab, r) for r, lab in rank(intervals, METRIC_BY_NAME[m].direction))
        rows.append([heading(m), *(f"{ranks[e] or '—'}: {_interval_text(intervals[e])}"
                                   for e in ests)])
    return markdown_table(["metric", *ests], rows, ["l", *["r"] * len(ests)])


def paired_table(df: pd.DataFrame, case: str, mode: str,
                 metrics: Sequence[str] = STAT_METRICS) -> str | None:
    """Every pair of estimators: median paired difference, bootstrap CI, Wilcoxon p (§8.2).

    ``None`` when (case, mode) has fewer than two seeds.
    """
    sub = df[(df["case"].astype(str) == case) & (df["mode"].astype(str) == mode)]
    if sub.empty or sub["seed"].nunique() < 2:
        return None
    ests = ordered(sub["estimator"])
    rows = []
    for m in metrics:
        if m not in sub:
            continue
        for i, a in enumerate(ests):
            for b in ests[i + 1:]:
                res = compare(paired_differences(sub, case, mode, m, a, b), a, b)
                if res.median.n == 0:
                    continue
                rows.append([heading(m), f"{a} - {b}", res.median.n,
                             _interval_text(res.median), fmt(res.p_value, 2)])
    if not rows:
        return None
    return markdown_table(["metric", "pair (a - b)", "seeds", "median difference [95 % CI]",
                           "Wilcoxon p"], rows, ["l", "l", "r", "r", "r"])


def ordered(values: Iterable[object]) -> list[str]:
    """Distinct values as strings, in order of first appearance (the plan's order)."""
    return list(dict.fromkeys(str(v) for v in values))


def status_counts(group: pd.DataFrame) -> str:
    """``ok/total``, followed by the counts of the other statuses, e.g. ``"0/1 (1 diverged)"``."""
    counts = group["status"].astype(str).value_counts()
    text = f"{int(counts.get('ok', 0))}/{len(group)}"
    others = [f"{int(c)} {s}" for s, c in counts.items() if s != "ok"]
    return text + (f" ({', '.join(others)})" if others else "")


def summary_table(df: pd.DataFrame, mode: str) -> str | None:
    """Case x estimator table of the headline metrics of one ``mode`` (mean over ok seeds).

    Returns ``None`` when ``df`` has no row of that mode.
    """
    sub = df[df["mode"].astype(str) == mode]
    if sub.empty:
        return None
    rows = []
    for case in ordered(sub["case"]):
        in_case = sub[sub["case"].astype(str) == case]
        for est in ordered(in_case["estimator"]):
            group = in_case[in_case["estimator"].astype(str) == est]
            ok = group[group["status"].astype(str) == "ok"]
            rows.append([case, est, status_counts(group),
                         *(mean_std(ok[col]) if col in ok else "—" for col in SUMMARY)])
    header = ["case", "estimator", "ok/total", *(heading(col) for col in SUMMARY)]
    return markdown_table(header, rows, ["l", "l", *["r"] * (len(header) - 2)])


def case_table(df: pd.DataFrame, case: str, mode: str) -> str | None:
    """Every metric of ``results.csv`` (rows) per estimator (columns) of one case and mode.

    Rows are named by the metric records (title, column, unit); cells are mean ± std over the
    ok seeds. ``None`` when there is no such row.
    """
    sub = df[(df["case"].astype(str) == case) & (df["mode"].astype(str) == mode)]
    if sub.empty:
        return None
    ests = ordered(sub["estimator"])
    groups = {e: sub[sub["estimator"].astype(str) == e] for e in ests}
    oks = {e: g[g["status"].astype(str) == "ok"] for e, g in groups.items()}
    rows: list[list[object]] = [["status (ok/total)", "", "", *(status_counts(groups[e])
                                                              for e in ests)]]
    for m in shown_metrics(df):
        rows.append([m.title, f"`{m.name}`", m.unit, *(mean_std(oks[e][m.name]) for e in ests)])
    return markdown_table(["metric", "column", "unit", *ests], rows,
                          ["l", "l", "l", *["r"] * len(ests)])


def failed_runs_table(df: pd.DataFrame) -> str | None:
    """The runs whose status is not ok, with their time of end and message; ``None`` if none."""
    bad = df[df["status"].astype(str) != "ok"]
    if bad.empty:
        return None
    rows = [[r.case, r.estimator, r.mode, r.seed, r.status, fmt(r.t_end),
             "" if pd.isna(r.message) else r.message] for r in bad.itertuples(index=False)]
    return markdown_table(["case", "estimator", "mode", "seed", "status", "t_end (s)", "message"],
                          rows, ["l", "l", "l", "r", "l", "r", "l"])


#: Dimension of the NEES of the augmented state ``z = [X; M]`` (§5.3).
NEES_DOF = 7


def nees_bounds(n_seeds: int, dof: int = NEES_DOF, level: float = 0.95) -> tuple[float, float]:
    """Two-sided ``level`` bounds of the NEES averaged over ``n_seeds`` runs (§8).

    ``N * mean NEES`` is chi-square with ``N * dof`` degrees of freedom for a consistent filter.
    """
    from scipy.stats import chi2

    a = (1.0 - level) / 2.0
    n = int(n_seeds)
    return float(chi2.ppf(a, n * dof) / n), float(chi2.ppf(1.0 - a, n * dof) / n)


def nees_table(df: pd.DataFrame,
               load_series: Callable[[str, str, str, int], RunSeries | None]) -> str | None:
    """Seed-averaged NEES per (case, estimator, mode) against its chi-square bounds (§8).

    ``load_series(case, estimator, mode, seed)`` returns a run's series or ``None``; only runs
    whose series hold ``nees`` count. Returns ``None`` when no run has one.
    """
    rows = []
    for (case, est, mode), group in df.groupby(["case", "estimator", "mode"], sort=False):
        curves = []
        for seed in sorted(int(s) for s in group["seed"]):
            s = load_series(str(case), str(est), str(mode), seed)
            if s is not None and s.nees is not None:
                curves.append(s.nees)
        if not curves:
            continue
        n = min(len(c) for c in curves)
        avg = np.mean(np.stack([c[:n] for c in curves]), axis=0)
        avg = avg[np.isfinite(avg)]
        lo, hi = nees_bounds(len(curves))
        inside = float(np.mean((avg >= lo) & (avg <= hi))) if avg.size else float("nan")
        rows.append([case, est, mode, len(curves), fmt(np.mean(avg) if avg.size else np.nan),
                     fmt(np.median(avg) if avg.size else np.nan), f"[{fmt(lo)}, {fmt(hi)}]",
                     f"{inside:.0%}" if np.isfinite(inside) else "—"])
    if not rows:
        return None
    return markdown_table(["case", "estimator", "mode", "seeds", "mean NEES", "median NEES",
                           "95 % bounds", "time inside"], rows, ["l", "l", "l", *["r"] * 5])
