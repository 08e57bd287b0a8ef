"""Compiled scalar kernels of the robot model (model.md §2).

Every function here is written in the subset of Python that numba compiles, works on floats
and float64 arrays only, and is wrapped by :func:`plant._jit.jit`. The typed public API is in
:mod:`plant.model`; these kernels are what the plant, the observers and the controller call in
their inner loops.

Parameter array ``p`` is :meth:`plant.params.RobotParams.as_array`. A disturbance is a
``(3, 3)`` array ``dist`` whose rows are amplitude, angular frequency and phase, so that
``d_i(t) = dist[0, i] sin(dist[1, i] t + dist[2, i])`` (model.md §7).
"""

from __future__ import annotations

import math

import numpy as np

from plant._jit import jit


@jit
def fg(psi, xd, psid, deltad, mass, p):
    """Return ``(f1, f2, f3, g11, g21, g32)`` of §2 at pitch ``psi``, velocities and mass ``M``."""
    m_w, R, D, J_w, K_w, m_l, J_l, K_l, l, g = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9]
    )
    m_u = mass - m_l
    s = math.sin(psi)
    c = math.cos(psi)
    I1 = mass + 2.0 * m_w + 2.0 * J_w / (R * R)
    b = m_u * l
    I2 = J_l + m_u * l * l
    I3 = K_l + m_u * l * l * s * s + 2.0 * K_w + (m_w + J_w / (R * R)) * D * D / 2.0
    I3p = 2.0 * m_u * l * l * s * c
    den = I1 * I2 - b * b * c * c
    r1 = b * s * (psid * psid + deltad * deltad)
    r2 = b * g * s + 0.5 * I3p * deltad * deltad
    f1 = (I2 * r1 - b * c * r2) / den
    f2 = (I1 * r2 - b * c * r1) / den
    f3 = -(I3p * psid + b * s * xd) * deltad / I3
    g11 = (I2 / R + b * c) / den
    g21 = -(I1 + b * c / R) / den
    g32 = D / (2.0 * R * I3)
    return f1, f2, f3, g11, g21, g32


@jit
def fg_dmass(psi, xd, psid, deltad, mass, p):
    """Return the analytic derivatives of ``(f1, f2, f3, g11, g21, g32)`` with respect to M."""
    m_w, R, D, J_w, K_w, m_l, J_l, K_l, l, g = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9]
    )
    m_u = mass - m_l
    s = math.sin(psi)
    c = math.cos(psi)
    I1 = mass + 2.0 * m_w + 2.0 * J_w / (R * R)
    b = m_u * l
    I2 = J_l + m_u * l * l
    I3 = K_l + m_u * l * l * s * s + 2.0 * K_w + (m_w + J_w / (R * R)) * D * D / 2.0
    I3p = 2.0 * m_u * l * l * s * c
    # derivatives of the inertias with respect to M (m_u = M - m_l)
    dI1 = 1.0
    db = l
    dI2 = l * l
    dI3 = l * l * s * s
    dI3p = 2.0 * l * l * s * c
    den = I1 * I2 - b * b * c * c
    dden = dI1 * I2 + I1 * dI2 - 2.0 * b * db * c * c
    w2 = psid * psid + deltad * deltad
    r1 = b * s * w2
    dr1 = db * s * w2
    r2 = b * g * s + 0.5 * I3p * deltad * deltad
    dr2 = db * g * s + 0.5 * dI3p * deltad * deltad
    f1 = (I2 * r1 - b * c * r2) / den
    f2 = (I1 * r2 - b * c * r1) / den
    f3 = -(I3p * psid + b * s * xd) * deltad / I3
    df1 = (dI2 * r1 + I2 * dr1 - db * c * r2 - b * c * dr2 - f1 * dden) / den
    df2 = (dI1 * r2 + I1 * dr2 - db * c * r1 - b * c * dr1 - f2 * dden) / den
    df3 = (-(dI3p * psid + db * s * xd) * deltad - f3 * dI3) / I3
    g11 = (I2 / R + b * c) / den
    g21 = -(I1 + b * c / R) / den
    g32 = D / (2.0 * R * I3)
    dg11 = (dI2 / R + db * c - g11 * dden) / den
    dg21 = (-(dI1 + db * c / R) - g21 * dden) / den
    dg32 = -g32 * dI3 / I3
    return df1, df2, df3, dg11, dg21, dg32


@jit
def plant_rhs(X, u, mass, p, dist, t):
    """Return ``X' = [q'; F + G u + d(t)]`` (§2) as a new array of shape (6,)."""
    f1, f2, f3, g11, g21, g32 = fg(X[1], X[3], X[4], X[5], mass, p)
    out = np.empty(6)
    out[0] = X[3]
    out[1] = X[4]
    out[2] = X[5]
    out[3] = f1 + g11 * u[0] + dist[0, 0] * math.sin(dist[1, 0] * t + dist[2, 0])
    out[4] = f2 + g21 * u[0] + dist[0, 1] * math.sin(dist[1, 1] * t + dist[2, 1])
    out[5] = f3 + g32 * u[1] + dist[0, 2] * math.sin(dist[1, 2] * t + dist[2, 2])
    return out


@jit
def rk4_plant(X, u, mass, p, dist, t, dt):
    """Advance the plant state one step ``dt`` with classical RK4, ``u`` held (ZOH)."""
    k1 = plant_rhs(X, u, mass, p, dist, t)
    k2 = plant_rhs(X + 0.5 * dt * k1, u, mass, p, dist, t + 0.5 * dt)
    k3 = plant_rhs(X + 0.5 * dt * k2, u, mass, p, dist, t + 0.5 * dt)
    k4 = plant_rhs(X + dt * k3, u, mass, p, dist, t + dt)
    return X + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@jit
def energy_k(psi, xd, psid, deltad, mass, p):
    """Total mechanical energy ``E`` of §2 (potential zero at the axle)."""
    m_w, R, D, J_w, K_w, m_l, J_l, K_l, l, g = (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9]
    )
    m_u = mass - m_l
    s = math.sin(psi)
    c = math.cos(psi)
    I1 = mass + 2.0 * m_w + 2.0 * J_w / (R * R)
    b = m_u * l
    I2 = J_l + m_u * l * l
    I3 = K_l + m_u * l * l * s * s + 2.0 * K_w + (m_w + J_w / (R * R)) * D * D / 2.0
    return (0.5 * I1 * xd * xd + b * c * xd * psid + 0.5 * I2 * psid * psid
            + 0.5 * I3 * deltad * deltad + b * g * c)
