r"""Numerical Jacobians for the tests and checks of the suite (one helper, scipy's algorithm).

:func:`jacobian` wraps :func:`scipy.differentiate.jacobian` (central finite differences of
adjustable order with Richardson-style step refinement) for the functions of this package,
which take and return one 1-D array at a time:

.. math::

    J_{ij} = \frac{\partial f_i}{\partial x_j}(x).

References
----------
.. [1] SciPy, ``scipy.differentiate.jacobian`` (SciPy >= 1.15).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.differentiate


def jacobian(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, *, step: float = 1e-3,
             order: int = 4, rtol: float | None = None) -> np.ndarray:
    """Jacobian ``df/dx`` (m x n) of ``fun: R^n -> R^m`` at ``x`` by central differences.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> y`` on 1-D float arrays; it must not change its argument.
    x : array_like, shape (n,)
        The point.
    step : float
        Initial (largest) step of the differences; scipy halves it until the estimate settles.
        Keep it below the distance to any kink of ``fun`` (a saturation, a clip).
    order : int
        Order of the central difference formula.
    rtol : float, optional
        Relative tolerance at which the refinement stops (scipy's default: sqrt(eps)).

    Returns
    -------
    ndarray, shape (m, n)
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"x must be 1-D, got shape {x.shape}")
    n = x.shape[0]

    def vectorised(xi: np.ndarray) -> np.ndarray:
        # scipy evaluates many points at once: xi has shape (n, ...), one point per column
        cols = xi.reshape(n, -1)
        out = np.stack([np.asarray(fun(cols[:, j].copy()), dtype=np.float64)
                        for j in range(cols.shape[1])], axis=-1)
        return out.reshape(out.shape[:1] + xi.shape[1:])

    tolerances = None if rtol is None else {"rtol": rtol}
    res = scipy.differentiate.jacobian(vectorised, x, initial_step=step, order=order,
                                       tolerances=tolerances)
    return np.asarray(res.df, dtype=np.float64)
