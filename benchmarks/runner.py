"""The closed-loop runner: plant + reference + estimators + controller (docs/model.md §6, §8).

One pass simulates one (case, seed). In ``closed`` mode one estimator feeds the controller;
in ``shadow`` mode the controller runs on the oracle and every estimator observes the very same
measurement and input stream (§6). A diverging run (|psi| > 1 rad or a non-finite value) ends
with status ``diverged`` and its time; an exception inside an estimator ends that estimator's
run with status ``error`` and the message. Neither aborts a batch. The controller of a run is
described by a :class:`ControllerSpec`; each run also records ``ctrl_pole_max_re`` of its
controller (:mod:`benchmarks.stability`), computed once per (robot, mass, settings).
"""

from __future__ import annotations

import functools
import inspect
import json
import time
import traceback
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

import estimators
from benchmarks.cases import Case
from benchmarks.controller import TrackingController
from benchmarks.series import RunSeries
from benchmarks.stability import closed_loop_eigenvalues
from estimators.base import Estimate, Estimator, EstimatorSetup
from estimators.oracle import Oracle
from plant import RobotParams

Mode = Literal["closed", "shadow"]
MODES: tuple[str, ...] = ("closed", "shadow")
#: §8: a run diverges when |psi| exceeds this (rad) or a value is not finite.
PSI_DIVERGED = 1.0


@dataclass(frozen=True)
class EstimatorSpec:
    """An estimator as a benchmark row: a label, a registry name and options."""

    label: str
    name: str
    options: Mapping[str, Any] = field(default_factory=dict)

    def build(self, setup: EstimatorSetup) -> Estimator:
        """Instantiate the estimator for ``setup`` (errors name the label)."""
        try:
            return estimators.make(self.name, setup, **dict(self.options))
        except ValueError as exc:
            raise ValueError(f"estimator {self.label!r}: {exc}") from None


#: Defaults of :class:`TrackingController`, read from its signature so they live in one place.
_CONTROLLER_DEFAULTS = {name: par.default for name, par in
                        inspect.signature(TrackingController).parameters.items()
                        if par.default is not inspect.Parameter.empty}


@dataclass(frozen=True)
class ControllerSpec:
    """The controller of a benchmark row (§4): the gains and every option, defaults filled in.

    Attributes
    ----------
    gains : {"lqr", "isotropic"}
        Gain design of :class:`~benchmarks.controller.TrackingController`.
    lam : float
        λ of the isotropic gains (1/s).
    torque_limit : float
        Saturation of the torques (N m).
    mass_grid : float
        Grid step of the LQR gain cache (kg).
    """

    gains: str = _CONTROLLER_DEFAULTS["gains"]
    lam: float = _CONTROLLER_DEFAULTS["lam"]
    torque_limit: float = _CONTROLLER_DEFAULTS["torque_limit"]
    mass_grid: float = _CONTROLLER_DEFAULTS["mass_grid"]

    def __post_init__(self) -> None:
        for name in CONTROLLER_OPTIONS:  # 2 and 2.0 are the same settings, one fingerprint
            object.__setattr__(self, name, float(getattr(self, name)))

    @property
    def options(self) -> dict[str, float]:
        """The keyword options of :class:`TrackingController` (everything but ``gains``)."""
        return {name: getattr(self, name) for name in CONTROLLER_OPTIONS}

    def to_dict(self) -> dict[str, Any]:
        """Every setting by name (for fingerprints and manifests)."""
        return {"gains": self.gains, **self.options}

    def to_json(self) -> str:
        """The settings as JSON text with sorted keys: the ``controller`` column of a row."""
        return json.dumps(self.to_dict(), sort_keys=True)

    def build(self, params: RobotParams) -> TrackingController:
        """The controller for the robot ``params``."""
        return TrackingController(params, self.gains, **self.options)  # type: ignore[arg-type]


#: Options of :class:`ControllerSpec` besides ``gains``: the keyword options of the controller.
CONTROLLER_OPTIONS: tuple[str, ...] = tuple(f.name for f in fields(ControllerSpec)
                                            if f.name != "gains")


@functools.lru_cache(maxsize=256)
def controller_pole_max_re(params: RobotParams, mass: float, controller: ControllerSpec) -> float:
    """``ctrl_pole_max_re`` of §8: largest real part of the closed-loop poles at rest (1/s).

    See :func:`benchmarks.stability.closed_loop_eigenvalues`; cached, so that it is computed
    once per (robot parameters, mass, controller settings) in a process.
    """
    return float(closed_loop_eigenvalues(controller.build(params), mass)[0].real)


