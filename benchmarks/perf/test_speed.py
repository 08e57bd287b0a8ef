"""Timing of the per-sample hot path with pytest-benchmark (issue 7; ``docs/performance.md``).

Run with ``pytest benchmarks/perf --benchmark-only --benchmark-json .benchmarks/speed.json``
(the project's ``addopts`` skip benchmarks in ordinary test runs). Groups:

- ``estimator update``: one ``update`` of every registered estimator (``estimators.names()``,
  so filters added later are picked up); the oracle is bound to a fixed dummy truth;
- ``plant``: one :meth:`plant.Simulator.step` (disturbance and sensor noise on, docs/model.md §7);
- ``controller``: one :meth:`benchmarks.controller.TrackingController.__call__` (§4);
- ``kernels``: the raw kernels ``rk4_plant`` (§2), ``ahgo_step`` (§5.1), ``hgo_step`` (§5.2)
  and ``control_law`` (§4).

Each is measured twice in the same run: ``compiled`` (numba, as shipped) and ``pure``, the
pure-Python reference. The reference is built in-process by :func:`pure_twin`: a kernel's
``py_func`` re-bound to globals in which every kernel it calls is itself replaced by its pure
twin (plain ``py_func`` would still call the compiled kernels it nests), and
:func:`use_pure_python` puts these twins in place of every compiled kernel of the project's
modules for the duration of one test (``monkeypatch``). That is the code path of
``TWSBR_PURE_PYTHON=1`` without a second process; for the EKF and UKF it is filterpy with
pure-Python callbacks. If this process itself runs with ``TWSBR_PURE_PYTHON=1`` only the
``pure`` rows are measured.

All inputs are a fixed, representative operating point (a slightly tilted, moving robot);
the per-call work of these kernels does not depend on the values.
"""

from __future__ import annotations

import sys
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import estimators
from benchmarks import controller as controller_mod
from benchmarks.cases import get_case
from estimators import EstimatorSetup
from estimators import kernels as est_kernels
from estimators.oracle import Oracle
from plant import RobotParams
from plant import kernels as plant_kernels
from plant._jit import PURE_PYTHON

IMPLS = ("compiled", "pure")
#: Packages whose compiled kernels :func:`use_pure_python` replaces.
PROJECT_PACKAGES = ("plant", "estimators", "benchmarks")

DT = 1e-3
Y = np.array([0.01, 0.02, 0.005])
U = np.array([0.2, 0.1])
STATE = np.array([0.01, 0.02, 0.005, 0.1, -0.05, 0.02])
Q_R = np.array([0.02, 0.0, 0.0])
QD_R = np.array([0.1, 0.0, 0.0])
QDD_R = np.array([0.05, 0.0, 0.0])

#: Timing settings: rounds of at least 100 µs (many calls each for the fast ones), 0.5 s each.
BENCH = pytest.mark.benchmark(min_time=1e-4, max_time=0.5, warmup=False)


def _is_dispatcher(obj: Any) -> bool:
    """True for a numba dispatcher (a compiled kernel); False on the pure-Python path."""
    if PURE_PYTHON:
        return False
    from numba.core.dispatcher import Dispatcher

    return isinstance(obj, Dispatcher)


def pure_twin(func: Callable, _memo: dict[int, Callable] | None = None) -> Callable:
    """Return a pure-Python twin of the kernel ``func`` (a numba dispatcher or a function).

    The twin is ``func.py_func`` with its globals copied and every compiled kernel in them
    replaced, recursively, by its own twin: nothing it calls is compiled.

    Parameters
    ----------
    func : callable
        A kernel wrapped by :func:`plant._jit.jit`.

    Returns
    -------
    callable
        A plain Python function computing the same thing.
    """
    memo = {} if _memo is None else _memo
    if id(func) in memo:
        return memo[id(func)]
    py = getattr(func, "py_func", func)
    glb = dict(py.__globals__)
    twin = types.FunctionType(py.__code__, glb, py.__name__, py.__defaults__, py.__closure__)
    twin.__doc__ = py.__doc__
    memo[id(func)] = twin
    for name, obj in py.__globals__.items():
        if _is_dispatcher(obj):
            glb[name] = pure_twin(obj, memo)
    return twin


def use_pure_python(monkeypatch: pytest.MonkeyPatch) -> int:
    """Replace every compiled kernel of the project's loaded modules by its pure twin.

    Returns the number of module attributes replaced (restored by ``monkeypatch`` at the end
    of the test).
    """
    memo: dict[int, Callable] = {}
    count = 0
    for modname, module in list(sys.modules.items()):
        if module is None or modname.split(".")[0] not in PROJECT_PACKAGES:
            continue
        for name, obj in list(vars(module).items()):
            if _is_dispatcher(obj):
                monkeypatch.setattr(module, name, pure_twin(obj, memo))
                count += 1
    return count


