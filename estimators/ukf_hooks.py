"""Compiled versions of the hooks filterpy's UnscentedKalmanFilter documents (docs/model.md §5.3).

The per-sample cost of :class:`filterpy.kalman.UnscentedKalmanFilter` is mostly its Python
loops over the 15 sigma points, so the UKF is given compiled versions of the hooks filterpy
documents, each computing what filterpy's default computes (same formulas, same order of
operations):

- the process model of one sigma point, :func:`ukf_fx` (filterpy's ``fx(x, dt, **fx_args)``),
  and of all of them in one call, :func:`ukf_fx_sigmas`;
- the sigma points: :class:`CompiledSigmaPoints`, a
  :class:`filterpy.kalman.MerweScaledSigmaPoints` (the ``points`` constructor argument)
  whose ``sigma_points`` is the compiled :func:`merwe_sigma_points` (Cholesky square root,
  filterpy's weights ``Wm``, ``Wc``);
- the process sigmas: :meth:`CompiledUnscentedKalmanFilter.compute_process_sigmas`, an
  override of that public method, passes all points through :func:`ukf_fx_sigmas` at once;
- the unscented transform: :func:`compiled_unscented_transform`, given to filterpy's
  ``predict`` and ``update`` as their documented ``UT`` argument (kernel :func:`ut_kernel`);
- the cross-covariance: :meth:`CompiledUnscentedKalmanFilter.cross_variance`, an override of
  that public method (kernel :func:`cross_variance_kernel`);
- the inverse of the innovation covariance: filterpy's documented ``inv`` attribute, set to
  :func:`inverse_kernel`.

Everything else (the order of the steps, the measurement sigmas, the gain, the posterior) is
filterpy's own code. The kernels are compiled by :func:`plant._jit.jit`; under
``TWSBR_PURE_PYTHON=1`` (and in the benchmark's pure-Python reference) they are plain Python
with the same numpy operations as filterpy's defaults.

References
----------
.. [1] R. Labbe, FilterPy, ``filterpy.kalman.UnscentedKalmanFilter`` and
   ``MerweScaledSigmaPoints``, https://filterpy.readthedocs.io
"""

from __future__ import annotations

from typing import Any

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from filterpy.kalman import unscented_transform as filterpy_unscented_transform

from estimators.augmented import augmented_rk4
from plant._jit import jit

__all__ = ["CompiledSigmaPoints", "CompiledUnscentedKalmanFilter", "compiled_unscented_transform",
           "cross_variance_kernel", "inverse_kernel", "merwe_sigma_points", "ukf_fx",
           "ukf_fx_sigmas", "ut_kernel"]


@jit
def ukf_fx(z, dt, u, pa):
    """UKF process model with filterpy's signature ``fx(x, dt, **fx_args)`` (§5.3)."""
    return augmented_rk4(z, u, pa, dt)


@jit
def ukf_fx_sigmas(sigmas, dt, u, pa):
    """:func:`ukf_fx` applied to every sigma point in one call (§5.3).

    The work of filterpy's ``UnscentedKalmanFilter.compute_process_sigmas`` loop
    (``sigmas_f[i] = fx(sigmas[i], dt, **fx_args)``), with the same RK4 step per row.

    Parameters
    ----------
    sigmas : ndarray, shape (n_sigma, 7)
        Sigma points of ``z = [X; M]`` at ``t_{k-1}``, one per row.
    dt : float
        Step (s).
    u : ndarray, shape (2,)
        ``u_{k-1}``, held over the step.
    pa : ndarray, shape (12,)
        :func:`estimators.augmented.augmented_params`.

    Returns
    -------
    ndarray, shape (n_sigma, 7)
        ``augmented_rk4(sigmas[i], u, pa, dt)`` in row ``i``.
    """
    out = np.empty((sigmas.shape[0], sigmas.shape[1]))
    for i in range(sigmas.shape[0]):
        out[i] = augmented_rk4(sigmas[i], u, pa, dt)
    return out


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
