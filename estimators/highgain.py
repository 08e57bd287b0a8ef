"""Options and configuration shared by the high-gain observers (model.md §5.1, §5.2)."""

from __future__ import annotations

import numpy as np

from estimators.base import Estimator
from estimators.layouts import HG_CONFIG

#: Options common to the AHGO and the HGO, with their §5.1 defaults.
HIGH_GAIN_OPTIONS: dict[str, float | None] = {
    "theta": 10.0,  # high-gain parameter θ
    "K1": 2.0,  # K = [K1 I; K2 I], A - K C Hurwitz (double pole at -1 for 2, 1)
    "K2": 1.0,
    "psi_sat": 0.6,  # prolongation: pitch saturated to ± psi_sat (rad)
    "vel_sat": 5.0,  # prolongation: velocities saturated to ± vel_sat
    "mass0": None,  # initial mass estimate (kg); None: the case's rhô(0)
}


def high_gain_config(est: Estimator, mu: float = 1.0) -> np.ndarray:
    """Validate the options of ``est`` and pack them as :data:`~estimators.layouts.HG_CONFIG`."""
    theta = est._option_float("theta", 0.0)
    k1 = est._option_float("K1", 0.0)
    k2 = est._option_float("K2", 0.0)
    psi_sat = est._option_float("psi_sat", 0.0)
    vel_sat = est._option_float("vel_sat", 0.0)
    lo, hi = est.mass_bounds
    return HG_CONFIG.pack(theta=theta, mu=mu, K1=k1, K2=k2, psi_sat=psi_sat, vel_sat=vel_sat,
                          mass_min=lo, mass_max=hi)


def initial_mass(est: Estimator) -> float:
    """``mass0`` if given, else the case's initial guess; checked against the admissible range."""
    mass0 = est.options.get("mass0")
    if mass0 is None:
        return float(est.setup.initial_mass)
    value = est._option_float("mass0", 0.0)
    lo, hi = est.mass_bounds
    if not lo <= value <= hi:
        raise ValueError(
            f"option 'mass0' of estimator {est.name!r} must be in [{lo}, {hi}] kg, got {value!r}"
        )
    return value


def initial_state(y0: np.ndarray, usable: bool) -> np.ndarray:
    """``X̂(0) = [y_0; 0]`` (§5.1); zeros when the first sample is missing."""
    x = np.zeros(6)
    if usable:
        x[:3] = y0
    return x
