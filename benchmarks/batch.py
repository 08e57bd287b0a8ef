"""Run a :class:`~benchmarks.plan.Plan`: parallel, resumable, every finished run saved at once.

``DIR/results.csv`` gets one row per (case, estimator, mode, seed), appended as soon as its
run finishes, so a killed batch loses only the runs in flight; running again with the same
``DIR`` skips the rows already there. At the end the file is rewritten in plan order, so the
same plan gives the same file whatever ``jobs`` was. ``DIR/series/`` holds each run's time
series (decimated) for the report; ``DIR/manifest.json`` what was run, with which versions.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import subprocess
import sys
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.cases import get_case
from benchmarks.metrics import METRICS, compute_metrics
from benchmarks.plan import Job, Plan
from benchmarks.runner import RunResult, simulate

KEY = ["case", "estimator", "mode", "seed"]
COLUMNS = [*KEY, "status", "message", "t_end", *METRICS, "options"]
#: Metrics that measure time on this machine: the only columns that differ between two runs.
TIMING_COLUMNS = ("update_us_mean", "update_us_p95")
PACKAGES = ("twsbr-bench", "numpy", "scipy", "pandas", "filterpy", "numba", "matplotlib")


def series_path(out: Path, case: str, estimator: str, mode: str, seed: int) -> Path:
    """Where the time series of one run is saved."""
    return out / "series" / f"{case}__{estimator}__{mode}__{seed}.npz"


def save_series(path: Path, run: RunResult, every: int) -> None:
    """Save every ``every``-th sample of the run's series (float32, compressed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.asarray(v[::every], dtype=np.float32) for k, v in run.series.items()}
    arrays["t"] = np.asarray(run.series["t"][::every], dtype=np.float64)
    np.savez_compressed(path, **arrays)


def _rows(job: Job, results: list[RunResult]) -> list[dict[str, Any]]:
    rows = []
    for spec, res in zip(job.specs, results, strict=True):
        row: dict[str, Any] = {"case": job.case, "estimator": spec.label, "mode": job.mode,
                               "seed": job.seed, "status": res.status, "message": res.message,
                               "t_end": res.t_end}
        row.update(compute_metrics(res))
        row["options"] = json.dumps({"name": spec.name, **dict(spec.options)}, sort_keys=True)
        rows.append(row)
    return rows


def run_job(job: Job, root_seed: int, gains: str, out: str | None,
            series_every: int = 10,
            controller_options: dict[str, float] | None = None) -> list[dict[str, Any]]:
    """Run one job and return its rows; any failure becomes status ``error`` rows."""
    try:
        case = get_case(job.case_ref)
        results = simulate(case, list(job.specs), seed=job.seed, mode=job.mode, gains=gains,
                           root_seed=root_seed, controller_options=controller_options)
    except Exception as exc:  # noqa: BLE001 - recorded in the rows, never aborts the batch
        msg = f"{type(exc).__name__}: {exc} | {traceback.format_exc(limit=1).splitlines()[-1]}"
        return [{"case": job.case, "estimator": s.label, "mode": job.mode, "seed": job.seed,
                 "status": "error", "message": msg, "t_end": float("nan"),
                 **{m: float("nan") for m in METRICS},
                 "options": json.dumps({"name": s.name, **dict(s.options)}, sort_keys=True)}
                for s in job.specs]
    if out is not None and series_every > 0:
        for res in results:
            save_series(series_path(Path(out), job.case, res.estimator, job.mode, job.seed),
                        res, series_every)
    return _rows(job, results)


def read_results(path: Path) -> pd.DataFrame:
    """Read a ``results.csv``; an empty frame with the columns if there is none."""
    if not path.exists() or path.stat().st_size == 0:
        return pd.DataFrame(columns=COLUMNS)
    return pd.read_csv(path, keep_default_na=False, na_values=["nan", "NaN", ""])


