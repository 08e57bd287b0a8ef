"""Timing of whole runs with pytest-benchmark (issue 11, part 4; ``docs/performance.md``).

Run with the other benchmarks: ``pytest benchmarks/perf --benchmark-only --benchmark-json
.benchmarks/speed.json``, then ``python -m benchmarks.perf.table .benchmarks/speed.json``.
Groups:

- ``whole run``: one closed-loop 20 s ``nominal`` run (20 001 samples,
  :func:`benchmarks.runner.simulate`, everything included: plant, reference, controller,
  estimator, timing replay, results) of the AHGO, HGO and oracle in the ``compiled`` loop
  (docs/model.md §6.1) and in the ``general`` loop, and of the EKF and UKF (general loop
  only). Numba's cache is warm and the process has run the case before: one warm-up round is
  not timed. For the EKF and UKF the loop's overhead is recorded (``extra_info``):
  ``(run time - N median update) / (N median update)`` with the ``N`` update times the run
  itself measured (the target of :data:`benchmarks.perf.table.TARGETS_OVERHEAD`), and the
  same against the sum of the update times;
- ``compile``: the first compiled run in a new process, with an empty numba cache (every
  kernel compiled) and with the cache just filled (loaded), one round each.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from benchmarks.cases import get_case
from benchmarks.runner import EstimatorSpec, simulate
from plant._jit import PURE_PYTHON

ROOT = Path(__file__).resolve().parents[2]
COMPILED = ("ahgo", "hgo", "oracle")
FILTERS = ("ekf", "ukf")
#: Rounds per benchmark: about 0.5 s of compiled runs, a few seconds of filter runs.
ROUNDS = {"compiled": 15, "general": 5, "filter": 3}


def _label(benchmark: Any, target: str, impl: str, group: str = "whole run") -> None:
    benchmark.group = group
    benchmark.extra_info.update(target=target, impl=impl)


def _need_compiled() -> None:
    if PURE_PYTHON:
        pytest.skip("TWSBR_PURE_PYTHON=1: whole runs are timed on the compiled path only")


@pytest.mark.parametrize("loop", ["compiled", "general"])
@pytest.mark.parametrize("name", COMPILED)
def test_whole_run_compiled_estimators(benchmark: Any, name: str, loop: str) -> None:
    """A 20 s closed-loop ``nominal`` run of the AHGO, HGO or oracle (§6.1)."""
    _need_compiled()
    _label(benchmark, f"{name} closed 20 s", loop)
    case, specs = get_case("nominal"), [EstimatorSpec(name, name)]
    mode = "compiled" if loop == "compiled" else "python"
    (run,) = benchmark.pedantic(simulate, args=(case, specs), kwargs={"loop": mode},
                                rounds=ROUNDS[loop], iterations=1, warmup_rounds=1)
    assert run.status == "ok" and run.series.n == case.n_steps + 1


@pytest.mark.parametrize("name", FILTERS)
def test_whole_run_filters(benchmark: Any, name: str) -> None:
    """A 20 s closed-loop ``nominal`` run of the EKF or UKF (general loop) and its overhead."""
    _need_compiled()
    _label(benchmark, f"{name} closed 20 s", "general")
    case, specs = get_case("nominal"), [EstimatorSpec(name, name)]
    (run,) = benchmark.pedantic(simulate, args=(case, specs), rounds=ROUNDS["filter"],
                                iterations=1, warmup_rounds=1)
    assert run.status == "ok"
    times = run.update_s[np.isfinite(run.update_s)]
    median, total = float(np.median(times[1:])), float(np.sum(times))
    run_s = benchmark.stats.stats.median
    benchmark.extra_info.update(
        updates=int(times.size), update_median_us=median * 1e6, update_sum_s=total,
        overhead=(run_s - times.size * median) / (times.size * median),
        overhead_vs_sum=(run_s - total) / total)


FIRST_RUN = """
import time
t0 = time.perf_counter()
from benchmarks.cases import get_case
from benchmarks.runner import EstimatorSpec, simulate
simulate(get_case("nominal"), [EstimatorSpec("ahgo", "ahgo")], loop="compiled")
print(time.perf_counter() - t0)
"""


def test_compile_cost(benchmark: Any, tmp_path: Path) -> None:
    """First compiled AHGO run in a new process: empty numba cache, then the filled one."""
    _need_compiled()
    _label(benchmark, "first ahgo run, new process", "compiled", group="compile")
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR",)}
    env.update(TWSBR_NUMBA_CACHE_BASE=str(tmp_path / "numba"), PYTHONPATH=str(ROOT))

    def first_run() -> float:
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", FIRST_RUN], env=env, capture_output=True,
                             text=True, check=True, cwd=ROOT, timeout=900)
        benchmark.extra_info.setdefault("process_s", []).append(time.perf_counter() - t0)
        return float(out.stdout.strip())

    empty = first_run()
    warm = benchmark.pedantic(first_run, rounds=1, iterations=1)
    benchmark.extra_info.update(empty_cache_s=empty, warm_cache_s=warm)
    assert warm < empty
