"""Extended Kalman filter on the mass-augmented state (model.md §5.3)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from estimators.augmented import (
    DIM_Z,
    AugmentedKalmanFilter,
    CovarianceError,
    KalmanOptions,
    ekf_predict,
    measure,
    measure_jacobian,
    state_is_finite,
)
from estimators.base import Estimate
from estimators.registry import register


@register
class EKF(AugmentedKalmanFilter):
    r"""Joint state-and-mass EKF by state augmentation, ``z = [X; M]`` (§5.3).

    Built on :class:`filterpy.kalman.ExtendedKalmanFilter`. Its ``predict`` is linear, so the
    time update is done here with the compiled kernel
    :func:`estimators.augmented.ekf_predict`:

    .. math::

        z^-_k = \mathrm{RK4}(z_{k-1}, u_{k-1}), \qquad
        P^-_k = \Phi_k P_{k-1} \Phi_k^T + Q,

    with ``Φ_k`` the exact Jacobian of the RK4 step (analytic, chain rule through the stages;
    see :mod:`estimators.augmented`). The measurement update is filterpy's own
    ``update(y, HJacobian, Hx)`` (Joseph form) with the compiled callbacks
    ``h(z) = z[0:3]`` (:func:`~estimators.augmented.measure`) and ``H = [I3, 0]``
    (:func:`~estimators.augmented.measure_jacobian`). A missing (NaN) sample skips the update:
    the estimate is the prediction. After each step the compiled
    :func:`~estimators.augmented.finish_step` clips the mass mean into
    ``[mass_min, mass_max]``, symmetrises ``P`` and checks it (finite and
    Cholesky-factorisable), otherwise :class:`estimators.augmented.CovarianceError` is raised.

    Cost (``docs/performance.md``): filterpy's ``update`` is most of the compiled step; the
    rest is two compiled calls and the :class:`~estimators.base.Estimate`. Tuning in
    ``docs/tuning.md``.
    """

    name: ClassVar[str] = "ekf"
    summary: ClassVar[str] = "extended Kalman filter on [X; M] (§5.3), RK4 model, exact Jacobian"
    Options: ClassVar[type[KalmanOptions]] = KalmanOptions

    def _make_filter(self) -> ExtendedKalmanFilter:
        kf = ExtendedKalmanFilter(dim_x=DIM_Z, dim_z=3)
        kf.x = np.zeros(DIM_Z)
        kf.Q = self.Q.copy()
        kf.R = self.R.copy()
        return kf

    def update(self, t: float, y: np.ndarray, u_prev: np.ndarray) -> Estimate:
        """Predict over ``[t - dt, t]`` with ``u_{k-1}``, then fold in ``y_k`` if usable."""
        y, ok = self._measurement(y)
        kf = self._kf
        u = np.asarray(u_prev, dtype=np.float64)
        x, P, Phi = ekf_predict(kf.x, kf.P, u, self._pa, self._dt, kf.Q)
        # no copies for the priors: filterpy's update and _finish bind new arrays to kf.x and
        # kf.P and never write into these ones
        kf.x = kf.x_prior = x
        kf.P = kf.P_prior = P
        kf.F = Phi
        if ok:
            if not state_is_finite(x, P):
                raise CovarianceError(
                    f"{self.name}: non-finite predicted state or covariance at t = {t:.4f} s"
                )
            try:
                kf.update(y, HJacobian=measure_jacobian, Hx=measure)
            except (np.linalg.LinAlgError, ValueError) as exc:
                raise CovarianceError(
                    f"{self.name}: innovation covariance could not be inverted at t = {t:.4f} s "
                    f"({type(exc).__name__}: {exc})"
                ) from exc
        return self._finish(t)
