r"""Linear stability of the closed loop at upright rest (docs/model.md §4, §8 ``ctrl_pole_max_re``).

The controller of §4 gets the exact state and mass and a reference at rest
(``q_r = q_r' = q_r'' = 0``); the plant is :func:`plant.kernels.plant_rhs` without
disturbance. Its Jacobian at the upright rest ``X = 0``,

.. math::

    A_{cl} = \frac{\partial}{\partial X}\, f\bigl(X, u(X, M), M\bigr)\Big|_{X=0},

is taken by :func:`plant.numdiff.jacobian`; the largest real part of its eigenvalues says
whether the loop is locally stable (< 0) and how fast it leaves rest otherwise. The paper's
isotropic gains leave the unactuated pitch/forward direction at about +1.39 /s for every λ;
the LQR gains put every pole in the left half-plane.
"""

from __future__ import annotations

import numpy as np

from benchmarks.controller import TrackingController
from plant.kernels import plant_rhs
from plant.numdiff import jacobian

#: First step of the differences. The law is smooth at rest (the torques are far from their
#: saturation), so a small step and the second-order formula are exact to round-off.
STEP = 1e-6
ORDER = 2


def closed_loop_jacobian(controller: TrackingController, mass: float) -> np.ndarray:
    """Jacobian ``A_cl`` (6 x 6) of ``X -> X'`` in closed loop at upright rest (§4).

    Parameters
    ----------
    controller : TrackingController
        The controller; its robot parameters are those of the plant.
    mass : float
        Body mass ``M`` (kg), both true and given to the controller.

    Returns
    -------
    ndarray, shape (6, 6)
    """
    p = controller.params.as_array()
    zero3, dist = np.zeros(3), np.zeros((3, 3))
    mass = float(mass)

    def rhs(X: np.ndarray) -> np.ndarray:
        u = controller(X, mass, zero3, zero3, zero3)
        return np.asarray(plant_rhs(X, u, mass, p, dist, 0.0))

    return jacobian(rhs, np.zeros(6), step=STEP, order=ORDER)


def closed_loop_eigenvalues(controller: TrackingController, mass: float) -> np.ndarray:
    """Eigenvalues of :func:`closed_loop_jacobian`, sorted by decreasing real part (1/s).

    Returns
    -------
    ndarray of complex, shape (6,)
    """
    ev = np.linalg.eigvals(closed_loop_jacobian(controller, mass))
    return ev[np.argsort(-ev.real, kind="stable")]
