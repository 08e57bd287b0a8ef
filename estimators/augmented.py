r"""Augmented-state process and measurement model of the EKF and UKF baselines (§5.3).

The augmented state is ``z = [X; M] = [x, psi, delta, x', psi', delta', M]`` (7,
:data:`estimators.layouts.AUG_STATE`). Its continuous model is §2 with zero disturbance (the
filters do not know ``d``) and a constant mass, ``M' = 0`` (the random walk lives in ``Q``
only):

.. math::

    \dot z = f(z, u) = [q';\ F(q, q', M_c) + G(q, M_c) u;\ 0],
    \qquad M_c = \mathrm{clip}(M, M_{min}, M_{max}).

The discrete process model is one classical RK4 step of ``f`` over ``dt`` with ``u_{k-1}``
held (§5.3), :func:`augmented_rk4`. Its 7×7 Jacobian :func:`augmented_rk4_jacobian` is the
exact derivative of that RK4 step, obtained by propagating the continuous Jacobian
``A = df/dz`` through the four stages with the chain rule (no finite differences):

.. math::

    K_1 = A(z), \quad K_2 = A(z_2)(I + \tfrac{dt}{2} K_1), \quad
    K_3 = A(z_3)(I + \tfrac{dt}{2} K_2), \quad K_4 = A(z_4)(I + dt\, K_3), \\
    \Phi = I + \tfrac{dt}{6}(K_1 + 2 K_2 + 2 K_3 + K_4),

where ``z_i`` are the stage arguments. ``A`` itself is analytic: the derivatives of
``F, G`` with respect to ``psi`` and the velocities are written out in :func:`fg_jacobian`
(derived by hand from §2), those with respect to ``M`` come from
:func:`plant.kernels.fg_dmass`. The measurement model is ``h(z) = z[0:3]``
(:func:`measure`, Jacobian :func:`measure_jacobian`); the discrete process noise is
:func:`process_noise`.

All kernels are numba-compatible and compiled by :func:`plant._jit.jit` (plain Python when
``TWSBR_PURE_PYTHON=1``). Their parameter argument ``pa`` is :func:`augmented_params`
(:data:`estimators.layouts.AUG_PARAMS`): the ten §1 parameters of
:meth:`plant.params.RobotParams.as_array` followed by the admissible mass range
``[mass_min, mass_max]`` (12 values).
"""

from __future__ import annotations

import numpy as np

from estimators.layouts import AUG_PARAMS, DIM_Z, MASS, PA_MASS_MAX, PA_MASS_MIN
from plant._jit import jit
from plant.kernels import fg, fg_dmass, inertias
from plant.params import D_, G_, L_, M_L, R_, RobotParams

__all__ = ["DIM_Z", "MASS", "augmented_params", "augmented_rhs", "augmented_rhs_jacobian",
           "augmented_rk4", "augmented_rk4_jacobian", "augmented_rk4_with_jacobian",
           "fg_jacobian", "measure", "measure_jacobian", "process_noise"]

#: Number of measured coordinates, ``y = [x, psi, delta]`` (§2).
DIM_Y = 3


def augmented_params(params: RobotParams) -> np.ndarray:
    """Pack the §1 parameters and the admissible mass range for the kernels of this module.

    Parameters
    ----------
    params : RobotParams
        Known robot parameters (§1).

    Returns
    -------
    ndarray, shape (12,)
        :data:`~estimators.layouts.AUG_PARAMS`:
        ``[m_w, R, D, J_w, K_w, m_l, J_l, K_l, l, g, mass_min, mass_max]``.
    """
    return AUG_PARAMS.pack(robot=params.as_array(), mass_min=float(params.mass_min),
                           mass_max=float(params.mass_max))


