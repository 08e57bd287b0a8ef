"""Unscented Kalman filter on the mass-augmented state (docs/model.md §5.3).

filterpy's :class:`~filterpy.kalman.UnscentedKalmanFilter` with Merwe scaled sigma points,
run through the compiled hooks of :mod:`estimators.ukf_hooks`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from estimators.augmented import DIM_Y, measure
from estimators.base import Estimate
from estimators.guard import CovarianceError
from estimators.kalman import AugmentedKalmanFilter, KalmanOptions
from estimators.layouts import DIM_Z
from estimators.options import option
from estimators.registry import register
from estimators.ukf_hooks import (
    CompiledSigmaPoints,
    CompiledUnscentedKalmanFilter,
    compiled_unscented_transform,
    ukf_fx,
    ukf_fx_sigmas,
)
from plant.errors import OptionError


@dataclass(frozen=True, kw_only=True)
class UKFOptions(KalmanOptions):
    """Options of the UKF: those of the EKF, then the sigma-point parameters."""

    alpha: float = option(0.1, min=0.0, min_inclusive=False,
                          doc="Spread α of the Merwe scaled sigma points around the mean.")
    beta: float = option(2.0, min=0.0,
                         doc="Prior-knowledge parameter β of the weights (2: optimal if Gaussian).")
    kappa: float = option(0.0, min=-float(DIM_Z), min_inclusive=False,
                          doc="Secondary scaling κ; n + κ > 0 with n = 7 states.")

    def check_together(self, owner: str) -> None:
        """``λ + n = α² (n + κ)``, as filterpy computes it, must be > 0 (finite weights).

        With ``α² (n + κ)`` below the round-off of ``n`` filterpy's
        ``λ + n = (α² (n + κ) - n) + n`` is 0 and its weights divide by it.
        """
        lambda_ = self.alpha**2 * (DIM_Z + self.kappa) - DIM_Z  # as in filterpy
        if not lambda_ + DIM_Z > 0.0:
            raise OptionError(
                f"options 'alpha' and 'kappa' of estimator {owner!r} together give "
                f"λ + n = α² (n + κ) = {lambda_ + DIM_Z!r} in floating point, which must be > 0; "
                f"got alpha = {self.alpha!r}, kappa = {self.kappa!r}", key="alpha",
                value=self.alpha)


@register
class UKF(AugmentedKalmanFilter):
    r"""Joint state-and-mass UKF by state augmentation, ``z = [X; M]`` (docs/model.md §5.3).

    The unscented Kalman filter [1]_ [2]_ of filterpy [3]_ with
    ``MerweScaledSigmaPoints(7, alpha, beta, kappa)``: :math:`2n + 1 = 15` sigma points

    .. math::

        \chi_0 = \hat z, \quad
        \chi_{i} = \hat z + \big[\sqrt{(n + \lambda) P}\big]_i, \quad
        \chi_{n+i} = \hat z - \big[\sqrt{(n + \lambda) P}\big]_i, \qquad
        \lambda = \alpha^2 (n + \kappa) - n,

    with weights :math:`W^m_0 = \lambda / (n + \lambda)`,
    :math:`W^c_0 = W^m_0 + 1 - \alpha^2 + \beta`,
    :math:`W^m_i = W^c_i = 1 / (2 (n + \lambda))`. The process model of every sigma point is
    one RK4 step of §2 with ``u_{k-1}`` held and the mass constant
    (:func:`~estimators.ukf_hooks.ukf_fx`, all points in one call by
    :func:`~estimators.ukf_hooks.ukf_fx_sigmas`, ``u`` passed through filterpy's
    ``fx_args``); the measurement model is :math:`h(z) = z_{0:3}`
    (:func:`estimators.augmented.measure`, compiled). ``Q`` is added to the predicted
    covariance by the unscented transform. filterpy's classes run with compiled hooks
    (:class:`~estimators.ukf_hooks.CompiledUnscentedKalmanFilter`,
    :class:`~estimators.ukf_hooks.CompiledSigmaPoints`), same numbers.

    A missing (NaN) sample skips the update: the estimate is the prediction. After each step
    the mass mean is clipped into ``[mass_min, mass_max]`` (sigma points outside the range
    see the model at the clipped mass) and ``P`` is symmetrised and checked; a failed
    Cholesky factorisation of the sigma points (``numpy.linalg.LinAlgError``), a non-finite
    value or a non-positive-definite ``P`` raise :class:`estimators.guard.CovarianceError`.

    Parameters
    ----------
    setup : EstimatorSetup
        Robot parameters, sample time, initial mass guess, noise power (§5).
    **options
        See the Options section (tuning in ``docs/tuning.md``).

    References
    ----------
    .. [1] S. J. Julier, "The scaled unscented transformation", Proc. American Control
       Conference, 4555-4559, 2002.
    .. [2] E. A. Wan, R. van der Merwe, "The unscented Kalman filter for nonlinear
       estimation", Proc. IEEE AS-SPCC Symposium, 153-158, 2000.
    .. [3] R. Labbe, FilterPy, ``filterpy.kalman.UnscentedKalmanFilter``,
       https://filterpy.readthedocs.io
    """

    name: ClassVar[str] = "ukf"
    summary: ClassVar[str] = "unscented Kalman filter on [X; M] (§5.3), Merwe scaled sigma points"
    Options: ClassVar[type[UKFOptions]] = UKFOptions
    opts: UKFOptions

    def _make_filter(self) -> CompiledUnscentedKalmanFilter:
        o = self.opts
        points = CompiledSigmaPoints(DIM_Z, alpha=o.alpha, beta=o.beta, kappa=o.kappa)
        kf = CompiledUnscentedKalmanFilter(dim_x=DIM_Z, dim_z=DIM_Y, dt=self._dt, hx=measure,
                                           fx=ukf_fx, points=points, fx_sigmas=ukf_fx_sigmas)
        kf.Q = self.Q.copy()
        kf.R = self.R.copy()
        return kf

    def update(self, t: float, y: np.ndarray, u_prev: np.ndarray) -> Estimate:
        """Unscented predict over ``[t - dt, t]`` with ``u_{k-1}``, then update with ``y_k``."""
        y, ok = self._measurement(y)
        kf = self._kf
        u = np.asarray(u_prev, dtype=np.float64)
        try:
            kf.predict(UT=compiled_unscented_transform, u=u, pa=self._pa)
            if ok:
                kf.update(y, UT=compiled_unscented_transform)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise CovarianceError(
                f"{self.name}: sigma points or innovation covariance failed at t = {t:.4f} s "
                f"({type(exc).__name__}: {exc}): the covariance is not positive definite or "
                f"not finite"
            ) from exc
        return self._finish(t)
