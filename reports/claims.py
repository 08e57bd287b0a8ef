"""The paper's qualitative claims (model.md §9) and the controller finding (§4), measured.

Every claim is a pure function of the results table (``results.csv`` as a DataFrame) and, for
C2, of the saved time series; it returns a :class:`ClaimResult` whose verdict is ``holds``,
``does not hold`` or ``not measured`` (some row it needs is absent). A claim about a method
working does not hold when one of its runs did not finish (status not ok).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from benchmarks.metrics import VEL_FROM
from benchmarks.series import RunSeries

HOLDS = "holds"
FAILS = "does not hold"
NOT_MEASURED = "not measured"

#: Thresholds of the claims (model.md §9 made quantitative).
TRACK_X_RMS_MAX = 0.1    # m        (C1, C4)
PSI_MAX_MAX = 0.1        # rad      (C1, C4)
VEL_REL_MAX = 0.10       # -        (C2) velocity error RMS / true velocity RMS
MASS_ERR_C3 = 1.0        # %        (C3)
DELAY_TRACK_REL = 0.20   # -        (C5) |x RMS(delay) / x RMS(nominal) - 1|
#: C5 "barely changes rhô" uses the C3 convergence criterion: with a looser bound (5 % once)
#: the claim held while delay_10ms raised the final mass error from 0.07 % to 4.6 %.
MASS_ERR_C5 = MASS_ERR_C3  # %     (C5)
MASS_ERR_C6 = 2.0        # %        (C6) above this (or status not ok) joint estimation failed

#: ``(case, estimator label, mode, seed) -> series`` or ``None`` (absent or unreadable).
SeriesLoader = Callable[[str, str, str, int], RunSeries | None]


@dataclass(frozen=True)
class ClaimResult:
    """One row of the claims table.

    Attributes
    ----------
    claim : str
        Identifier, ``"C1"`` ... ``"C6"``.
    statement : str
        What the paper claims (§9).
    definition : str
        The quantitative test applied here.
    measured : str
        The measured numbers (or what is missing).
    verdict : str
        :data:`HOLDS`, :data:`FAILS` or :data:`NOT_MEASURED`.
    """

    claim: str
    statement: str
    definition: str
    measured: str
    verdict: str


def runs(df: pd.DataFrame, case: str, estimator: str, mode: str) -> pd.DataFrame:
    """The rows of one (case, estimator, mode), every seed, in seed order."""
    if df.empty:
        return df
    sel = ((df["case"].astype(str) == case) & (df["estimator"].astype(str) == estimator)
           & (df["mode"].astype(str) == mode))
    return df[sel].sort_values("seed")


def _g(v: float) -> str:
    return f"{float(v):.3g}"


def _not_ok(rows: pd.DataFrame) -> pd.DataFrame:
    return rows[rows["status"].astype(str) != "ok"]


def _status_text(label: str, rows: pd.DataFrame) -> str:
    bad = _not_ok(rows)
    items = [f"seed {int(r.seed)} {r.status} at t = {_g(r.t_end)} s" for r in bad.itertuples()]
    return f"{label}: {len(bad)}/{len(rows)} runs not ok ({'; '.join(items)})"


def _missing(names: Sequence[str]) -> str:
    return "missing rows: " + ", ".join(names)


def _need(df: pd.DataFrame, keys: Sequence[tuple[str, str, str]]) -> tuple[dict, list[str]]:
    found, missing = {}, []
    for key in keys:
        rows = runs(df, *key)
        if rows.empty:
            missing.append("/".join(key))
        else:
            found[key] = rows
    return found, missing


def claim_c1(df: pd.DataFrame, estimator: str = "ahgo", case: str = "nominal") -> ClaimResult:
    """C1: ``x`` tracks ``x_r`` with a small error while ``psi`` stays near 0 (§9).

    Holds when every closed-loop seed of ``estimator`` on ``case`` is ok and its worst seed has
    ``track_x_rms < 0.1 m`` and ``psi_max < 0.1 rad``.
    """
    statement = "x tracks x_r with a small error while psi stays near 0"
    definition = (f"{estimator} closed loop on {case}: track_x_rms < {TRACK_X_RMS_MAX} m and "
                  f"psi_max < {PSI_MAX_MAX} rad (worst seed)")
    found, missing = _need(df, [(case, estimator, "closed")])
    if missing:
        return ClaimResult("C1", statement, definition, _missing(missing), NOT_MEASURED)
    rows = found[(case, estimator, "closed")]
    if not _not_ok(rows).empty:
        return ClaimResult("C1", statement, definition, _status_text(estimator, rows), FAILS)
    x_rms, psi = float(rows["track_x_rms"].max()), float(rows["psi_max"].max())
    ok = x_rms < TRACK_X_RMS_MAX and psi < PSI_MAX_MAX
    measured = f"track_x_rms = {_g(x_rms)} m, psi_max = {_g(psi)} rad ({len(rows)} seed(s))"
    return ClaimResult("C1", statement, definition, measured, HOLDS if ok else FAILS)


def true_velocity_rms(series: RunSeries, t_from: float = VEL_FROM) -> np.ndarray:
    """RMS of the true velocities ``[x', psi', delta']`` for ``t >= t_from`` (§8), shape (3,)."""
    v = series.x[series.t >= t_from, 3:6]
    v = v[np.all(np.isfinite(v), axis=1)]
    if v.size == 0:
        return np.full(3, np.nan)
    return np.sqrt(np.mean(v * v, axis=0))


def claim_c2(df: pd.DataFrame, load_series: SeriesLoader, estimator: str = "ahgo",
             case: str = "nominal") -> ClaimResult:
    """C2: the velocity estimates converge after the transient (§9).

    Shadow mode, every seed: ``vel_x_rms``, ``vel_psi_rms`` and ``vel_delta_rms`` (errors for
    ``t >= 1 s``) each below 10 % of the RMS of the true velocity over the same window, the
    latter computed from the saved series.
    """
    statement = "the velocity estimates converge after the transient"
    definition = (f"{estimator} shadow on {case}: RMS error of x', psi', delta' for t >= "
                  f"{VEL_FROM:g} s each < {VEL_REL_MAX:.0%} of the RMS of the true velocity")
    found, missing = _need(df, [(case, estimator, "shadow")])
    if missing:
        return ClaimResult("C2", statement, definition, _missing(missing), NOT_MEASURED)
    rows = found[(case, estimator, "shadow")]
    if not _not_ok(rows).empty:
        return ClaimResult("C2", statement, definition, _status_text(estimator, rows), FAILS)
    ratios = []
    for r in rows.itertuples():
        series = load_series(case, estimator, "shadow", int(r.seed))
        if series is None:
            return ClaimResult("C2", statement, definition,
                               f"series of {case}/{estimator}/shadow/seed {int(r.seed)} missing",
                               NOT_MEASURED)
        sig = true_velocity_rms(series)
        err = np.array([r.vel_x_rms, r.vel_psi_rms, r.vel_delta_rms], dtype=float)
        ratios.append((err, sig, err / sig))
    worst = np.max(np.stack([q for _, _, q in ratios]), axis=0)
    err0, sig0, _ = ratios[0]
    names = ("x'", "psi'", "delta'")
    parts = [f"{n}: {_g(e)} / {_g(s)} = {w:.2%}" for n, e, s, w in zip(names, err0, sig0, worst,
                                                                       strict=True)]
    ok = bool(np.all(np.isfinite(worst)) and np.all(worst < VEL_REL_MAX))
    measured = ("error RMS / true RMS: " + "; ".join(parts)
                + (f" (worst ratio over {len(rows)} seeds; values of seed "
                   f"{int(rows['seed'].iloc[0])})" if len(rows) > 1 else ""))
    return ClaimResult("C2", statement, definition, measured, HOLDS if ok else FAILS)


def claim_c3(df: pd.DataFrame, estimator: str = "ahgo", case: str = "nominal") -> ClaimResult:
    """C3: rhô converges to M (§9): closed loop, worst seed ``mass_final_err_pct < 1 %``.

    The shadow-mode error is reported alongside when present.
    """
    statement = "rhô converges to M"
    definition = f"{estimator} closed loop on {case}: mass_final_err_pct < {MASS_ERR_C3:g} %"
    found, missing = _need(df, [(case, estimator, "closed")])
    if missing:
        return ClaimResult("C3", statement, definition, _missing(missing), NOT_MEASURED)
    rows = found[(case, estimator, "closed")]
    if not _not_ok(rows).empty:
        return ClaimResult("C3", statement, definition, _status_text(estimator, rows), FAILS)
    err = float(rows["mass_final_err_pct"].max())
    measured = (f"mass_final_err_pct = {_g(err)} %, settling time "
                f"{_g(rows['mass_settle_s'].max())} s")
    shadow = runs(df, case, estimator, "shadow")
    if not shadow.empty:
        measured += f" (shadow: {_g(shadow['mass_final_err_pct'].max())} %)"
    ok = bool(np.isfinite(err) and err < MASS_ERR_C3)
    return ClaimResult("C3", statement, definition, measured, HOLDS if ok else FAILS)


def claim_c4(df: pd.DataFrame, low: str = "ahgo", high: str = "ahgo_theta20",
             case: str = "disturbance_noise", reference: str = "nominal") -> ClaimResult:
    """C4: with disturbance and noise tracking holds but rhô gets noisy, more so for θ = 20 (§9).

    Closed loop on ``case``: both ``low`` (θ = 10) and ``high`` (θ = 20) track (every seed ok,
    worst seed ``track_x_rms < 0.1 m``, ``psi_max < 0.1 rad``), the mean over seeds of
    ``mass_std_after10`` is larger for ``high`` than for ``low``, and both are larger than that
    of ``low`` closed loop on ``reference``.
    """
    statement = "with disturbance and noise tracking holds but rhô gets noisy, more for θ = 20"
    definition = (f"{case} closed loop: {low} and {high} track (track_x_rms < "
                  f"{TRACK_X_RMS_MAX} m, psi_max < {PSI_MAX_MAX} rad, worst seed); mean "
                  f"mass_std_after10: {high} > {low} > {low} on {reference}")
    keys = [(case, low, "closed"), (case, high, "closed"), (reference, low, "closed")]
    found, missing = _need(df, keys)
    if missing:
        return ClaimResult("C4", statement, definition, _missing(missing), NOT_MEASURED)
    bad = [_status_text(k[1], found[k]) for k in keys[:2] if not _not_ok(found[k]).empty]
    if bad:
        return ClaimResult("C4", statement, definition, "; ".join(bad), FAILS)
    track = {k[1]: (float(found[k]["track_x_rms"].max()), float(found[k]["psi_max"].max()))
             for k in keys[:2]}
    std = {k: float(found[k]["mass_std_after10"].mean()) for k in keys}
    s_low, s_high, s_ref = std[keys[0]], std[keys[1]], std[keys[2]]
    tracks = all(x < TRACK_X_RMS_MAX and p < PSI_MAX_MAX for x, p in track.values())
    noisier = s_high > s_low and s_low > s_ref and s_high > s_ref
    measured = ("; ".join(f"{e}: track_x_rms = {_g(x)} m, psi_max = {_g(p)} rad"
                          for e, (x, p) in track.items())
                + f"; mass_std_after10 = {_g(s_high)} ({high}), {_g(s_low)} ({low}), "
                  f"{_g(s_ref)} ({low} on {reference}) kg")
    return ClaimResult("C4", statement, definition, measured,
                       HOLDS if tracks and noisier else FAILS)


def claim_c5(df: pd.DataFrame, estimator: str = "ahgo",
             delays: Sequence[str] = ("delay_5ms", "delay_10ms"),
             reference: str = "nominal") -> ClaimResult:
    """C5: small delays barely change tracking and rhô (§9).

    Closed loop, for each delay case: every seed ok, the mean ``track_x_rms`` within 20 % of
    the one on ``reference`` and the worst ``mass_final_err_pct`` below the C3 criterion
    (:data:`MASS_ERR_C5` = :data:`MASS_ERR_C3` = 1 %): rhô must still converge to M.
    """
    statement = "small delays barely change tracking and rhô"
    definition = (f"{estimator} closed loop on {', '.join(delays)}: track_x_rms within "
                  f"{DELAY_TRACK_REL:.0%} of {reference}'s, mass_final_err_pct < "
                  f"{MASS_ERR_C5:g} % (the C3 criterion)")
    keys = [(reference, estimator, "closed"), *((d, estimator, "closed") for d in delays)]
    found, missing = _need(df, keys)
    parts, ok = [], True
    ref = found.get(keys[0])
    ref_x = float(ref["track_x_rms"].mean()) if ref is not None else float("nan")
    if ref is not None:
        parts.append(f"{reference}: track_x_rms = {_g(ref_x)} m")
    for key in keys[1:]:
        rows = found.get(key)
        if rows is None:
            continue
        if not _not_ok(rows).empty:
            parts.append(_status_text(f"{key[0]}", rows))
            ok = False
            continue
        x = float(rows["track_x_rms"].mean())
        err = float(rows["mass_final_err_pct"].max())
        rel = x / ref_x - 1.0
        parts.append(f"{key[0]}: track_x_rms = {_g(x)} m ({rel:+.1%}), "
                     f"mass_final_err_pct = {_g(err)} %")
        ok = ok and bool(abs(rel) <= DELAY_TRACK_REL and err < MASS_ERR_C5)
    if missing:
        parts.append(_missing(missing))
        verdict = NOT_MEASURED
    else:
        verdict = HOLDS if ok else FAILS
    return ClaimResult("C5", statement, definition, "; ".join(parts), verdict)


def claim_c6(df: pd.DataFrame, estimator: str = "ekf", case: str = "nominal",
             claim: str = "C6") -> ClaimResult:
    """C6 (paper Remark 2): joint estimation of states and mass by an EKF fails (§5.3, §9).

    On ``case``, closed loop and shadow: the claim holds when every run failed, i.e. its status
    is not ok or its ``mass_final_err_pct`` exceeds 2 %; it does not hold as soon as one run
    converges (final error <= 2 %).
    """
    statement = f"(Remark 2) {estimator.upper()} joint estimation of states and mass fails"
    definition = (f"{estimator} on {case}, closed loop and shadow: every run has status not ok "
                  f"or mass_final_err_pct > {MASS_ERR_C6:g} %")
    keys = [(case, estimator, "closed"), (case, estimator, "shadow")]
    found, missing = _need(df, keys)
    parts, failed_all = [], True
    for key, rows in found.items():
        for r in rows.itertuples():
            err = float(r.mass_final_err_pct)
            if str(r.status) != "ok":
                text = f"{r.status} at t = {_g(r.t_end)} s"
            else:
                text = f"mass_final_err_pct = {_g(err)} %"
                failed_all = failed_all and not (np.isfinite(err) and err <= MASS_ERR_C6)
            parts.append(f"{key[2]} seed {int(r.seed)}: {text}")
    if missing:
        parts.append(_missing(missing))
        verdict = NOT_MEASURED
    else:
        verdict = HOLDS if failed_all else FAILS
    return ClaimResult(claim, statement, definition, "; ".join(parts), verdict)


def evaluate_claims(df: pd.DataFrame, load_series: SeriesLoader) -> list[ClaimResult]:
    """C1–C6 of §9 on a results table; C6 for the EKF, then the same test for the UKF."""
    return [claim_c1(df), claim_c2(df, load_series), claim_c3(df), claim_c4(df), claim_c5(df),
            claim_c6(df, "ekf"), claim_c6(df, "ukf", claim="C6 (UKF)")]


@dataclass(frozen=True)
class ControllerRow:
    """One row of the §4 controller finding.

    Attributes
    ----------
    gains : str
        ``"isotropic"`` (``Kp = λ² I``, ``Kd = 2λ I``) or ``"lqr"``.
    lam : float
        λ (1/s) of the isotropic gains; NaN for ``lqr``.
    max_real : float
        Largest real part of the closed-loop eigenvalues at upright rest (1/s).
    eigenvalues : numpy.ndarray
        All six closed-loop eigenvalues, sorted by decreasing real part.
    status : str
        Status of a closed-loop oracle run of ``nominal`` ("" when not simulated).
    t_end : float
        Time (s) at which that run ended (its divergence time when ``status == "diverged"``).
    """

    gains: str
    lam: float
    max_real: float
    eigenvalues: np.ndarray
    status: str = ""
    t_end: float = float("nan")


def closed_loop_jacobian(gains: str = "lqr", lam: float = 5.0, mass: float = 6.0,
                         params: object | None = None, h: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian (6 x 6) of ``X -> X'`` in closed loop at upright rest (§4).

    The controller gets the exact state and mass and a reference at rest
    (``q_r = q_r' = q_r'' = 0``); the plant is :func:`plant.kernels.plant_rhs` without
    disturbance.
    """
    from benchmarks.controller import TrackingController
    from plant import RobotParams
    from plant.kernels import plant_rhs

    p_obj = params if params is not None else RobotParams()
    ctrl = TrackingController(p_obj, gains, lam=lam)  # type: ignore[arg-type]
    p = p_obj.as_array()  # type: ignore[union-attr]
    zero3, dist = np.zeros(3), np.zeros((3, 3))

    def rhs(X: np.ndarray) -> np.ndarray:
        u = ctrl(X, mass, zero3, zero3, zero3)
        return np.asarray(plant_rhs(X, u, mass, p, dist, 0.0))

    J = np.empty((6, 6))
    for j in range(6):
        dx = np.zeros(6)
        dx[j] = h
        J[:, j] = (rhs(dx) - rhs(-dx)) / (2.0 * h)
    return J


def closed_loop_eigenvalues(gains: str = "lqr", lam: float = 5.0,
                            mass: float = 6.0) -> np.ndarray:
    """Eigenvalues of :func:`closed_loop_jacobian`, sorted by decreasing real part."""
    ev = np.linalg.eigvals(closed_loop_jacobian(gains, lam, mass))
    return ev[np.argsort(-ev.real, kind="stable")]


def controller_finding(lams: Sequence[float] = (2.0, 5.0, 10.0, 20.0),
                       simulate_runs: bool = True) -> list[ControllerRow]:
    """The §4 finding: isotropic gains do not stabilise the robot even with the oracle.

    For every λ: the largest real part of the closed-loop eigenvalues at upright rest and
    (``simulate_runs``) the status and end time of a closed-loop oracle run of ``nominal``;
    then the same eigenvalues for the default ``lqr`` gains (at the true mass, 6 kg).
    """
    from benchmarks.cases import get_case
    from benchmarks.runner import EstimatorSpec, simulate

    rows = []
    case = get_case("nominal") if simulate_runs else None
    mass = case.mass.initial if case is not None else 6.0
    for lam in lams:
        ev = closed_loop_eigenvalues("isotropic", float(lam), mass)
        status, t_end = "", float("nan")
        if case is not None:
            res = simulate(case, [EstimatorSpec("oracle", "oracle")], gains="isotropic",
                           controller_options={"lam": float(lam)})[0]
            status, t_end = res.status, res.t_end
        rows.append(ControllerRow("isotropic", float(lam), float(ev[0].real), ev, status, t_end))
    ev = closed_loop_eigenvalues("lqr", 5.0, mass)
    rows.append(ControllerRow("lqr", float("nan"), float(ev[0].real), ev))
    return rows
