"""Markdown timing table of a pytest-benchmark JSON, with the speed targets of issue 7.

Usage::

    python -m benchmarks.perf.table .benchmarks/speed.json [--strict]

prints one row per benchmark (group, name, median, min, IQR in µs, rounds), the speed-up of
the compiled path over its reference (the pure-Python path; for whole runs the general loop),
and whether each target of :data:`TARGETS_US` (µs), :data:`TARGETS_SPEEDUP` (x over pure
Python) and :data:`TARGETS_OVERHEAD` (loop overhead of a whole filter run) is met.
``--strict`` exits with status 1 when a target is missed.
The benchmarks are those of :mod:`benchmarks.perf.test_speed` and
:mod:`benchmarks.perf.test_runs` (``docs/performance.md``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: Median per-call targets (µs) of the compiled path: (group, target) -> limit.
TARGETS_US: dict[tuple[str, str], float] = {
    ("estimator update", "ahgo"): 5.0,
    ("estimator update", "hgo"): 3.0,
    ("controller", "TrackingController.__call__"): 5.0,
    ("plant", "Simulator.step"): 2.0,
    ("whole run", "ahgo closed 20 s"): 30_000.0,
    ("whole run", "hgo closed 20 s"): 30_000.0,
    ("whole run", "oracle closed 20 s"): 30_000.0,
}
#: Minimum speed-up of the compiled path over its pure-Python reference: (group, target) -> x.
#: For the EKF and UKF the reference is the same filterpy filter with pure-Python callbacks.
TARGETS_SPEEDUP: dict[tuple[str, str], float] = {
    ("estimator update", "ekf"): 5.0,
    ("estimator update", "ukf"): 5.0,
}
#: Largest overhead of a whole run over its updates, ``(run - N median) / (N median)``
#: (``extra_info["overhead"]`` of :func:`benchmarks.perf.test_runs.test_whole_run_filters`).
TARGETS_OVERHEAD: dict[tuple[str, str], float] = {
    ("whole run", "ekf closed 20 s"): 0.20,
    ("whole run", "ukf closed 20 s"): 0.20,
}
#: Impl of the reference of a row's speed-up: the pure-Python path, or the general loop.
REFERENCES = ("pure", "general")
GROUP_ORDER = ("estimator update", "plant", "controller", "kernels", "whole run", "compile")


def _key(bench: dict[str, Any]) -> tuple[str, str, str]:
    info = bench.get("extra_info") or {}
    group = bench.get("group") or ""
    return group, str(info.get("target", bench["name"])), str(info.get("impl", ""))


def _order(row: dict[str, Any]) -> tuple:
    group = row["group"]
    rank = GROUP_ORDER.index(group) if group in GROUP_ORDER else len(GROUP_ORDER)
    return rank, group, row["target"], row["impl"] != "compiled", row["impl"]


def rows(data: dict[str, Any]) -> list[dict[str, Any]]:
    """One dict per benchmark: group, target, impl, median/min/iqr (µs), rounds, verdicts.

    Parameters
    ----------
    data : dict
        The loaded ``--benchmark-json`` file.

    Returns
    -------
    list of dict
        Sorted by group, target, then compiled before pure.
    """
    stats = {}
    for bench in data.get("benchmarks", []):
        group, target, impl = _key(bench)
        st = bench["stats"]
        info = bench.get("extra_info") or {}
        stats[(group, target, impl)] = {
            "group": group, "target": target, "impl": impl,
            "median": st["median"] * 1e6, "min": st["min"] * 1e6, "iqr": st["iqr"] * 1e6,
            "rounds": int(st["rounds"]), "iterations": int(st.get("iterations", 1)),
            "overhead": info.get("overhead"), "overhead_vs_sum": info.get("overhead_vs_sum"),
        }
    out = []
    for (group, target, impl), row in stats.items():
        ref = next((stats[(group, target, r)] for r in REFERENCES
                    if (group, target, r) in stats), None)
        row["speedup"] = (ref["median"] / row["median"]
                          if impl == "compiled" and ref and row["median"] > 0 else None)
        limit = TARGETS_US.get((group, target)) if impl == "compiled" else None
        ratio = TARGETS_SPEEDUP.get((group, target)) if impl == "compiled" else None
        overhead = TARGETS_OVERHEAD.get((group, target))
        row["limit"], row["ratio_target"], row["overhead_target"] = limit, ratio, overhead
        if limit is not None:
            row["met"] = row["median"] <= limit
        elif ratio is not None and row["speedup"] is not None:
            row["met"] = row["speedup"] >= ratio
        elif overhead is not None and row["overhead"] is not None:
            row["met"] = row["overhead"] <= overhead
        else:
            row["met"] = None
        out.append(row)
    return sorted(out, key=_order)


def _fmt(value: float) -> str:
    return f"{value:,.2f}" if value < 100 else f"{value:,.0f}"


def markdown(data: dict[str, Any]) -> str:
    """The timing table in markdown, a machine line and the target verdicts."""
    table = rows(data)
    cpu = (data.get("machine_info") or {}).get("cpu") or {}
    py = (data.get("machine_info") or {}).get("python_version", "?")
    lines = [
        f"Machine: {cpu.get('brand_raw', '?')}, {cpu.get('count', '?')} logical CPUs; "
        f"Python {py}; run {data.get('datetime', '?')}.",
        "",
        "| group | name | path | median µs | min µs | IQR µs | rounds | speed-up "
        "| target |",
        "|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in table:
        speed = f"{r['speedup']:.0f}x" if r["speedup"] else ""
        word = "met" if r["met"] else "**MISSED**"
        if r["limit"] is not None:
            verdict = f"{word} (<= {r['limit']:g} µs)"
        elif r["ratio_target"] is not None and r["met"] is not None:
            verdict = f"{word} (>= {r['ratio_target']:g}x pure)"
        elif r["overhead_target"] is not None and r["met"] is not None:
            verdict = (f"{word}: overhead {100 * r['overhead']:.0f} % of N x median update "
                       f"(<= {100 * r['overhead_target']:g} %), "
                       f"{100 * r['overhead_vs_sum']:.0f} % of their sum")
        else:
            verdict = ""
        lines.append(
            f"| {r['group']} | {r['target']} | {r['impl']} | {_fmt(r['median'])} "
            f"| {_fmt(r['min'])} | {_fmt(r['iqr'])} | {r['rounds']} | {speed} | {verdict} |"
        )
    found = {(r["group"], r["target"]) for r in table if r["met"] is not None}
    for group, target in (*TARGETS_US, *TARGETS_SPEEDUP, *TARGETS_OVERHEAD):
        if (group, target) not in found:
            lines.append(f"| {group} | {target} | compiled | | | | | | not measured |")
    met = [r for r in table if r["met"]]
    missed = [r for r in table if r["met"] is False]
    lines += ["", f"Targets: {len(met)} met, {len(missed)} missed"
              + (": " + ", ".join(r["target"] for r in missed) if missed else ".")]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table of the JSON file given on the command line; see the module docstring."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.perf.table",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("json", type=Path, help="a pytest-benchmark --benchmark-json file")
    parser.add_argument("--strict", action="store_true",
                        help="exit with status 1 when a target is missed or not measured")
    args = parser.parse_args(argv)
    try:
        data = json.loads(args.json.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        print(f"cannot read {args.json}: {exc}", file=sys.stderr)
        return 2
    print(markdown(data))
    if args.strict:
        table = rows(data)
        measured = {(r["group"], r["target"]) for r in table if r["met"] is not None}
        wanted = {*TARGETS_US, *TARGETS_SPEEDUP, *TARGETS_OVERHEAD}
        if any(r["met"] is False for r in table) or wanted - measured:
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
