"""Regression gate on estimator accuracy: a baseline file and ``twsbr-bench check`` (§8).

The baseline (TOML) names the gate suite, a tolerance per metric and, per (case, estimator,
mode), the expected value of each accuracy metric (mean over the suite's seeds) and the
status::

    suite = "gate"
    [tolerance.track_x_rms]
    abs = 0.0001     # a change counts beyond max(abs, rel * |baseline|)
    rel = 0.01
    [[run]]
    case = "nominal"
    estimator = "ahgo"
    mode = "closed"
    status = "ok"
    track_x_rms = 0.064
    ...

All gated metrics are errors, so lower is better: worse beyond tolerance fails, better beyond
tolerance passes with a notice that the baseline can be tightened. Timing is reported but
never gated (shared machines are noisy).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.plan import SUITES_DIR, SuiteError, load_suite
from benchmarks.tomlfile import read_toml
from plant.errors import BaselineError

BASELINE = Path(__file__).with_name("baseline.toml")
#: Gated accuracy metrics (lower is better) and their default tolerances (abs, rel).
DEFAULT_TOLERANCE: dict[str, tuple[float, float]] = {
    # The gate's runs are deterministic (fixed seeds): the tolerances only absorb round-off
    # between machines, 1 % relative with absolute floors far below the metrics' sizes.
    "track_x_rms": (1e-4, 0.01),       # m
    "psi_max": (1e-4, 0.01),           # rad
    "mass_final_err_pct": (0.01, 0.01),  # % of M
    "mass_rms_err": (1e-4, 0.01),      # kg
    "mass_std_after10": (1e-4, 0.01),  # kg
    "mass_settle_s": (0.01, 0.01),     # s
    "vel_x_rms": (1e-5, 0.01),         # m/s
    "vel_psi_rms": (1e-5, 0.01),       # rad/s
    "vel_delta_rms": (1e-5, 0.01),     # rad/s
}
REPORTED_ONLY = ("update_us_mean",)
_STATUS_RANK = {"ok": 0, "diverged": 1, "error": 2}
_RUN_KEYS = {"case", "estimator", "mode", "status", *DEFAULT_TOLERANCE}


@dataclass(frozen=True)
class Baseline:
    """A parsed baseline: suite reference, tolerances and expected values."""

    path: Path
    suite: str
    tolerance: dict[str, tuple[float, float]]
    runs: dict[tuple[str, str, str], dict[str, Any]]


def _suite_path(suite: str, base: Path) -> Path:
    candidate = Path(suite)
    if not candidate.is_absolute():
        for root in (base.parent, SUITES_DIR, Path.cwd()):
            for p in (root / candidate, root / f"{suite}.toml"):
                if p.exists():
                    return p
    return candidate


def load_baseline(path: str | Path) -> Baseline:
    """Load and validate a baseline file."""
    path = Path(path)
    data, _ = read_toml(path, BaselineError, "baseline")
    for key in data:
        if key not in ("suite", "tolerance", "run"):
            raise BaselineError(f"{path}: unknown key {key!r} (value {data[key]!r}); "
                                "valid keys: ['run', 'suite', 'tolerance']")
    suite = data.get("suite")
    if not isinstance(suite, str):
        raise BaselineError(f"{path}: key 'suite' must be a suite name or file, got {suite!r}")
    tolerance = dict(DEFAULT_TOLERANCE)
    for metric, tol in data.get("tolerance", {}).items():
        if metric not in DEFAULT_TOLERANCE:
            raise BaselineError(f"{path}: unknown key 'tolerance.{metric}'; gated metrics: "
                                f"{sorted(DEFAULT_TOLERANCE)}")
        if not isinstance(tol, dict) or set(tol) - {"abs", "rel"}:
            raise BaselineError(f"{path}: key 'tolerance.{metric}' must be a table with abs "
                                f"and rel, got {tol!r}")
        pair = (tol.get("abs", tolerance[metric][0]), tol.get("rel", tolerance[metric][1]))
        for name, v in zip(("abs", "rel"), pair, strict=True):
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not v >= 0:
                raise BaselineError(f"{path}: key 'tolerance.{metric}.{name}' must be a "
                                    f"number >= 0, got {v!r}")
        tolerance[metric] = (float(pair[0]), float(pair[1]))
    runs = {}
    for i, run in enumerate(data.get("run", [])):
        where = f"run[{i}]"
        for key, value in run.items():
            if key not in _RUN_KEYS:
                raise BaselineError(f"{path}: unknown key '{where}.{key}' (value {value!r}); "
                                    f"valid keys: {sorted(_RUN_KEYS)}")
            if key in DEFAULT_TOLERANCE and (not isinstance(value, (int, float))
                                             or isinstance(value, bool)):
                raise BaselineError(f"{path}: key '{where}.{key}' must be a number, "
                                    f"got {value!r}")
        for key in ("case", "estimator", "mode", "status"):
            if not isinstance(run.get(key), str):
                raise BaselineError(f"{path}: key '{where}.{key}' must be a string, "
                                    f"got {run.get(key)!r}")
        if run["status"] not in _STATUS_RANK:
            raise BaselineError(f"{path}: key '{where}.status' must be one of "
                                f"{list(_STATUS_RANK)}, got {run['status']!r}")
        runs[(run["case"], run["estimator"], run["mode"])] = run
    return Baseline(path, suite, tolerance, runs)


def summarise(df: pd.DataFrame) -> dict[tuple[str, str, str], dict[str, Any]]:
    """Mean over seeds of the gated metrics; the worst status over seeds."""
    out = {}
    for key, g in df.groupby(["case", "estimator", "mode"], sort=False):
        worst = max(g["status"], key=lambda s: _STATUS_RANK.get(s, 3))
        entry: dict[str, Any] = {"status": str(worst)}
        for metric in (*DEFAULT_TOLERANCE, *REPORTED_ONLY):
            entry[metric] = float(g[metric].astype(float).mean())
        out[tuple(str(k) for k in key)] = entry
    return out


def verdict(metric: str, base: float, now: float, tol: tuple[float, float]) -> str:
    """``ok``, ``worse`` or ``better`` for a lower-is-better metric (inf: never settled)."""
    if math.isnan(now):
        return "ok" if math.isnan(base) else "worse"
    if math.isnan(base):
        return "better"
    if math.isinf(base) or math.isinf(now):
        if base == now:
            return "ok"
        return "worse" if now > base else "better"
    band = max(tol[0], tol[1] * abs(base))
    if now > base + band:
        return "worse"
    if now < base - band:
        return "better"
    return "ok"


def compare(baseline: Baseline, current: dict[tuple[str, str, str], dict[str, Any]]
            ) -> tuple[pd.DataFrame, list[str]]:
    """Compare every baseline entry with the current results.

    Returns the table (case, estimator, mode, metric, baseline, now, delta, verdict) and the
    list of notices (new runs, tightenable metrics). Missing runs are rows with verdict
    ``missing``.
    """
    rows, notices = [], []
    for key, base in baseline.runs.items():
        case, est, mode = key
        now = current.get(key)
        if now is None:
            rows.append({"case": case, "estimator": est, "mode": mode, "metric": "(run)",
                         "baseline": "present", "now": "absent", "delta": "",
                         "verdict": "missing"})
            continue
        b_rank, n_rank = _STATUS_RANK[base["status"]], _STATUS_RANK.get(now["status"], 3)
        status_verdict = "ok" if b_rank == n_rank else ("worse" if n_rank > b_rank else "better")
        rows.append({"case": case, "estimator": est, "mode": mode, "metric": "status",
                     "baseline": base["status"], "now": now["status"], "delta": "",
                     "verdict": status_verdict})
        for metric, tol in baseline.tolerance.items():
            if metric not in base:
                continue
            b, n = float(base[metric]), float(now[metric])
            v = verdict(metric, b, n, tol)
            delta = n - b if math.isfinite(b) and math.isfinite(n) else float("nan")
            rows.append({"case": case, "estimator": est, "mode": mode, "metric": metric,
                         "baseline": b, "now": n, "delta": delta, "verdict": v})
            if v == "better":
                notices.append(f"{case}/{est}/{mode}: {metric} improved ({b:.4g} -> {n:.4g}); "
                               "the baseline can be tightened with --update")
        for metric in REPORTED_ONLY:
            rows.append({"case": case, "estimator": est, "mode": mode, "metric": metric,
                         "baseline": "", "now": now[metric], "delta": "",
                         "verdict": "reported"})
    for key in current:
        if key not in baseline.runs:
            notices.append(f"{'/'.join(key)}: new run, not in the baseline "
                           "(add it with --update)")
    return pd.DataFrame(rows), notices


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    v = float(v)
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


def write_baseline(path: Path, suite: str, tolerance: dict[str, tuple[float, float]],
                   current: dict[tuple[str, str, str], dict[str, Any]]) -> None:
    """Write a baseline file from the current results."""
    lines = ["# Regression baseline of `twsbr-bench check`: written by `twsbr-bench check "
             "--update`.", "# Lower is better for every gated metric; a change counts beyond",
             "# max(abs, rel * |baseline|). Timing is not gated.", "",
             f"suite = {_toml_value(suite)}", ""]
    for metric, (a, r) in tolerance.items():
        lines += [f"[tolerance.{metric}]", f"abs = {a!r}", f"rel = {r!r}", ""]
    for (case, est, mode), entry in current.items():
        lines += ["[[run]]", f"case = {_toml_value(case)}", f"estimator = {_toml_value(est)}",
                  f"mode = {_toml_value(mode)}", f"status = {_toml_value(entry['status'])}"]
        lines += [f"{m} = {_toml_value(entry[m])}" for m in DEFAULT_TOLERANCE]
        lines.append("")
    tmp = path.with_suffix(".tmp")
    tmp.write_text("\n".join(lines), encoding="utf-8")
    tmp.replace(path)


def format_table(table: pd.DataFrame) -> str:
    """The comparison as aligned text."""
    def fmt(v: Any) -> str:
        return f"{v:.5g}" if isinstance(v, float) else str(v)
    if table.empty:
        return "(nothing compared)"
    return table.map(fmt).to_string(index=False)


def run_check(baseline_path: str | Path = BASELINE, *, update: bool = False,
              out: str | Path | None = None, jobs: int | None = None,
              progress: bool = False) -> int:
    """Run the gate suite and compare; exit code 0 (holds), 1 (regression), 2 (cannot run)."""
    import tempfile

    from benchmarks.batch import run_plan

    baseline_path = Path(baseline_path)
    try:
        baseline = load_baseline(baseline_path)
    except BaselineError as exc:
        if not (update and not baseline_path.exists()):
            print(f"twsbr-bench check: error: {exc}", file=sys.stderr)
            return 2
        baseline = Baseline(baseline_path, "gate", dict(DEFAULT_TOLERANCE), {})
    if update and not baseline_path.parent.is_dir():
        print(f"twsbr-bench check: error: --baseline {baseline_path}: no folder "
              f"{baseline_path.parent} to write it in", file=sys.stderr)
        return 2
    suite_file = _suite_path(baseline.suite, baseline_path)
    try:
        plan = load_suite(suite_file)
    except (SuiteError, ValueError) as exc:
        print(f"twsbr-bench check: error: {baseline_path}: key 'suite': {exc}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="twsbr-gate-") as tmp:
        # never resume: the gate judges the code as it is now
        df = run_plan(plan, out or tmp, jobs=jobs, progress=progress, series_every=0,
                      fresh=True)
    current = summarise(df)
    if update:
        write_baseline(baseline_path, baseline.suite, baseline.tolerance, current)
        print(f"baseline {baseline_path} rewritten from the current results "
              f"({len(current)} runs of suite {suite_file}).")
        return 0
    table, notices = compare(baseline, current)
    print(format_table(table))
    for note in notices:
        print(f"notice: {note}")
    failed = table[table["verdict"].isin(["worse", "missing"])]
    if failed.empty:
        print(f"\ngate holds: {len(table)} comparisons against {baseline_path}")
        return 0
    print(f"\nREGRESSION: {len(failed)} comparison(s) failed:")
    for r in failed.itertuples():
        print(f"  {r.case}/{r.estimator}/{r.mode}: {r.metric} {r.verdict} "
              f"(baseline {fmt_value(r.baseline)}, now {fmt_value(r.now)})")
    return 1


def fmt_value(v: Any) -> str:
    """Short text of a table cell."""
    return f"{v:.5g}" if isinstance(v, float) else str(v)
