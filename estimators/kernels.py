"""Compiled kernels of the high-gain observers (model.md §5.1, §5.2).

The AHGO state is packed as ``z = [X̂ (6), Λ1 (3), Λ2 (3), S, rhô]`` (14); the HGO state is
``X̂`` (6). ``inject = False`` turns the output injection off (a missing sample: prediction
only). ``cfg`` packs ``[theta, mu, K1, K2, psi_sat, vel_sat, mass_min, mass_max]``.
"""

from __future__ import annotations

import numpy as np

from plant._jit import jit
from plant.kernels import fg, fg_dmass

#: Division guard for S: only the division is guarded, S itself is never floored (§5.1).
S_GUARD = 1e-300


@jit
def _clip(v, lo, hi):
    return min(max(v, lo), hi)


@jit
def ahgo_rhs(z, y, u, cfg, p, inject):
    """Right-hand side of the adaptive high-gain observer, written out as in §5.1."""
    theta, mu, K1, K2 = cfg[0], cfg[1], cfg[2], cfg[3]
    psi_sat, vel_sat, m_lo, m_hi = cfg[4], cfg[5], cfg[6], cfg[7]
    rho = z[13]
    # Lipschitz prolongation phi_s: saturated arguments, mass clipped to the admissible range
    psi = _clip(z[1], -psi_sat, psi_sat)
    v0 = _clip(z[3], -vel_sat, vel_sat)
    v1 = _clip(z[4], -vel_sat, vel_sat)
    v2 = _clip(z[5], -vel_sat, vel_sat)
    rc = _clip(rho, m_lo, m_hi)
    f1, f2, f3, g11, g21, g32 = fg(psi, v0, v1, v2, rc, p)
    df1, df2, df3, dg11, dg21, dg32 = fg_dmass(psi, v0, v1, v2, rc, p)
    e0 = 0.0
    e1 = 0.0
    e2 = 0.0
    if inject:
        e0 = y[0] - z[0]
        e1 = y[1] - z[1]
        e2 = y[2] - z[2]
    S = z[12]
    inv_s = 1.0 / max(S, S_GUARD)
    le = z[6] * e0 + z[7] * e1 + z[8] * e2  # Λ1 · e
    out = np.empty(14)
    th2 = theta * theta
    out[0] = z[3] + theta * (K1 * e0 + z[6] * le * inv_s)
    out[1] = z[4] + theta * (K1 * e1 + z[7] * le * inv_s)
    out[2] = z[5] + theta * (K1 * e2 + z[8] * le * inv_s)
    out[3] = f1 + g11 * u[0] + th2 * (K2 * e0 + z[9] * le * inv_s)
    out[4] = f2 + g21 * u[0] + th2 * (K2 * e1 + z[10] * le * inv_s)
    out[5] = f3 + g32 * u[1] + th2 * (K2 * e2 + z[11] * le * inv_s)
    out[6] = theta * (z[9] - K1 * z[6])
    out[7] = theta * (z[10] - K1 * z[7])
    out[8] = theta * (z[11] - K1 * z[8])
    out[9] = -theta * K2 * z[6] + (df1 + dg11 * u[0]) / theta
    out[10] = -theta * K2 * z[7] + (df2 + dg21 * u[0]) / theta
    out[11] = -theta * K2 * z[8] + (df3 + dg32 * u[1]) / theta
    out[12] = -theta * mu * S + theta * (z[6] * z[6] + z[7] * z[7] + z[8] * z[8])
    drho = theta * le * inv_s
    # projection: the estimate does not leave the admissible range
    if (rho <= m_lo and drho < 0.0) or (rho >= m_hi and drho > 0.0):
        drho = 0.0
    out[13] = drho
    return out


@jit
def ahgo_step(z, y, u, cfg, p, dt, inject):
    """One RK4 step of the AHGO over ``dt`` with ``y`` and ``u`` held; rhô kept in range."""
    k1 = ahgo_rhs(z, y, u, cfg, p, inject)
    k2 = ahgo_rhs(z + 0.5 * dt * k1, y, u, cfg, p, inject)
    k3 = ahgo_rhs(z + 0.5 * dt * k2, y, u, cfg, p, inject)
    k4 = ahgo_rhs(z + dt * k3, y, u, cfg, p, inject)
    zn = z + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    zn[13] = _clip(zn[13], cfg[6], cfg[7])
    return zn


@jit
def hgo_rhs(x, y, u, rho, cfg, p, inject):
    """Right-hand side of the standard high-gain observer with the mass fixed (§5.2)."""
    theta, K1, K2 = cfg[0], cfg[2], cfg[3]
    psi_sat, vel_sat = cfg[4], cfg[5]
    psi = _clip(x[1], -psi_sat, psi_sat)
    v0 = _clip(x[3], -vel_sat, vel_sat)
    v1 = _clip(x[4], -vel_sat, vel_sat)
    v2 = _clip(x[5], -vel_sat, vel_sat)
    f1, f2, f3, g11, g21, g32 = fg(psi, v0, v1, v2, rho, p)
    out = np.empty(6)
    th2 = theta * theta
    for i in range(3):
        e = y[i] - x[i] if inject else 0.0
        out[i] = x[3 + i] + theta * K1 * e
        out[3 + i] = th2 * K2 * e
    out[3] += f1 + g11 * u[0]
    out[4] += f2 + g21 * u[0]
    out[5] += f3 + g32 * u[1]
    return out


@jit
def hgo_step(x, y, u, rho, cfg, p, dt, inject):
    """One RK4 step of the HGO over ``dt`` with ``y`` and ``u`` held."""
    k1 = hgo_rhs(x, y, u, rho, cfg, p, inject)
    k2 = hgo_rhs(x + 0.5 * dt * k1, y, u, rho, cfg, p, inject)
    k3 = hgo_rhs(x + 0.5 * dt * k2, y, u, rho, cfg, p, inject)
    k4 = hgo_rhs(x + dt * k3, y, u, rho, cfg, p, inject)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

