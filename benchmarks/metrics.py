"""Per-run metrics of model.md §8, computed from a run's time series."""

from __future__ import annotations

import numpy as np

from benchmarks.runner import RunResult

#: Columns of ``results.csv`` computed here, in order.
METRICS: tuple[str, ...] = (
    "track_x_rms", "track_x_max", "psi_rms", "psi_max", "track_delta_rms", "track_delta_max",
    "vel_x_rms", "vel_psi_rms", "vel_delta_rms",
    "mass_final_err_kg", "mass_final_err_pct", "mass_rms_err", "mass_settle_s",
    "mass_std_after10",
    "tau_psi_rms", "tau_psi_max", "tau_delta_rms", "tau_delta_max",
    "update_us_mean", "update_us_p95", "nan_samples", "nees_mean",
)
#: Velocity errors are taken for t >= this (s), mass RMS for t >= MASS_RMS_FROM (§8).
VEL_FROM = 1.0
MASS_RMS_FROM = 5.0
MASS_STD_FROM = 10.0
#: Half-width of the mass settling band, relative to the true mass (§8).
SETTLE_BAND = 0.02


def _rms(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v * v))) if v.size else float("nan")


def _max_abs(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    return float(np.max(np.abs(v))) if v.size else float("nan")


def settling_time(t: np.ndarray, estimate: np.ndarray, truth: np.ndarray,
                  band: float = SETTLE_BAND) -> float:
    """Settling time of the mass estimate in the ``± band`` relative band around the truth (§8).

    §8 words it as "the last time the estimate leaves the band"; what is returned is the time
    at which it enters the band for good: ``t`` of the sample after the last sample outside
    the band. A non-finite (NaN) estimate counts as outside the band.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times (s).
    estimate, truth : ndarray, shape (n,)
        Estimated and true mass (kg) at ``t``.
    band : float
        Relative half-width of the band (:data:`SETTLE_BAND`, 2 %).

    Returns
    -------
    float
        ``t[k + 1]`` for the last sample ``k`` outside the band; 0 if no sample is outside
        (it never leaves the band); ``inf`` if the last sample is outside (never settled).
    """
    # written so that NaN (a comparison that is False) lands outside the band
    outside = ~(np.abs(estimate - truth) <= band * np.abs(truth))
    if not outside.any():
        return 0.0
    if outside[-1]:
        return float("inf")
    last = int(np.flatnonzero(outside)[-1])
    return float(t[last + 1])


def compute_metrics(run: RunResult) -> dict[str, float]:
    """All §8 metrics of one run; NaN where a metric has no samples (a short diverged run)."""
    s = run.series
    t, x, x_hat = s["t"], s["x"], s["x_hat"]
    q_r = s["q_r"]
    m, m_hat, u = s["mass"], s["mass_hat"], s["u"]
    e_track = x[:, :3] - q_r
    vel = t >= VEL_FROM
    e_vel = x_hat[vel, 3:] - x[vel, 3:]
    out: dict[str, float] = {
        "track_x_rms": _rms(e_track[:, 0]),
        "track_x_max": _max_abs(e_track[:, 0]),
        "psi_rms": _rms(x[:, 1]),
        "psi_max": _max_abs(x[:, 1]),
        "track_delta_rms": _rms(e_track[:, 2]),
        "track_delta_max": _max_abs(e_track[:, 2]),
        "vel_x_rms": _rms(e_vel[:, 0]),
        "vel_psi_rms": _rms(e_vel[:, 1]),
        "vel_delta_rms": _rms(e_vel[:, 2]),
        "tau_psi_rms": _rms(u[:, 0]),
        "tau_psi_max": _max_abs(u[:, 0]),
        "tau_delta_rms": _rms(u[:, 1]),
        "tau_delta_max": _max_abs(u[:, 1]),
        "nan_samples": float(run.nan_samples),
    }
    if len(t) and np.isfinite(m_hat[-1]):
        err = abs(m_hat[-1] - m[-1])
        out["mass_final_err_kg"] = float(err)
        out["mass_final_err_pct"] = float(100.0 * err / m[-1])
        out["mass_settle_s"] = settling_time(t, m_hat, m)
    else:
        out["mass_final_err_kg"] = out["mass_final_err_pct"] = out["mass_settle_s"] = np.nan
    out["mass_rms_err"] = _rms((m_hat - m)[t >= MASS_RMS_FROM])
    late = m_hat[(t >= MASS_STD_FROM) & np.isfinite(m_hat)]
    out["mass_std_after10"] = float(np.std(late)) if late.size else float("nan")
    # the first update carries the one-off compilation or cache load of the kernels: excluded
    us = run.update_s[1:][np.isfinite(run.update_s[1:])] * 1e6
    out["update_us_mean"] = float(np.mean(us)) if us.size else float("nan")
    out["update_us_p95"] = float(np.percentile(us, 95)) if us.size else float("nan")
    nees = s.get("nees")
    out["nees_mean"] = float(np.nanmean(nees)) if nees is not None else float("nan")
    return {k: out[k] for k in METRICS}
