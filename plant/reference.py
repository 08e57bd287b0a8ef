"""Reference trajectories (docs/model.md §3): filtered trapezoid on x, filtered step on delta."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from plant.errors import ParameterError


def _filtered_polynomial(t: np.ndarray, tau: float, order: int) -> np.ndarray:
    """Response of ``1/(tau s + 1)²`` to ``t^n/n!`` for ``n = order`` (zero for ``t < 0``).

    ``order = -1`` gives the impulse response's derivative chain start: the response to a unit
    step differentiated once. Orders used: -2 (2nd derivative of the step response), -1, 0
    (unit step), 1 (ramp), 2 (½ t²).
    """
    tp = np.maximum(t, 0.0)
    e = np.exp(-tp / tau)
    if order == 2:
        out = 0.5 * tp**2 - 2 * tau * tp + 3 * tau**2 - (3 * tau**2 + tau * tp) * e
    elif order == 1:
        out = tp - 2 * tau + (2 * tau + tp) * e
    elif order == 0:
        out = 1.0 - (1.0 + tp / tau) * e
    elif order == -1:
        out = tp / tau**2 * e
    elif order == -2:
        out = (1.0 - tp / tau) / tau**2 * e
    else:  # pragma: no cover - internal use only
        raise ValueError(order)
    return np.where(t >= 0.0, out, 0.0)


@dataclass(frozen=True)
class Reference:
    """The §3 reference ``q_r = [x_r, psi_r = 0, delta_r]`` with its first two derivatives.

    Parameters
    ----------
    speed : float
        Cruise speed of the trapezoidal velocity profile (m/s).
    accel_time : float
        Duration of the acceleration and of the deceleration ramps (s).
    cruise_time : float
        Duration at cruise speed (s).
    start : float
        Time the robot starts to move (s).
    yaw_step : float
        Amplitude of the yaw step (rad).
    yaw_time : float
        Time of the yaw step (s).
    filter_tau : float
        Time constant of the filter ``1/(tau s + 1)²`` applied to both (s).
    """

    speed: float = 0.5
    accel_time: float = 2.0
    cruise_time: float = 6.0
    start: float = 1.0
    yaw_step: float = 0.5
    yaw_time: float = 4.0
    filter_tau: float = 0.3

    def __post_init__(self) -> None:
        for name in ("speed", "yaw_step"):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(
                    f"reference.{name} must be finite, got {getattr(self, name)!r}")
        for name in ("accel_time", "filter_tau"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise ParameterError(f"reference.{name} must be finite and > 0, got {v!r}")
        for name in ("cruise_time", "start", "yaw_time"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise ParameterError(f"reference.{name} must be finite and >= 0, got {v!r}")

    @property
    def distance(self) -> float:
        """Distance covered by the unfiltered profile (m)."""
        return self.speed * (self.accel_time + self.cruise_time)

    def at(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``q_r, q_r', q_r''`` at ``t``; shapes ``(3,)`` for a scalar, ``(n, 3)`` else."""
        tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
        tau = self.filter_tau
        slope = self.speed / self.accel_time
        t0 = self.start
        ta = self.accel_time
        tc = self.cruise_time
        # velocity = slope * (r(t-t0) - r(t-t0-ta) - r(t-t0-ta-tc) + r(t-t0-2ta-tc)), r: ramp
        knots = ((t0, 1.0), (t0 + ta, -1.0), (t0 + ta + tc, -1.0), (t0 + 2 * ta + tc, 1.0))
        q = np.zeros((tt.size, 3))
        qd = np.zeros((tt.size, 3))
        qdd = np.zeros((tt.size, 3))
        for tk, sign in knots:
            q[:, 0] += sign * slope * _filtered_polynomial(tt - tk, tau, 2)
            qd[:, 0] += sign * slope * _filtered_polynomial(tt - tk, tau, 1)
            qdd[:, 0] += sign * slope * _filtered_polynomial(tt - tk, tau, 0)
        ts = tt - self.yaw_time
        q[:, 2] = self.yaw_step * _filtered_polynomial(ts, tau, 0)
        qd[:, 2] = self.yaw_step * _filtered_polynomial(ts, tau, -1)
        qdd[:, 2] = self.yaw_step * _filtered_polynomial(ts, tau, -2)
        if np.ndim(t) == 0:
            return q[0], qd[0], qdd[0]
        return q, qd, qdd

    def samples(self, dt: float, n: int) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Yield ``(q_r, q_r', q_r'')`` at ``t_k = k dt`` for ``k = 0 .. n-1``."""
        if not math.isfinite(dt) or dt <= 0:
            raise ParameterError(f"dt must be finite and > 0 s, got {dt!r}")
        q, qd, qdd = self.at(np.arange(n) * dt)
        for k in range(n):
            yield q[k], qd[k], qdd[k]