def _select(impl: str, monkeypatch: pytest.MonkeyPatch) -> None:
    if impl == "compiled":
        if PURE_PYTHON:
            pytest.skip("TWSBR_PURE_PYTHON=1: this process has no compiled path")
    elif not PURE_PYTHON:
        assert use_pure_python(monkeypatch) > 0


def _label(benchmark: Any, group: str, target: str, impl: str) -> None:
    benchmark.group = group
    benchmark.extra_info.update(target=target, impl=impl)


@pytest.fixture(scope="session", autouse=True)
def _json_folder(request: pytest.FixtureRequest) -> None:
    """Create the folder of ``--benchmark-json`` when pytest-benchmark takes it as a path.

    pytest-benchmark 5.2 opens the file while parsing the arguments (its folder must exist
    then: ``tox -e benchmark`` creates it first); later versions take a path, whose folder is
    made here.
    """
    path = request.config.getoption("benchmark_json", None)
    if isinstance(path, Path):
        path.parent.mkdir(parents=True, exist_ok=True)


@BENCH
@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("name", estimators.names())
def test_estimator_update(benchmark: Any, monkeypatch: pytest.MonkeyPatch, name: str,
                          impl: str) -> None:
    """One ``update`` of the estimator ``name`` (docs/model.md §5)."""
    _select(impl, monkeypatch)
    _label(benchmark, "estimator update", name, impl)
    est = estimators.make(name, EstimatorSetup())
    if isinstance(est, Oracle):
        est.bind(lambda: (STATE, 6.0))
    est.reset(Y)
    est.update(DT, Y, U)  # compile or load from the cache outside the timing
    result = benchmark(est.update, DT, Y, U)
    assert np.all(np.isfinite(result.state)) and np.isfinite(result.mass)


@BENCH
@pytest.mark.parametrize("impl", IMPLS)
def test_plant_step(benchmark: Any, monkeypatch: pytest.MonkeyPatch, impl: str) -> None:
    """One :meth:`plant.Simulator.step` of the ``disturbance_noise`` case (§2, §7)."""
    _select(impl, monkeypatch)
    _label(benchmark, "plant", "Simulator.step", impl)
    sim = get_case("disturbance_noise").simulator()
    sim.reset(0)
    u = np.zeros(2)  # the unforced robot swings below the axle: the state stays bounded
    sim.step(u)
    y = benchmark(sim.step, u)
    assert y.shape == (3,)


@BENCH
@pytest.mark.parametrize("impl", IMPLS)
def test_controller_step(benchmark: Any, monkeypatch: pytest.MonkeyPatch, impl: str) -> None:
    """One :meth:`TrackingController.__call__` with LQR gains at a steady estimate (§4)."""
    _select(impl, monkeypatch)
    _label(benchmark, "controller", "TrackingController.__call__", impl)
    ctrl = controller_mod.TrackingController(RobotParams())
    ctrl(STATE, 5.2, Q_R, QD_R, QDD_R)
    u = benchmark(ctrl, STATE, 5.2, Q_R, QD_R, QDD_R)
    assert u.shape == (2,)


def _kernel_calls() -> dict[str, tuple[Any, str, tuple]]:
    """Kernel name -> (module, attribute, arguments) at the operating point."""
    p = RobotParams().as_array()
    dist = np.array([[0.1, 0.1, 0.05], [1.0, 1.0, 2.0], [0.0, np.pi / 2, 0.0]])
    cfg = np.array([10.0, 1.0, 2.0, 1.0, 0.6, 5.0, 4.5, 30.0])
    z = np.concatenate([STATE, [0.01, 0.0, 0.0, 0.1, 0.0, 0.0, 1e-3, 5.2]])
    kp, kd = controller_mod.lqr_gains(5.2, RobotParams())
    return {
        "rk4_plant": (plant_kernels, "rk4_plant", (STATE, U, 6.0, p, dist, 0.3, DT)),
        "ahgo_step": (est_kernels, "ahgo_step", (z, Y, U, cfg, p, DT, True)),
        "hgo_step": (est_kernels, "hgo_step", (STATE, Y, U, 5.0, cfg, p, DT, True)),
        "control_law": (controller_mod, "control_law",
                         (STATE, 5.2, Q_R, QD_R, QDD_R, kp, kd, p, 50.0)),
    }


@BENCH
@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("kernel", ["rk4_plant", "ahgo_step", "hgo_step", "control_law"])
def test_kernel(benchmark: Any, monkeypatch: pytest.MonkeyPatch, kernel: str,
                impl: str) -> None:
    """One call of a raw kernel (§2, §4, §5.1, §5.2)."""
    _select(impl, monkeypatch)
    _label(benchmark, "kernels", kernel, impl)
    module, attr, args = _kernel_calls()[kernel]
    func = getattr(module, attr)
    assert _is_dispatcher(func) == (impl == "compiled")
    func(*args)
    out = benchmark(func, *args)
    assert np.all(np.isfinite(out))