@dataclass
class RunResult:
    """The outcome of one (case, estimator, seed, mode) run: status and time series.

    Attributes
    ----------
    case, estimator, mode : str
        The run's case, estimator label and mode.
    seed : int
        The run's seed.
    series : RunSeries
        Its samples, up to the end of the run (a diverged run stops early).
    status : {"ok", "diverged", "error"}
        How it ended; ``message`` says why when not ``ok``.
    t_end : float
        Time of the last sample (s).
    update_s : ndarray, shape (n - 1,)
        Wall time of each estimator update (s), NaN where none was made.
    nan_samples : int
        Measurements that were missing and not used.
    ctrl_pole_max_re : float
        Largest real part of the poles of the run's controller at rest
        (:func:`controller_pole_max_re`), NaN when not computed.
    """

    case: str
    estimator: str
    seed: int
    mode: str
    series: RunSeries
    status: str = "ok"
    message: str = ""
    t_end: float = float("nan")
    update_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    nan_samples: int = 0
    ctrl_pole_max_re: float = float("nan")


class _Track:
    """Preallocated time series of one estimator."""

    def __init__(self, n: int, with_cov: bool) -> None:
        self.x_hat = np.full((n, 6), np.nan)
        self.mass_hat = np.full(n, np.nan)
        self.update_s = np.full(n - 1, np.nan)
        self.cov_diag = np.full((n, 7), np.nan) if with_cov else None
        self.nees = np.full(n, np.nan) if with_cov else None
        self.status = "ok"
        self.message = ""
        self.stop: int | None = None  # first sample index not recorded

    def record(self, k: int, est: Estimate, truth_x: np.ndarray, truth_m: float) -> None:
        self.x_hat[k] = est.state
        self.mass_hat[k] = est.mass
        if est.covariance is not None and self.cov_diag is not None:
            P = est.covariance
            self.cov_diag[k] = np.diag(P)
            err = np.concatenate([est.state - truth_x, [est.mass - truth_m]])
            try:
                self.nees[k] = float(err @ np.linalg.solve(P, err))
            except np.linalg.LinAlgError:
                self.nees[k] = np.nan


def seed_sequence(root_seed: int, case: str, seed: int) -> np.random.SeedSequence:
    """The noise stream of one (case, seed), shared by every estimator (§6).

    ``SeedSequence([root_seed, crc32(case), seed])``: cases get independent streams, and the
    estimators of one (case, seed) see the same noise.
    """
    return np.random.SeedSequence([int(root_seed), zlib.crc32(case.encode()), int(seed)])


def _finite(est: Estimate) -> bool:
    return bool(np.all(np.isfinite(est.state)) and np.isfinite(est.mass))