# --------------------------------------------------------------------------------------------
# compiled kernels
# --------------------------------------------------------------------------------------------
@jit
def fg_jacobian(psi, xd, psid, deltad, mass, p):
    """Analytic Jacobian of ``(f1, f2, f3, g11, g21, g32)`` of §2.

    Parameters
    ----------
    psi, xd, psid, deltad : float
        Pitch (rad) and the velocities ``x'``, ``psi'``, ``delta'``.
    mass : float
        Body mass M (kg), used as is (no clipping here).
    p : ndarray
        At least the ten §1 parameters of :meth:`RobotParams.as_array`.

    Returns
    -------
    ndarray, shape (6, 5)
        Rows ``f1, f2, f3, g11, g21, g32``; columns ``d/dpsi, d/dx', d/dpsi', d/ddelta',
        d/dM``. The ``x`` and ``delta`` columns are identically zero and omitted. The M column
        is :func:`plant.kernels.fg_dmass`; the others are derived by hand from §2 with
        ``dI3/dpsi = I3'``, ``dI3'/dpsi = 2 m_u l² (c² - s²)``, ``dDen/dpsi = 2 b² s c``.
    """
    R, D, l, g = p[R_], p[D_], p[L_], p[G_]
    m_u = mass - p[M_L]
    s, c, I1, b, I2, I3, I3p = inertias(psi, mass, p)
    dI3p = 2.0 * m_u * l * l * (c * c - s * s)  # d I3' / d psi
    den = I1 * I2 - b * b * c * c
    dden = 2.0 * b * b * c * s  # d Den / d psi
    w2 = psid * psid + deltad * deltad
    r1 = b * s * w2
    r2 = b * g * s + 0.5 * I3p * deltad * deltad
    # partial derivatives of r1, r2
    r1_psi = b * c * w2
    r1_psid = 2.0 * b * s * psid
    r1_deltad = 2.0 * b * s * deltad
    r2_psi = b * g * c + 0.5 * dI3p * deltad * deltad
    r2_deltad = I3p * deltad
    f1 = (I2 * r1 - b * c * r2) / den
    f2 = (I1 * r2 - b * c * r1) / den
    num3 = I3p * psid + b * s * xd
    f3 = -num3 * deltad / I3
    g11 = (I2 / R + b * c) / den
    g21 = -(I1 + b * c / R) / den
    g32 = D / (2.0 * R * I3)

    J = np.zeros((6, 5))
    # f1 = (I2 r1 - b c r2) / Den
    J[0, 0] = (I2 * r1_psi + b * s * r2 - b * c * r2_psi - f1 * dden) / den
    J[0, 2] = I2 * r1_psid / den
    J[0, 3] = (I2 * r1_deltad - b * c * r2_deltad) / den
    # f2 = (I1 r2 - b c r1) / Den
    J[1, 0] = (I1 * r2_psi + b * s * r1 - b * c * r1_psi - f2 * dden) / den
    J[1, 2] = -b * c * r1_psid / den
    J[1, 3] = (I1 * r2_deltad - b * c * r1_deltad) / den
    # f3 = -(I3' psi' + b s x') delta' / I3
    J[2, 0] = (-(dI3p * psid + b * c * xd) * deltad - f3 * I3p) / I3
    J[2, 1] = -b * s * deltad / I3
    J[2, 2] = -I3p * deltad / I3
    J[2, 3] = -num3 / I3
    # g11, g21, g32 depend on psi only
    J[3, 0] = (-b * s - g11 * dden) / den
    J[4, 0] = (b * s / R - g21 * dden) / den
    J[5, 0] = -g32 * I3p / I3
    dm = fg_dmass(psi, xd, psid, deltad, mass, p)
    for i in range(6):
        J[i, 4] = dm[i]
    return J


@jit
def augmented_rhs(z, u, pa):
    """Continuous augmented model ``z' = [q'; F + G u; 0]`` of §2 / §5.3 (zero disturbance).

    Parameters
    ----------
    z : ndarray, shape (7,)
        ``[X; M]``.
    u : ndarray, shape (2,)
        ``[tau_psi, tau_delta]`` (N m).
    pa : ndarray, shape (12,)
        :func:`augmented_params`; the mass is clipped to its ``[mass_min, mass_max]`` inside
        the model.

    Returns
    -------
    ndarray, shape (7,)
    """
    mc = min(max(z[MASS], pa[PA_MASS_MIN]), pa[PA_MASS_MAX])
    f1, f2, f3, g11, g21, g32 = fg(z[1], z[3], z[4], z[5], mc, pa)
    out = np.zeros(DIM_Z)
    out[0] = z[3]
    out[1] = z[4]
    out[2] = z[5]
    out[3] = f1 + g11 * u[0]
    out[4] = f2 + g21 * u[0]
    out[5] = f3 + g32 * u[1]
    return out


@jit
def augmented_rhs_jacobian(z, u, pa):
    """Analytic Jacobian ``A = df/dz`` (7×7) of :func:`augmented_rhs`.

    The mass column is zero outside ``[mass_min, mass_max]`` (the clipped model is flat
    there); on the bounds themselves the interior derivative is used, so that a mean clipped
    onto a bound can still move back inside.
    """
    mass = z[MASS]
    inside = (mass >= pa[PA_MASS_MIN]) and (mass <= pa[PA_MASS_MAX])
    mc = min(max(mass, pa[PA_MASS_MIN]), pa[PA_MASS_MAX])
    J = fg_jacobian(z[1], z[3], z[4], z[5], mc, pa)
    A = np.zeros((DIM_Z, DIM_Z))
    A[0, 3] = 1.0
    A[1, 4] = 1.0
    A[2, 5] = 1.0
    cols = (1, 3, 4, 5, MASS)  # psi, x', psi', delta', M
    for r in range(3):
        ur = u[0] if r < 2 else u[1]
        for j in range(5):
            A[3 + r, cols[j]] = J[r, j] + J[3 + r, j] * ur
        if not inside:
            A[3 + r, MASS] = 0.0
    return A


