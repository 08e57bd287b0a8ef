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
def inertias(psi, mass, p):
    """Return ``(s, c, I1, b, I2, I3, I3')`` of §2 at pitch ``psi`` and body mass ``M``.

    ``s = sin psi``, ``c = cos psi``, ``I1 = M + 2 m_w + 2 J_w/R²``, ``b = m_u l``,
    ``I2 = J_l + m_u l²``, ``I3 = K_l + m_u l² s² + 2 K_w + (m_w + J_w/R²) D²/2``,
    ``I3' = 2 m_u l² s c`` with ``m_u = M - m_l``. Shared by every kernel of the model.
    """
    m_w, R, D, J_w, K_w, m_l, J_l, K_l, l = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]
    m_u = mass - m_l
    s = math.sin(psi)
    c = math.cos(psi)
    I1 = mass + 2.0 * m_w + 2.0 * J_w / (R * R)
    b = m_u * l
    I2 = J_l + m_u * l * l
    I3 = K_l + m_u * l * l * s * s + 2.0 * K_w + (m_w + J_w / (R * R)) * D * D / 2.0
    I3p = 2.0 * m_u * l * l * s * c
    return s, c, I1, b, I2, I3, I3p


@jit
def fg(psi, xd, psid, deltad, mass, p):
    """Return ``(f1, f2, f3, g11, g21, g32)`` of §2 at pitch ``psi``, velocities and mass ``M``."""
    R, D, g = p[1], p[2], p[9]
    s, c, I1, b, I2, I3, I3p = inertias(psi, mass, p)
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
    R, D, l, g = p[1], p[2], p[8], p[9]
    s, c, I1, b, I2, I3, I3p = inertias(psi, mass, p)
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
def disturbance_k(dist, t):
    """``d(t)`` of §7 as three floats: ``d_i = dist[0, i] sin(dist[1, i] t + dist[2, i])``."""
    return (dist[0, 0] * math.sin(dist[1, 0] * t + dist[2, 0]),
            dist[0, 1] * math.sin(dist[1, 1] * t + dist[2, 1]),
            dist[0, 2] * math.sin(dist[1, 2] * t + dist[2, 2]))


@jit
def accelerations(psi, xd, psid, deltad, u0, u1, mass, p, d0, d1, d2):
    """Return ``q'' = F + G u + d`` (§2, §7) as three floats, without an array.

    ``d0, d1, d2`` is the disturbance (:func:`disturbance_k`). The lower half of
    :func:`plant_rhs`, same operations in the same order.
    """
    f1, f2, f3, g11, g21, g32 = fg(psi, xd, psid, deltad, mass, p)
    return f1 + g11 * u0 + d0, f2 + g21 * u0 + d1, f3 + g32 * u1 + d2


@jit
def rk4_plant(X, u, mass, p, dist, t, dt):
    """Advance the plant state one step ``dt`` with classical RK4, ``u`` held (ZOH).

    Returns a new array of shape (6,); see :func:`rk4_plant_tuple`.
    """
    x0, x1, x2, x3, x4, x5 = rk4_plant_tuple(X, u, mass, p, dist, t, dt)
    out = np.empty(6)
    out[0] = x0
    out[1] = x1
    out[2] = x2
    out[3] = x3
    out[4] = x4
    out[5] = x5
    return out


