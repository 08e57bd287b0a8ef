r"""Extended Kalman filter on the mass-augmented state (docs/model.md §5.3).

filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter` has a linear ``predict``
(``x = F x + B u``); its documentation says to override ``predict_x`` or ``predict`` when
the state must be propagated by a nonlinear model. :class:`RK4ExtendedKalmanFilter` does so:
its ``predict`` is the compiled kernel :func:`ekf_predict`. The measurement update is
filterpy's own ``update``.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from estimators.augmented import DIM_Y, augmented_rk4_with_jacobian, measure, measure_jacobian
from estimators.base import Estimate
from estimators.guard import CovarianceError, state_is_finite
from estimators.kalman import AugmentedKalmanFilter, KalmanOptions
from estimators.layouts import DIM_Z
from estimators.registry import register
from plant._jit import jit


@jit
def ekf_predict(x, P, u, pa, dt, Q):
    """EKF time update (§5.3): ``x⁻ = RK4(x, u)``, ``P⁻ = Phi P Phiᵀ + Q``.

    Parameters
    ----------
    x : ndarray, shape (7,)
        Posterior mean at ``t_{k-1}``.
    P : ndarray, shape (7, 7)
        Its covariance.
    u : ndarray, shape (2,)
        ``u_{k-1}``, held over the step.
    pa : ndarray, shape (12,)
        :func:`estimators.augmented.augmented_params`.
    dt : float
        Step (s).
    Q : ndarray, shape (7, 7)
        Process noise.

    Returns
    -------
    x_prior : ndarray, shape (7,)
    P_prior : ndarray, shape (7, 7)
    Phi : ndarray, shape (7, 7)
        The step's Jacobian at ``x``
        (:func:`~estimators.augmented.augmented_rk4_with_jacobian`).
    """
    xn, Phi = augmented_rk4_with_jacobian(x, u, pa, dt)
    Pn = Phi @ P @ Phi.T + Q
    return xn, Pn, Phi


class RK4ExtendedKalmanFilter(ExtendedKalmanFilter):
    r"""filterpy's EKF with the nonlinear time update of §5.3 (an override of ``predict``).

    .. math::

        z^-_k = \mathrm{RK4}(z_{k-1}, u_{k-1}), \qquad
        P^-_k = \Phi_k P_{k-1} \Phi_k^T + Q, \qquad
        \Phi_k = \partial\, \mathrm{RK4} / \partial z \,(z_{k-1}),

    computed by :func:`ekf_predict`. As filterpy's ``predict`` it leaves the prior in ``x``
    and ``P`` and in ``x_prior`` and ``P_prior``, and the step's Jacobian in ``F``.

    Parameters
    ----------
    dim_x, dim_z : int
        As for filterpy's class.
    pa : ndarray, shape (12,)
        :func:`estimators.augmented.augmented_params`.
    dt : float
        Step of every ``predict`` (s).
    """

    def __init__(self, dim_x: int, dim_z: int, pa: np.ndarray, dt: float) -> None:
        super().__init__(dim_x=dim_x, dim_z=dim_z)
        self.pa = pa
        self.dt = dt

    def predict(self, u: np.ndarray = 0) -> None:  # type: ignore[assignment]
        """Propagate ``x`` and ``P`` over ``dt`` with the input ``u`` (2,) held."""
        x, P, Phi = ekf_predict(self.x, self.P, u, self.pa, self.dt, self.Q)
        self.x = x
        self.P = P
        self.F = Phi
        # filterpy keeps copies of x and P as the prior; no copy is needed here since x and P
        # are new arrays that nothing writes into: filterpy's update and the covariance guard
        # bind new arrays to x and P
        self.x_prior = x
        self.P_prior = P


@register
class EKF(AugmentedKalmanFilter):
    r"""Joint state-and-mass EKF by state augmentation, ``z = [X; M]`` (docs/model.md §5.3).

    An extended Kalman filter [1]_ on filterpy's class [2]_ with the nonlinear time update of
    :class:`RK4ExtendedKalmanFilter`:

    .. math::

        z^-_k = \mathrm{RK4}(z_{k-1}, u_{k-1}), \qquad
        P^-_k = \Phi_k P_{k-1} \Phi_k^T + Q,

    with :math:`\Phi_k` the exact Jacobian of the RK4 step (analytic, chain rule through the
    stages; see :mod:`estimators.augmented`). The measurement update is filterpy's own
    ``update(y, HJacobian, Hx)`` (Joseph form) with the compiled callbacks
    :math:`h(z) = z_{0:3}` (:func:`~estimators.augmented.measure`) and :math:`H = [I_3, 0]`
    (:func:`~estimators.augmented.measure_jacobian`). A missing (NaN) sample skips the update:
    the estimate is the prediction. After each step the covariance guard
    (:func:`~estimators.guard.finish_step`) clips the mass mean into
    ``[mass_min, mass_max]``, symmetrises ``P`` and checks it (finite and
    Cholesky-factorisable), otherwise :class:`estimators.guard.CovarianceError` is raised.

    Cost (``docs/performance.md``): filterpy's ``update`` is most of the compiled step; the
    rest is two compiled calls and the :class:`~estimators.base.Estimate`. Tuning in
    ``docs/tuning.md``.

    Parameters
    ----------
    setup : EstimatorSetup
        Robot parameters, sample time, initial mass guess, noise power (§5).
    **options
        See the Options section.

    References
    ----------
    .. [1] D. Simon, *Optimal State Estimation: Kalman, H∞, and Nonlinear Approaches*,
       Wiley, 2006, ch. 13.
    .. [2] R. Labbe, FilterPy, ``filterpy.kalman.ExtendedKalmanFilter``,
       https://filterpy.readthedocs.io
    """

    name: ClassVar[str] = "ekf"
    summary: ClassVar[str] = "extended Kalman filter on [X; M] (§5.3), RK4 model, exact Jacobian"
    Options: ClassVar[type[KalmanOptions]] = KalmanOptions

    def _make_filter(self) -> RK4ExtendedKalmanFilter:
        kf = RK4ExtendedKalmanFilter(dim_x=DIM_Z, dim_z=DIM_Y, pa=self._pa, dt=self._dt)
        kf.x = np.zeros(DIM_Z)
        kf.Q = self.Q.copy()
        kf.R = self.R.copy()
        return kf

    def update(self, t: float, y: np.ndarray, u_prev: np.ndarray) -> Estimate:
        """Predict over ``[t - dt, t]`` with ``u_{k-1}``, then fold in ``y_k`` if usable."""
        y, ok = self._measurement(y)
        kf = self._kf
        kf.predict(np.asarray(u_prev, dtype=np.float64))
        if ok:
            if not state_is_finite(kf.x, kf.P):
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
