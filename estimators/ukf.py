"""Unscented Kalman filter on the mass-augmented state (model.md §5.3).

The filter is :class:`filterpy.kalman.UnscentedKalmanFilter` with Merwe scaled sigma points.
Its per-sample cost is mostly filterpy's Python loops over the 15 sigma points, so the filter
is given compiled versions of the hooks filterpy documents, each computing what filterpy's
default computes (same formulas, same order of operations):

- the sigma points: :class:`CompiledSigmaPoints`, a
  :class:`filterpy.kalman.MerweScaledSigmaPoints` whose ``sigma_points`` is the compiled
  :func:`merwe_sigma_points` (Cholesky square root, filterpy's weights ``Wm``, ``Wc``);
- the process sigmas: :meth:`CompiledUnscentedKalmanFilter.compute_process_sigmas` passes all
  points through the RK4 step in one compiled call
  (:func:`estimators.augmented.ukf_fx_sigmas`);
- the unscented transform: :func:`compiled_unscented_transform`, given to filterpy's
  ``predict`` and ``update`` as ``UT`` (kernel :func:`ut_kernel`);
- the cross-covariance: :meth:`CompiledUnscentedKalmanFilter.cross_variance`
  (kernel :func:`cross_variance_kernel`);
- the inverse of the innovation covariance: filterpy's ``inv`` attribute, set to
  :func:`inverse_kernel`.

Everything else (the order of the steps, the measurement sigmas, the gain, the posterior) is
filterpy's own code. The kernels are compiled by :func:`plant._jit.jit`; under
``TWSBR_PURE_PYTHON=1`` (and in the benchmark's pure-Python reference) they are plain Python
with the same numpy operations as filterpy's defaults.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from filterpy.kalman import unscented_transform as filterpy_unscented_transform

from estimators.augmented import (
    DIM_Z,
    AugmentedKalmanFilter,
    CovarianceError,
    KalmanOptions,
    measure,
    ukf_fx,
    ukf_fx_sigmas,
)
from estimators.base import Estimate
from estimators.options import option
from estimators.registry import register
from plant._jit import jit
from plant.errors import OptionError


# --------------------------------------------------------------------------------------------
# compiled filterpy hooks
# --------------------------------------------------------------------------------------------
@jit
def merwe_sigma_points(x, P, scale):
    """Merwe scaled sigma points of ``(x, P)`` (§5.3).

    Implements filterpy's ``MerweScaledSigmaPoints.sigma_points`` with its default square
    root: ``U = chol((λ + n) P)`` upper triangular (``scipy.linalg.cholesky``); ``χ_0 = x``,
    ``χ_{k+1} = x + U[k]``, ``χ_{n+k+1} = x - U[k]``. ``U`` is obtained as the transpose of
    the lower factor of ``numpy.linalg.cholesky(Aᵀ)``, ``A = (λ + n) P``: that factorisation
    reads the upper triangle of ``A``, as scipy's does, which matters when the predicted ``P``
    is symmetric only to round-off.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Mean.
    P : ndarray, shape (n, n)
        Covariance.
    scale : float
        ``λ + n = α² (n + κ)``, computed as filterpy does.

    Returns
    -------
    ndarray, shape (2 n + 1, n)
        The sigma points, one per row.

    Raises
    ------
    ValueError
        If the shapes do not agree, or ``P`` has a non-finite entry (as
        ``scipy.linalg.cholesky``).
    numpy.linalg.LinAlgError
        If ``(λ + n) P`` is not positive definite.
    """
    n = x.shape[0]
    if P.shape[0] != n or P.shape[1] != n:
        raise ValueError("sigma points: P must be n x n with n = size(x)")
    A = scale * P
    if not np.all(np.isfinite(A)):
        raise ValueError("array must not contain infs or NaNs")
    L = np.linalg.cholesky(A.T)  # L[:, k] is row k of scipy's upper factor of A
    sigmas = np.empty((2 * n + 1, n))
    sigmas[0] = x
    for k in range(n):
        sigmas[k + 1] = x + L[:, k]
        sigmas[n + k + 1] = x - L[:, k]
    return sigmas


@jit
def ut_kernel(sigmas, Wm, Wc, noise_cov):
    """Unscented transform of ``sigmas`` (§5.3): weighted mean and covariance plus noise.

    Implements filterpy's ``unscented_transform`` with the default mean and residual:
    ``x = Wm · χ``, ``P = Yᵀ diag(Wc) Y + noise_cov`` with ``Y = χ - x``.

    Parameters
    ----------
    sigmas : ndarray, shape (n_sigma, n)
        Transformed sigma points, one per row.
    Wm, Wc : ndarray, shape (n_sigma,)
        Mean and covariance weights.
    noise_cov : ndarray, shape (n, n)
        ``Q`` (predict) or ``R`` (update).

    Returns
    -------
    x : ndarray, shape (n,)
    P : ndarray, shape (n, n)
    """
    x = np.dot(Wm, sigmas)
    y = sigmas - x
    P = np.dot(y.T, np.dot(np.diag(Wc), y))
    P += noise_cov
    return x, P


@jit
def cross_variance_kernel(x, z, sigmas_f, sigmas_h, Wc):
    """Cross-covariance ``P_xz = Σ_i Wc_i (χ_i - x)(γ_i - z)ᵀ`` of the UKF update (§5.3).

    Implements filterpy's ``UnscentedKalmanFilter.cross_variance`` with the default
    residuals (the same sum, in the same order).

    Parameters
    ----------
    x : ndarray, shape (n,)
        Predicted mean.
    z : ndarray, shape (m,)
        Predicted measurement.
    sigmas_f : ndarray, shape (n_sigma, n)
        Process sigma points.
    sigmas_h : ndarray, shape (n_sigma, m)
        Measurement sigma points.
    Wc : ndarray, shape (n_sigma,)
        Covariance weights.

    Returns
    -------
    ndarray, shape (n, m)
    """
    Pxz = np.zeros((sigmas_f.shape[1], sigmas_h.shape[1]))
    for i in range(sigmas_f.shape[0]):
        Pxz += Wc[i] * np.outer(sigmas_f[i] - x, sigmas_h[i] - z)
    return Pxz


@jit
def inverse_kernel(S):
    """Inverse of the innovation covariance ``S`` (filterpy's ``inv`` hook, §5.3).

    ``numpy.linalg.solve(S, I)``: LAPACK ``gesv`` with the identity, the algorithm of
    ``numpy.linalg.inv`` (filterpy's default), so the result is the same.
    """
    return np.linalg.solve(S, np.eye(S.shape[0]))


def compiled_unscented_transform(sigmas: np.ndarray, Wm: np.ndarray, Wc: np.ndarray,
                                 noise_cov: np.ndarray | None = None, mean_fn: Any = None,
                                 residual_fn: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """The ``UT`` hook of filterpy: :func:`ut_kernel` for the default mean and residual (§5.3).

    Same signature as :func:`filterpy.kalman.unscented_transform`; a custom ``mean_fn`` or
    ``residual_fn``, or no ``noise_cov``, falls back to filterpy's own function.
    """
    if (mean_fn is None and (residual_fn is None or residual_fn is np.subtract)
            and noise_cov is not None):
        return ut_kernel(sigmas, Wm, Wc, noise_cov)
    return filterpy_unscented_transform(sigmas, Wm, Wc, noise_cov, mean_fn, residual_fn)


class CompiledSigmaPoints(MerweScaledSigmaPoints):
    """:class:`filterpy.kalman.MerweScaledSigmaPoints` with a compiled ``sigma_points`` (§5.3).

    Same parameters and weights (``Wm``, ``Wc`` from filterpy's ``_compute_weights``); the
    points are :func:`merwe_sigma_points` with the Cholesky square root, which is filterpy's
    default (``sqrt_method=None``, ``subtract=None``).
    """

    def __init__(self, n: int, alpha: float, beta: float, kappa: float) -> None:
        super().__init__(n, alpha, beta, kappa)
        lambda_ = self.alpha**2 * (n + self.kappa) - n  # as in filterpy's sigma_points
        self._scale = float(lambda_ + n)

    def sigma_points(self, x: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Sigma points of mean ``x`` (n,) and covariance ``P`` (n, n), shape (2n + 1, n)."""
        return merwe_sigma_points(x, P, self._scale)


class CompiledUnscentedKalmanFilter(UnscentedKalmanFilter):
    """:class:`filterpy.kalman.UnscentedKalmanFilter` with compiled hooks (§5.3).

    Overrides two of filterpy's methods with compiled equivalents and sets its ``inv``:

    - :meth:`compute_process_sigmas`: the sigma points of ``(x, P)`` through ``fx_sigmas``
      (``fx`` applied to every row in one call) instead of one ``fx`` call per point;
    - :meth:`cross_variance`: :func:`cross_variance_kernel`;
    - ``inv``: :func:`inverse_kernel`.

    Pass :func:`compiled_unscented_transform` as ``UT`` to ``predict`` and ``update``.

    Parameters
    ----------
    dim_x, dim_z, dt, hx, fx, points
        As for filterpy's class.
    fx_sigmas : callable ``(sigmas, dt, **fx_args)``
        ``fx`` applied to every row of ``sigmas``; used when ``predict`` is called without
        an ``fx`` of its own.
    """

    def __init__(self, dim_x: int, dim_z: int, dt: float, hx: Any, fx: Any, points: Any,
                 fx_sigmas: Any) -> None:
        super().__init__(dim_x=dim_x, dim_z=dim_z, dt=dt, hx=hx, fx=fx, points=points)
        self.fx_sigmas = fx_sigmas
        self.inv = inverse_kernel

    def compute_process_sigmas(self, dt: float, fx: Any = None, **fx_args: Any) -> None:
        """``sigmas_f``: the sigma points of ``(x, P)`` through the process model."""
        if fx is not None and fx is not self.fx:
            super().compute_process_sigmas(dt, fx, **fx_args)
            return
        sigmas = self.points_fn.sigma_points(self.x, self.P)
        self.sigmas_f = self.fx_sigmas(sigmas, dt, **fx_args)

    def cross_variance(self, x: np.ndarray, z: np.ndarray, sigmas_f: np.ndarray,
                       sigmas_h: np.ndarray) -> np.ndarray:
        """Cross-covariance of the state ``x`` and the measurement ``z``, shape (dim_x, dim_z)."""
        if self.residual_x is not np.subtract or self.residual_z is not np.subtract:
            return super().cross_variance(x, z, sigmas_f, sigmas_h)
        return cross_variance_kernel(x, z, sigmas_f, sigmas_h, self.Wc)


# --------------------------------------------------------------------------------------------
# the estimator
# --------------------------------------------------------------------------------------------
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
    r"""Joint state-and-mass UKF by state augmentation, ``z = [X; M]`` (§5.3).

    Built on :class:`filterpy.kalman.UnscentedKalmanFilter` with
    ``MerweScaledSigmaPoints(7, alpha, beta, kappa)`` (:class:`CompiledUnscentedKalmanFilter`
    and :class:`CompiledSigmaPoints`: filterpy's classes with compiled hooks, see the module
    docstring). The process model of every sigma point is one RK4 step of §2 with
    ``u_{k-1}`` held and the mass constant (:func:`estimators.augmented.ukf_fx`, all points in
    one call by :func:`estimators.augmented.ukf_fx_sigmas`, ``u`` passed through filterpy's
    ``fx_args``); the measurement model is ``h(z) = z[0:3]``
    (:func:`estimators.augmented.measure`, compiled). ``Q`` is added to the predicted
    covariance by the unscented transform.

    A missing (NaN) sample skips the update: the estimate is the prediction. After each step
    the mass mean is clipped into ``[mass_min, mass_max]`` (sigma points outside the range
    see the model at the clipped mass) and ``P`` is symmetrised and checked; a failed
    Cholesky factorisation of the sigma points (``numpy.linalg.LinAlgError``), a non-finite
    value or a non-positive-definite ``P`` raise :class:`estimators.augmented.CovarianceError`.

    Options: those of the EKF (``docs/tuning.md``) plus the sigma-point parameters.
    """

    name: ClassVar[str] = "ukf"
    summary: ClassVar[str] = "unscented Kalman filter on [X; M] (§5.3), Merwe scaled sigma points"
    Options: ClassVar[type[UKFOptions]] = UKFOptions
    opts: UKFOptions

    def _make_filter(self) -> UnscentedKalmanFilter:
        o = self.opts
        points = CompiledSigmaPoints(DIM_Z, alpha=o.alpha, beta=o.beta, kappa=o.kappa)
        kf = CompiledUnscentedKalmanFilter(dim_x=DIM_Z, dim_z=3, dt=self.setup.dt, hx=measure,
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