@jit
def rk4_plant_tuple(X, u, mass, p, dist, t, dt):
    """One classical RK4 step of the plant (§2), ``u`` held (ZOH), as a tuple of six floats.

    Written out on scalars (no temporary arrays) with the same operations, in the same order,
    as ``k1 = rhs(X)``, ``k2 = rhs(X + 0.5 dt k1)``, ``k3 = rhs(X + 0.5 dt k2)``,
    ``k4 = rhs(X + dt k3)``, ``X + (dt/6)(k1 + 2 k2 + 2 k3 + k4)`` on arrays with
    :func:`plant_rhs`, so the result is bitwise the same. The stage positions are not needed:
    the accelerations depend on pitch, velocities and time only, and the position rates of a
    stage are its velocities.
    """
    h = 0.5 * dt
    u0 = u[0]
    u1 = u[1]
    x0, x1, x2, x3, x4, x5 = X[0], X[1], X[2], X[3], X[4], X[5]
    # the disturbance at t, t + dt/2 (stages 2 and 3) and t + dt
    da0, da1, da2 = disturbance_k(dist, t)
    db0, db1, db2 = disturbance_k(dist, t + h)
    dc0, dc1, dc2 = disturbance_k(dist, t + dt)
    # stage 1 at X
    a10, a11, a12 = accelerations(x1, x3, x4, x5, u0, u1, mass, p, da0, da1, da2)
    # stage 2 at X + h k1; k1 = [x3, x4, x5, a1*]
    s1 = x1 + h * x4
    v20 = x3 + h * a10
    v21 = x4 + h * a11
    v22 = x5 + h * a12
    a20, a21, a22 = accelerations(s1, v20, v21, v22, u0, u1, mass, p, db0, db1, db2)
    # stage 3 at X + h k2; k2 = [v2*, a2*]
    s1 = x1 + h * v21
    v30 = x3 + h * a20
    v31 = x4 + h * a21
    v32 = x5 + h * a22
    a30, a31, a32 = accelerations(s1, v30, v31, v32, u0, u1, mass, p, db0, db1, db2)
    # stage 4 at X + dt k3; k3 = [v3*, a3*]
    s1 = x1 + dt * v31
    v40 = x3 + dt * a30
    v41 = x4 + dt * a31
    v42 = x5 + dt * a32
    a40, a41, a42 = accelerations(s1, v40, v41, v42, u0, u1, mass, p, dc0, dc1, dc2)
    c = dt / 6.0
    return (x0 + c * (x3 + 2.0 * v20 + 2.0 * v30 + v40),
            x1 + c * (x4 + 2.0 * v21 + 2.0 * v31 + v41),
            x2 + c * (x5 + 2.0 * v22 + 2.0 * v32 + v42),
            x3 + c * (a10 + 2.0 * a20 + 2.0 * a30 + a40),
            x4 + c * (a11 + 2.0 * a21 + 2.0 * a31 + a41),
            x5 + c * (a12 + 2.0 * a22 + 2.0 * a32 + a42))


@jit
def energy_k(psi, xd, psid, deltad, mass, p):
    """Total mechanical energy ``E`` of §2 (potential zero at the axle)."""
    g = p[9]
    s, c, I1, b, I2, I3, _ = inertias(psi, mass, p)
    return (0.5 * I1 * xd * xd + b * c * xd * psid + 0.5 * I2 * psid * psid
            + 0.5 * I3 * deltad * deltad + b * g * c)


@jit
def all_finite(v):
    """True when every entry of the 1-D array ``v`` is finite (no NaN, no inf)."""
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return False
    return True


# -- the simulator's sample, packed (model.md §2, §5, §7) -------------------------------------
#
# The plant of :class:`plant.simulator.Simulator` lives in one flat float64 work buffer ``buf``
# so that one compiled call with two arguments, ``sim_step(buf, u)``, advances a whole sample.
# ``iw = buf.view(int64)`` reads the integer slots of the same memory; float and integer slots
# never overlap. Layout (index space of ``buf`` and ``iw`` alike):
#
# - ``[0:SIM_I_HEAD]`` integers: the scalars ``SIM_K`` ... ``SIM_DRAWN`` below;
# - ``[SIM_X:+6]`` the true state, ``[SIM_UA:+2]`` the applied input, ``[SIM_P:+10]`` the
#   robot parameters, ``[SIM_DIST:+9]`` the (3, 3) disturbance row-major, ``[SIM_STD:+3]`` the
#   noise std per channel, ``[SIM_DT]``, ``[SIM_RATE]`` the dropout rate (floats);
# - at the offsets held in the integer head: the masses of the schedule, the input ring
#   (``n_in`` x 2), the output ring (``n_out`` x 3), the pre-drawn standard normals
#   (``block`` x 3), the pre-drawn uniforms (``block``) (floats), then the sample indices from
#   which each mass step acts and the sorted missing-sample indices (integers).
#
# The pre-drawn block covers the samples ``iw[SIM_DRAWN] - block <= k < iw[SIM_DRAWN]``.
SIM_K = 0  # sample index k of the state
SIM_N_IN = 1  # input ring length, input delay + 1
SIM_N_OUT = 2  # output ring length, output delay + 1
SIM_J_MASS = 3  # number of mass steps in force at k
SIM_N_STEPS = 4  # number of mass steps
SIM_MISS = 5  # pointer into the sorted missing samples
SIM_N_MISS = 6  # number of missing samples
SIM_NOISE_ON = 7  # 1 when any noise std > 0
SIM_DROP_ON = 8  # 1 when the dropout rate > 0
SIM_BLOCK = 9  # rows of pre-drawn random numbers
SIM_OFF_MASS = 10  # offsets of the variable regions
SIM_OFF_U = 11
SIM_OFF_Y = 12
SIM_OFF_NOISE = 13
SIM_OFF_DROP = 14
SIM_OFF_STEPS = 15
SIM_OFF_MISSED = 16
SIM_DRAWN = 17  # random numbers are drawn for the samples k < iw[SIM_DRAWN]
SIM_I_HEAD = 18