@jit
def augmented_rk4(z, u, pa, dt):
    """One RK4 step of the augmented model over ``dt`` with ``u`` held (§5.3).

    Parameters
    ----------
    z : ndarray, shape (7,)
        ``[X; M]`` at ``t_{k-1}``.
    u : ndarray, shape (2,)
        ``u_{k-1}``, held over the step.
    pa : ndarray, shape (12,)
        :func:`augmented_params`.
    dt : float
        Step (s).

    Returns
    -------
    ndarray, shape (7,)
        The prediction of ``z`` at ``t_k``; its mass component is that of ``z`` (``M' = 0``).
    """
    k1 = augmented_rhs(z, u, pa)
    k2 = augmented_rhs(z + 0.5 * dt * k1, u, pa)
    k3 = augmented_rhs(z + 0.5 * dt * k2, u, pa)
    k4 = augmented_rhs(z + dt * k3, u, pa)
    return z + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@jit
def augmented_rk4_with_jacobian(z, u, pa, dt):
    """Return ``(augmented_rk4(z, u, pa, dt), Phi)``, ``Phi`` its exact 7×7 Jacobian.

    ``Phi`` is the chain rule through the RK4 stages given in the module docstring, with the
    analytic continuous Jacobian :func:`augmented_rhs_jacobian` at each stage argument.
    """
    eye = np.eye(DIM_Z)
    k1 = augmented_rhs(z, u, pa)
    K1 = augmented_rhs_jacobian(z, u, pa)
    z2 = z + 0.5 * dt * k1
    k2 = augmented_rhs(z2, u, pa)
    K2 = augmented_rhs_jacobian(z2, u, pa) @ (eye + 0.5 * dt * K1)
    z3 = z + 0.5 * dt * k2
    k3 = augmented_rhs(z3, u, pa)
    K3 = augmented_rhs_jacobian(z3, u, pa) @ (eye + 0.5 * dt * K2)
    z4 = z + dt * k3
    k4 = augmented_rhs(z4, u, pa)
    K4 = augmented_rhs_jacobian(z4, u, pa) @ (eye + dt * K3)
    zn = z + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    Phi = eye + (dt / 6.0) * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
    return zn, Phi


@jit
def augmented_rk4_jacobian(z, u, pa, dt):
    """The 7×7 Jacobian ``d augmented_rk4 / dz`` (see :func:`augmented_rk4_with_jacobian`)."""
    return augmented_rk4_with_jacobian(z, u, pa, dt)[1]


@jit
def measure(z):
    """Measurement model ``h(z) = z[0:3] = [x, psi, delta]`` (§2, §5.3)."""
    return z[:DIM_Y].copy()


@jit
def measure_jacobian(z):
    """Jacobian of :func:`measure`: ``H = [I3, 0]`` (3×7)."""
    H = np.zeros((DIM_Y, DIM_Z))
    H[0, 0] = 1.0
    H[1, 1] = 1.0
    H[2, 2] = 1.0
    return H


def process_noise(dt: float, q_pos: float, q_vel: float, q_mass: float) -> np.ndarray:
    """Discrete process-noise covariance ``Q`` (7×7) of the augmented model (§5.3).

    Each axis ``i`` (x, psi, delta) is driven by a continuous white acceleration noise of
    intensity ``q_vel``, discretised exactly over ``dt`` (``[[dt³/3, dt²/2], [dt²/2, dt]]``
    times ``q_vel``), plus a small white noise ``q_pos`` on the position rate; the mass is a
    random walk of intensity ``q_mass``.

    Parameters
    ----------
    dt : float
        Sample time (s).
    q_pos, q_vel, q_mass : float
        Intensities (per second).

    Returns
    -------
    ndarray, shape (7, 7)
    """
    Q = np.zeros((DIM_Z, DIM_Z))
    for i in range(DIM_Y):  # position i, velocity i + 3
        v = i + DIM_Y
        Q[i, i] = q_vel * dt**3 / 3.0 + q_pos * dt
        Q[i, v] = Q[v, i] = q_vel * dt**2 / 2.0
        Q[v, v] = q_vel * dt
    Q[MASS, MASS] = q_mass * dt
    return Q
