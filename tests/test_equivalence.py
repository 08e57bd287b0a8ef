"""The pure-Python reference path and the compiled path give the same runs (issue 7).

The pure path (``TWSBR_PURE_PYTHON=1``, docs/model.md §2, §4, §5.1 kernels as plain Python) runs in
a subprocess, since the switch acts at import; the compiled path runs here. Both simulate the
AHGO closed loop on shortened ``nominal`` and ``disturbance_noise`` cases with the same seed.
"""

import dataclasses
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from benchmarks.cases import get_case
from benchmarks.runner import EstimatorSpec, simulate

CASES = ("nominal", "disturbance_noise")
HORIZON = 3.0
SEED = 3
RTOL = 1e-9
#: Modules whose kernels must be plain functions on the pure path and compiled otherwise.
KERNEL_MODULES = ("plant.kernels", "plant.sim_buffer", "estimators.kernels", "estimators.augmented",
                  "estimators.guard", "estimators.ekf", "estimators.ukf_hooks",
                  "benchmarks.controller")
KEY_KERNELS = ("plant.kernels.fg", "plant.kernels.rk4_plant", "plant.sim_buffer.sim_step",
               "plant.kernels.all_finite", "estimators.kernels.ahgo_step",
               "estimators.kernels.ahgo_update", "estimators.kernels.hgo_update",
               "benchmarks.controller.control_law", "benchmarks.controller.control_step")

SCRIPT = textwrap.dedent("""
    import dataclasses, importlib, json, sys
    import numpy as np
    from benchmarks.cases import get_case
    from benchmarks.runner import EstimatorSpec, simulate

    out, cases, horizon, seed, modules = sys.argv[1], sys.argv[2].split(","), float(sys.argv[3]), \\
        int(sys.argv[4]), sys.argv[5].split(",")
    kinds = {}
    for name in modules:
        mod = importlib.import_module(name)
        for attr, obj in vars(mod).items():
            if getattr(obj, "__module__", None) == name and callable(obj) \\
                    and not isinstance(obj, type):
                kinds[f"{name}.{attr}"] = type(obj).__name__
    arrays = {"kinds": np.array(json.dumps(kinds))}
    for case_name in cases:
        case = dataclasses.replace(get_case(case_name), horizon=horizon)
        run = simulate(case, [EstimatorSpec("ahgo", "ahgo")], seed=seed)[0]
        arrays[f"{case_name}/status"] = np.array(run.status)
        for key, value in run.series.arrays().items():
            arrays[f"{case_name}/{key}"] = value
    np.savez(out, **arrays)
""")


def _kernel_kinds() -> dict[str, str]:
    import importlib

    kinds = {}
    for name in KERNEL_MODULES:
        mod = importlib.import_module(name)
        for attr, obj in vars(mod).items():
            if getattr(obj, "__module__", None) == name and callable(obj) \
                    and not isinstance(obj, type):
                kinds[f"{name}.{attr}"] = type(obj).__name__
    return kinds


@pytest.fixture(scope="module")
def pure_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("pure") / "pure.npz"
    env = dict(os.environ, TWSBR_PURE_PYTHON="1")
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(out), ",".join(CASES), str(HORIZON), str(SEED),
         ",".join(KERNEL_MODULES)],
        env=env, capture_output=True, text=True, timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    with np.load(out) as data:
        return {k: data[k] for k in data.files}


def test_subprocess_kernels_are_plain_python(pure_runs):
    kinds = json.loads(str(pure_runs["kinds"]))
    assert set(KEY_KERNELS) <= set(kinds), sorted(set(KEY_KERNELS) - set(kinds))
    # no numba dispatcher on the pure path (other callables, e.g. an lru_cache, are no kernels)
    not_plain = {k: v for k, v in kinds.items() if "Dispatcher" in v}
    assert not not_plain, f"compiled kernels on the pure path: {not_plain}"


def test_this_process_runs_compiled_kernels():
    from plant._jit import PURE_PYTHON

    if PURE_PYTHON:
        pytest.skip("TWSBR_PURE_PYTHON=1: no compiled path to compare with")
    kinds = _kernel_kinds()
    assert all(kinds[k] == "CPUDispatcher" for k in KEY_KERNELS), kinds


@pytest.mark.parametrize("case_name", CASES)
def test_pure_and_compiled_series_agree(pure_runs, case_name):
    case = dataclasses.replace(get_case(case_name), horizon=HORIZON)
    run = simulate(case, [EstimatorSpec("ahgo", "ahgo")], seed=SEED)[0]
    assert run.status == "ok" and str(pure_runs[f"{case_name}/status"]) == "ok"
    assert run.series.n == case.n_steps + 1
    worst = 0.0
    for key, compiled in run.series.arrays().items():
        pure = pure_runs[f"{case_name}/{key}"]
        assert pure.shape == compiled.shape, key
        np.testing.assert_array_equal(np.isnan(pure), np.isnan(compiled), err_msg=key)
        # relative to each column's scale, so that values crossing zero are compared fairly
        scale = np.nanmax(np.abs(compiled), axis=0, keepdims=True) if compiled.size else 0.0
        err = np.nan_to_num(np.abs(pure - compiled))
        rel = err / np.maximum(np.abs(compiled) + scale, np.finfo(float).tiny)
        assert np.all(rel <= RTOL), f"{case_name}: {key!r} differs by {np.max(rel):.3g} relative"
        worst = max(worst, float(np.max(rel, initial=0.0)))
    print(f"{case_name}: largest relative difference pure vs compiled {worst:.3g}")
