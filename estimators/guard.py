"""The covariance guard of the Kalman filters, run after every step (docs/model.md §5.3).

:func:`finish_step` (compiled) clips the mass mean into the admissible range, symmetrises
``P`` and checks that ``x`` and ``P`` are finite and ``P`` positive definite (Cholesky);
:func:`covariance_error` turns a failure into the :class:`CovarianceError` the filter raises.
:func:`state_is_finite` checks a prediction before it is updated.
"""

from __future__ import annotations

import math

import numpy as np

from estimators.layouts import MASS, N_X
from plant._jit import jit
from plant.errors import EstimatorFailure

__all__ = ["CovarianceError", "covariance_error", "finish_step", "state_is_finite"]


class CovarianceError(EstimatorFailure):
    """The filter's covariance or state stopped being finite / symmetric positive definite.

    An :class:`plant.errors.EstimatorFailure` (so an ``ArithmeticError``): the runner records
    the run's status as ``error`` with this message.
    """


@jit
def state_is_finite(x, P):
    """True when every entry of the state ``x`` (1-D) and of the covariance ``P`` is finite."""
    return np.all(np.isfinite(x)) and np.all(np.isfinite(P))


@jit
def finish_step(x, P, lo, hi):
    """End of a filter step (§5.3): clip the mass mean, check and symmetrise ``P``.

    The mass mean ``x[MASS]`` is clipped into ``[lo, hi]`` when it is finite; then ``x`` and
    ``P`` must be finite and ``P_s = (P + Pᵀ) / 2`` must be positive definite, which is
    checked by a Cholesky factorisation (``numpy.linalg.cholesky``; its
    ``numpy.linalg.LinAlgError`` is not caught here).

    Parameters
    ----------
    x : ndarray, shape (7,)
        State estimate after the update (or the prediction alone).
    P : ndarray, shape (7, 7)
        Its covariance.
    lo, hi : float
        Admissible mass range of §1.

    Returns
    -------
    code : int
        0 when all is well, 1 if the clipped ``x`` has a non-finite entry, 2 if ``P`` has one
        (the Cholesky check is then skipped).
    x_clipped : ndarray, shape (7,)
        A copy of ``x`` with the mass clipped.
    P_sym : ndarray, shape (7, 7)
        ``(P + Pᵀ) / 2``.
    P_copy : ndarray, shape (7, 7)
        A copy of ``P_sym`` (for the :class:`~estimators.base.Estimate`).
    state : ndarray, shape (6,)
        A copy of ``x_clipped[:6]``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``code`` would be 0 but ``P_sym`` is not positive definite.
    """
    xo = x.copy()
    m = xo[MASS]
    if math.isfinite(m):
        xo[MASS] = min(max(m, lo), hi)
    Ps = 0.5 * (P + P.T)
    code = 0
    if not np.all(np.isfinite(xo)):
        code = 1
    elif not np.all(np.isfinite(P)):
        code = 2
    else:
        np.linalg.cholesky(Ps)
    return code, xo, Ps, Ps.copy(), xo[:N_X].copy()


def covariance_error(code: int, x: np.ndarray, P: np.ndarray, who: str,
                     t: float) -> CovarianceError:
    """The :class:`CovarianceError` of a failed :func:`finish_step` (§5.3).

    Parameters
    ----------
    code : int
        :func:`finish_step`'s code: 1 non-finite state, 2 non-finite covariance, any other value
        a failed Cholesky factorisation of the symmetrised ``P``.
    x : ndarray, shape (7,)
        The (clipped) state estimate.
    P : ndarray, shape (7, 7)
        The covariance, symmetrised or not.
    who : str
        Filter name for the message.
    t : float
        Time of the step (s), for the message.

    Returns
    -------
    CovarianceError
        To be raised by the caller.
    """
    if code == 1:
        return CovarianceError(f"{who}: non-finite state estimate at t = {t:.4f} s: {x}")
    if code == 2:
        return CovarianceError(f"{who}: non-finite covariance at t = {t:.4f} s")
    P = np.asarray(P, dtype=np.float64)
    eig = np.linalg.eigvalsh(0.5 * (P + P.T))
    return CovarianceError(
        f"{who}: covariance is not positive definite at t = {t:.4f} s "
        f"(Cholesky failed; smallest eigenvalue {eig[0]:.3e}): the filter diverged or "
        f"is mistuned"
    )