def simulate(
    case: Case,
    specs: Sequence[EstimatorSpec],
    *,
    seed: int = 0,
    mode: Mode = "closed",
    gains: str = "lqr",
    root_seed: int = 0,
    controller_options: Mapping[str, Any] | None = None,
) -> list[RunResult]:
    """Run ``specs`` on ``case`` for one ``seed`` and return one :class:`RunResult` each.

    ``closed`` mode takes exactly one spec, which feeds the controller; ``shadow`` mode drives
    the plant with the oracle and feeds every spec the identical stream (§6). The controller
    is ``ControllerSpec(gains, **controller_options)``.
    """
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; valid: {list(MODES)}")
    if mode == "closed" and len(specs) != 1:
        raise ValueError(f"closed mode runs one estimator at a time, got {len(specs)}")
    labels = [s.label for s in specs]
    if len(set(labels)) != len(labels):
        raise ValueError(f"estimator labels must be unique, got {labels}")
    sim = case.simulator()
    setup = EstimatorSetup(case.params, case.dt, case.initial_mass_estimate,
                           np.asarray(case.noise_power))
    ctrl_spec = ControllerSpec(gains, **dict(controller_options or {}))
    controller = ctrl_spec.build(case.params)
    pole = controller_pole_max_re(case.params, float(case.mass.initial), ctrl_spec)

    def truth() -> tuple[np.ndarray, float]:
        return sim.state, sim.mass

    ests: dict[str, Estimator] = {}
    for spec in specs:
        est = spec.build(setup)
        if isinstance(est, Oracle):
            est.bind(truth)
        ests[spec.label] = est
    driver: Estimator
    if mode == "shadow":
        driver = estimators.make("oracle", setup)
        driver.bind(truth)  # type: ignore[attr-defined]
    else:
        driver = ests[labels[0]]

    n = case.n_steps + 1
    t = np.arange(n) * case.dt
    q_r, qd_r, qdd_r = case.reference.at(t)
    x = np.full((n, 6), np.nan)
    mass = np.full(n, np.nan)
    u = np.full((n, 2), np.nan)
    y_log = np.full((n, 3), np.nan)
    tracks = {lab: _Track(n, True) for lab in labels}
    plant_status, plant_message, stop = "ok", "", n

    y = sim.reset(seed_sequence(root_seed, case.name, seed))
    current: dict[str, Estimate] = {}
    for lab, est in ests.items():
        _guarded(tracks[lab], 0, current, lab, est.reset, y)
    drv_est = current.get(labels[0]) if mode == "closed" else driver.reset(y)

    for k in range(n):
        x[k] = sim.state
        mass[k] = sim.mass
        y_log[k] = y
        for lab in labels:
            if tracks[lab].stop is None and lab in current:
                tracks[lab].record(k, current[lab], x[k], mass[k])
                if not _finite(current[lab]):
                    _end(tracks[lab], k, "diverged", f"non-finite estimate at t = {t[k]:.3f} s")
        if not np.all(np.isfinite(x[k])) or abs(x[k, 1]) > PSI_DIVERGED:
            plant_status = "diverged"
            plant_message = f"|psi| > {PSI_DIVERGED} rad or non-finite state at t = {t[k]:.3f} s"
            stop = k + 1
            break
        if mode == "closed":
            if tracks[labels[0]].stop is not None:
                stop = k + 1
                break
            drv_est = current[labels[0]]
        elif k > 0:
            drv_est = driver.update(t[k], y, u[k - 1])
        u[k] = controller(drv_est.state, drv_est.mass, q_r[k], qd_r[k], qdd_r[k])
        if k == n - 1:
            break
        y = sim.step(u[k])
        for lab, est in ests.items():
            tr = tracks[lab]
            if tr.stop is not None:
                continue
            t0 = time.perf_counter_ns()
            ok = _guarded(tr, k + 1, current, lab, est.update, t[k + 1], y, u[k])
            if ok:
                tr.update_s[k] = (time.perf_counter_ns() - t0) * 1e-9

    results = []
    for lab in labels:
        tr = tracks[lab]
        end = min(stop, tr.stop if tr.stop is not None else n)
        status, message = tr.status, tr.message
        if status == "ok" and plant_status != "ok":
            status, message = plant_status, plant_message
        # the covariance fields only for an estimator that gave a covariance
        nees = tr.nees[:end] if tr.nees is not None else None
        cov = tr.cov_diag[:end] if tr.cov_diag is not None else None
        with_cov = nees is not None and bool(np.any(np.isfinite(nees)))
        series = RunSeries(
            t=t[:end], x=x[:end], mass=mass[:end], u=u[:end], y=y_log[:end],
            x_hat=tr.x_hat[:end], mass_hat=tr.mass_hat[:end],
            q_r=q_r[:end], qd_r=qd_r[:end], qdd_r=qdd_r[:end],
            nees=nees if with_cov else None, cov_diag=cov if with_cov else None,
        )
        results.append(RunResult(
            case=case.name, estimator=lab, seed=int(seed), mode=mode, series=series,
            status=status, message=message, t_end=float(t[end - 1]) if end else 0.0,
            update_s=tr.update_s[: max(end - 1, 0)], nan_samples=ests[lab].nan_samples,
            ctrl_pole_max_re=pole,
        ))
    return results


def _end(track: _Track, k: int, status: str, message: str) -> None:
    if track.stop is None:
        track.status, track.message, track.stop = status, message, k + (status == "diverged")


def _guarded(track: _Track, k: int, current: dict[str, Estimate], lab: str, call: Any,
             *args: Any) -> bool:
    """Call the estimator; an exception ends its run with status ``error`` and the message."""
    try:
        est = call(*args)
    except Exception as exc:  # noqa: BLE001 - any estimator failure is recorded, not raised
        last = traceback.extract_tb(exc.__traceback__)[-1]
        _end(track, k, "error", f"{type(exc).__name__}: {exc} ({last.filename}:{last.lineno})")
        return False
    current[lab] = est
    return True
