"""The simulator's sample as one compiled call on a packed work buffer (model.md §2, §5, §7).

:class:`plant.simulator.Simulator` lays out its state, delay rings, pre-drawn noise and
schedules in one float64 buffer (layout below) and advances a whole sample with
``sim_step(buf, u)``; the model itself is in :mod:`plant.kernels`.
"""

from __future__ import annotations

import math

import numpy as np

from plant._jit import jit
from plant.kernels import rk4_plant_tuple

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
