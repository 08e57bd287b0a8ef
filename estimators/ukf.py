"""Unscented Kalman filter on the mass-augmented state (model.md §5.3)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from estimators.augmented import (
    DIM_Z,
    KALMAN_OPTIONS,
    AugmentedKalmanFilter,
    CovarianceError,
    measure,
    ukf_fx,
)
from estimators.base import Estimate, EstimatorSetup
from estimators.registry import register


@register
class UKF(AugmentedKalmanFilter):
    r"""Joint state-and-mass UKF by state augmentation, ``z = [X; M]`` (§5.3).

    Built on :class:`filterpy.kalman.UnscentedKalmanFilter` with
    ``MerweScaledSigmaPoints(7, alpha, beta, kappa)``. The process model of every sigma point
    is one RK4 step of §2 with ``u_{k-1}`` held and the mass constant
    (:func:`estimators.augmented.ukf_fx`, compiled, ``u`` passed through filterpy's
    ``fx_args``); the measurement model is ``h(z) = z[0:3]``
    (:func:`estimators.augmented.measure`, compiled). ``Q`` is added to the predicted
    covariance by filterpy's unscented transform.

    A missing (NaN) sample skips the update: the estimate is the prediction. After each step
    the mass mean is clipped into ``[mass_min, mass_max]`` (sigma points outside the range
    see the model at the clipped mass) and ``P`` is symmetrised and checked; a failed
    Cholesky factorisation of the sigma points (``numpy.linalg.LinAlgError``), a non-finite
    value or a non-positive-definite ``P`` raise :class:`estimators.augmented.CovarianceError`.

    Options: those of the EKF (``docs/tuning.md``) plus the sigma-point parameters
    ``alpha`` (0.1), ``beta`` (2), ``kappa`` (0).
    """

    name: ClassVar[str] = "ukf"
    summary: ClassVar[str] = "unscented Kalman filter on [X; M] (§5.3), Merwe scaled sigma points"
    OPTIONS: ClassVar[dict[str, Any]] = {**KALMAN_OPTIONS, "alpha": 0.1, "beta": 2.0,
                                         "kappa": 0.0}

    def __init__(self, setup: EstimatorSetup, **options: Any) -> None:
        self._sigma: tuple[float, float, float] | None = None
        super().__init__(setup, **options)

    def _sigma_params(self) -> tuple[float, float, float]:
        if self._sigma is None:
            alpha = self._option_float("alpha", 0.0)
            beta = self._option_float("beta", 0.0, strict=False)
            kappa = self._option_float("kappa")
            if DIM_Z + kappa <= 0:
                raise ValueError(
                    f"option 'kappa' of estimator {self.name!r} must be > {-DIM_Z}, "
                    f"got {kappa!r}"
                )
            self._sigma = (alpha, beta, kappa)
        return self._sigma

    def _make_filter(self) -> UnscentedKalmanFilter:
        alpha, beta, kappa = self._sigma_params()
        points = MerweScaledSigmaPoints(DIM_Z, alpha=alpha, beta=beta, kappa=kappa)
        kf = UnscentedKalmanFilter(dim_x=DIM_Z, dim_z=3, dt=self.setup.dt, hx=measure,
                                   fx=ukf_fx, points=points)
        kf.Q = self.Q.copy()
        kf.R = self.R.copy()
        return kf

    def update(self, t: float, y: np.ndarray, u_prev: np.ndarray) -> Estimate:
        """Unscented predict over ``[t - dt, t]`` with ``u_{k-1}``, then update with ``y_k``."""
        y, ok = self._measurement(y)
        kf = self._kf
        u = np.asarray(u_prev, dtype=np.float64)
        try:
            kf.predict(u=u, pa=self._pa)
            if ok:
                kf.update(y)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise CovarianceError(
                f"{self.name}: sigma points or innovation covariance failed at t = {t:.4f} s "
                f"({type(exc).__name__}: {exc}): the covariance is not positive definite or "
                f"not finite"
            ) from exc
        return self._finish(t)