def _done_keys(path: Path) -> set[tuple[str, str, str, int]]:
    df = read_results(path)
    return {(str(r.case), str(r.estimator), str(r.mode), int(r.seed))
            for r in df[KEY].itertuples(index=False)}


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).resolve().parent, timeout=5, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0]}
    for pkg in PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def _write_manifest(out: Path, plan: Plan, started: str, ended: str | None, jobs: int) -> None:
    path = out / "manifest.json"
    previous = json.loads(path.read_text()) if path.exists() else {}
    manifest = {
        "suite_file": plan.suite_file or None,
        "suite_sha256": plan.suite_sha256 or None,
        "root_seed": plan.root_seed,
        "controller_gains": plan.gains,
        "controller_options": plan.controller_options,
        "estimators": {k: {"name": s.name, "options": dict(s.options)}
                       for k, s in plan.estimator_specs.items()},
        "cases": {c: get_case(c).to_dict() for c in dict.fromkeys(j.case_ref for j in plan.jobs)},
        "rows_planned": plan.n_rows,
        "versions": _versions(),
        "git_commit": _git_commit(),
        "started": previous.get("started", started),
        "sessions": [*previous.get("sessions", []), {"started": started, "ended": ended,
                                                       "jobs": jobs}],
        "ended": ended,
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "machine": platform.machine(), "cpu_count": os.cpu_count()},
    }
    if previous.get("sessions") and previous["sessions"][-1].get("started") == started:
        manifest["sessions"] = [*previous["sessions"][:-1], manifest["sessions"][-1]]
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(manifest, indent=2, default=str))
    os.replace(tmp, path)


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def run_plan(plan: Plan, out: str | Path, *, jobs: int | None = None, progress: bool = True,
             series_every: int = 10) -> pd.DataFrame:
    """Run every job of ``plan`` not yet in ``out/results.csv`` and return all rows."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "results.csv"
    jobs = jobs or os.cpu_count() or 1
    if jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {jobs}")
    done = _done_keys(csv_path)
    todo = [j for j in plan.jobs if not all(k in done for k in j.keys())]
    started = _now()
    _write_manifest(out, plan, started, None, jobs)
    new_file = not csv_path.exists() or csv_path.stat().st_size == 0
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=sum(len(j.specs) for j in todo), unit="run", file=sys.stderr,
                   desc="twsbr-bench", dynamic_ncols=True)
    with csv_path.open("a", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new_file:
            writer.writeheader()

        def emit(rows: list[dict[str, Any]]) -> None:
            for row in rows:
                if (row["case"], row["estimator"], row["mode"], row["seed"]) not in done:
                    writer.writerow({k: "" if isinstance(v, float) and math.isnan(v) else v
                                     for k, v in row.items()})
            fh.flush()
            if bar is not None:
                bar.update(len(rows))

        if jobs == 1 or len(todo) <= 1:
            for job in todo:
                emit(run_job(job, plan.root_seed, plan.gains, str(out), series_every,
                             plan.controller_options))
        else:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                futures = [pool.submit(run_job, job, plan.root_seed, plan.gains, str(out),
                                       series_every, plan.controller_options) for job in todo]
                for fut in as_completed(futures):
                    emit(fut.result())
    if bar is not None:
        bar.close()
    df = _sorted(read_results(csv_path), plan)
    tmp = csv_path.with_suffix(".tmp")
    df.to_csv(tmp, index=False, columns=COLUMNS, float_format="%.17g")
    os.replace(tmp, csv_path)
    _write_manifest(out, plan, started, _now(), jobs)
    return df


def _sorted(df: pd.DataFrame, plan: Plan) -> pd.DataFrame:
    order = {k: i for i, k in enumerate(k for j in plan.jobs for k in j.keys())}
    rank = [order.get((str(r.case), str(r.estimator), str(r.mode), int(r.seed)), len(order))
            for r in df[KEY].itertuples(index=False)]
    df = df.assign(_rank=rank).sort_values(["_rank", *KEY], kind="stable")
    return df.drop(columns="_rank").reset_index(drop=True)
