"""Decoupling unit between wheel torques and the inputs ``u = [tau_psi, tau_delta]`` (§2)."""

from __future__ import annotations

import numpy as np


def wheel_torques_to_inputs(tau_left: float, tau_right: float) -> np.ndarray:
    """Return ``u = [tau_L + tau_R, tau_R - tau_L]`` (§2)."""
    return np.array([tau_left + tau_right, tau_right - tau_left], dtype=np.float64)


def inputs_to_wheel_torques(u: np.ndarray) -> tuple[float, float]:
    """Return ``(tau_L, tau_R) = ((tau_psi - tau_delta)/2, (tau_psi + tau_delta)/2)`` (§2)."""
    tau_psi, tau_delta = float(u[0]), float(u[1])
    return (tau_psi - tau_delta) / 2.0, (tau_psi + tau_delta) / 2.0