SIM_X = SIM_I_HEAD
SIM_UA = SIM_X + 6
SIM_P = SIM_UA + 2
SIM_DIST = SIM_P + 10
SIM_STD = SIM_DIST + 9
SIM_DT = SIM_STD + 3
SIM_RATE = SIM_DT + 1
SIM_HEAD = SIM_RATE + 1


@jit
def sim_advance_mass(iw):
    """Count the mass steps in force at the sample ``iw[SIM_K]`` (piecewise constant, §7)."""
    k = iw[SIM_K]
    j = iw[SIM_J_MASS]
    off = iw[SIM_OFF_STEPS]
    while j < iw[SIM_N_STEPS] and iw[off + j] <= k:
        j += 1
    iw[SIM_J_MASS] = j


@jit
def sim_measure(f, iw):
    """Return ``y_k`` for the sample ``k = iw[SIM_K]``: delayed, noisy, or NaN if missing.

    The output ring holds ``X1`` of the last ``n_out`` samples; the noise of sample ``k`` is
    row ``k % block`` of the pre-drawn normals scaled by the channel std (variance
    ``power / dt``); the sample is NaN when its pre-drawn uniform is below the dropout rate or
    ``k`` is a missing sample (§5, §7).
    """
    k = iw[SIM_K]
    n_out = iw[SIM_N_OUT]
    w = iw[SIM_OFF_Y] + 3 * (k % n_out)
    r = iw[SIM_OFF_Y] + 3 * ((k + 1) % n_out)
    for c in range(3):
        f[w + c] = f[SIM_X + c]
    y = np.empty(3)
    for c in range(3):
        y[c] = f[r + c]
    row = k % iw[SIM_BLOCK]
    if iw[SIM_NOISE_ON] != 0:
        off = iw[SIM_OFF_NOISE] + 3 * row
        for c in range(3):
            y[c] = y[c] + f[SIM_STD + c] * f[off + c]
    dropped = False
    if iw[SIM_DROP_ON] != 0:
        dropped = f[iw[SIM_OFF_DROP] + row] < f[SIM_RATE]
    m = iw[SIM_MISS]
    n_miss = iw[SIM_N_MISS]
    off_m = iw[SIM_OFF_MISSED]
    while m < n_miss and iw[off_m + m] < k:
        m += 1
    iw[SIM_MISS] = m
    if dropped or (m < n_miss and iw[off_m + m] == k):
        for c in range(3):
            y[c] = np.nan
    return y


@jit
def sim_step(buf, u):
    """Advance the packed plant ``buf`` one sample with ``u_k``; return ``y_{k+1}`` (§2, §5, §7).

    ``u_k`` enters the input ring and the input of ``n_in - 1`` samples ago acts over
    ``[t_k, t_{k+1})`` (ZOH), at the mass in force at ``t_k``, through
    :func:`rk4_plant_tuple`. Returns ``None`` and changes nothing when ``u`` is not finite or
    when the random numbers of sample ``k + 1`` are not drawn yet (the caller draws the next
    block, then calls again).
    """
    f = buf
    iw = buf.view(np.int64)
    k = iw[SIM_K]
    if not (math.isfinite(u[0]) and math.isfinite(u[1])) or k + 1 >= iw[SIM_DRAWN]:
        return None
    n_in = iw[SIM_N_IN]
    w = iw[SIM_OFF_U] + 2 * (k % n_in)
    r = iw[SIM_OFF_U] + 2 * ((k + 1) % n_in)
    f[w] = u[0]
    f[w + 1] = u[1]
    f[SIM_UA] = f[r]
    f[SIM_UA + 1] = f[r + 1]
    mass = f[iw[SIM_OFF_MASS] + iw[SIM_J_MASS]]
    dt = f[SIM_DT]
    x0, x1, x2, x3, x4, x5 = rk4_plant_tuple(
        f[SIM_X:SIM_X + 6], f[SIM_UA:SIM_UA + 2], mass, f[SIM_P:SIM_P + 10],
        f[SIM_DIST:SIM_DIST + 9].reshape((3, 3)), k * dt, dt)
    f[SIM_X] = x0
    f[SIM_X + 1] = x1
    f[SIM_X + 2] = x2
    f[SIM_X + 3] = x3
    f[SIM_X + 4] = x4
    f[SIM_X + 5] = x5
    iw[SIM_K] = k + 1
    sim_advance_mass(iw)
    return sim_measure(f, iw)
