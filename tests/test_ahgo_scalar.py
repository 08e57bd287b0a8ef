"""The scalar AHGO kernels are bitwise the array form built from ``ahgo_rhs`` (§5.1, issue 11).

:func:`estimators.kernels.ahgo_step` is written out on scalars (:func:`ahgo_rates`, no
temporary arrays). It must give the same bits as the classical RK4 on arrays,
``z + (dt/6)(k1 + 2 k2 + 2 k3 + k4)`` with ``k_i`` from :func:`ahgo_rhs` (the reference, pinned
against the matrix form of §5.1 in ``test_observer_equations.py``), then rhô clipped; and
:func:`ahgo_update` the same bits as :func:`ahgo_step` on its work array.
"""

import numpy as np
import pytest

from estimators.kernels import AHGO_STATE, ahgo_rates, ahgo_rhs, ahgo_step, ahgo_update, work_array
from estimators.layouts import AHGO_N, HGO_N, Z_L1, Z_RHO, Z_S, Z_X
from plant import RobotParams

PARAMS = RobotParams()
P = PARAMS.as_array()
M_LO, M_HI = float(PARAMS.mass_min), float(PARAMS.mass_max)
DT = 1e-3
N_POINTS = 40


def _cfg(theta, mu=0.7, k1=2.0, k2=1.0, psi_sat=0.6, vel_sat=5.0):
    return np.array([theta, mu, k1, k2, psi_sat, vel_sat, M_LO, M_HI])


def _points(seed=11):
    """Random ``(z, y, u)``: saturated pitch and velocities, masses inside, on and off the bounds.

    The first points sit on the mass bounds with ``Λ1`` chosen so that the unprojected rhô'
    points out of the range (the projection acts in the step).
    """
    rng = np.random.default_rng(seed)
    masses = [M_LO, M_HI, M_LO, M_HI, M_LO - 0.5, M_HI + 3.0, 6.0, 12.0]
    points = []
    for i in range(N_POINTS):
        xh = np.r_[rng.uniform(-2, 2), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3),
                   rng.uniform(-8, 8, 3)]
        y = xh[:3] + rng.normal(0.0, 0.05, 3)
        lam = rng.normal(0.0, 1e-2, 6)
        if i < 4:  # Λ1 · e of the sign that pushes rhô out of the range at its bound
            e = y - xh[:3]
            lam[:3] = (-1.0 if masses[i] == M_LO else 1.0) * 1e-2 * e / np.linalg.norm(e)
        S = 10.0 ** rng.uniform(-6, 0)
        rho = masses[i] if i < len(masses) else rng.uniform(M_LO - 1.0, M_HI + 5.0)
        points.append((np.concatenate([xh, lam, [S, rho]]), y, rng.uniform(-50, 50, 2)))
    return points


POINTS = _points()


def _rk4_arrays(z, y, u, cfg, inject):
    """The array form: classical RK4 of :func:`ahgo_rhs`, then rhô clipped."""
    k1 = ahgo_rhs(z, y, u, cfg, P, inject)
    k2 = ahgo_rhs(z + 0.5 * DT * k1, y, u, cfg, P, inject)
    k3 = ahgo_rhs(z + 0.5 * DT * k2, y, u, cfg, P, inject)
    k4 = ahgo_rhs(z + DT * k3, y, u, cfg, P, inject)
    zn = z + (DT / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    zn[Z_RHO] = min(max(zn[Z_RHO], M_LO), M_HI)
    return zn


def _bits(a):
    return np.asarray(a, dtype=np.float64).view(np.uint64)


def test_the_points_project_at_the_bounds():
    cfg = _cfg(10.0)
    zeroed = [i for i, (z, y, u) in enumerate(POINTS)
              if z[Z_RHO] in (M_LO, M_HI) and ahgo_rhs(z, y, u, cfg, P, True)[Z_RHO] == 0.0
              and z[Z_L1:Z_L1 + 3] @ (y - z[Z_X:Z_X + 3]) != 0.0]
    assert len(zeroed) >= 4


@pytest.mark.parametrize("theta", [10.0, 20.0])
@pytest.mark.parametrize("inject", [True, False])
@pytest.mark.parametrize("i", range(N_POINTS))
def test_ahgo_rates_is_ahgo_rhs_bitwise(i, inject, theta):
    z, y, u = POINTS[i]
    cfg = _cfg(theta)
    got = np.array(ahgo_rates(*z, y, u, cfg, P, inject))
    np.testing.assert_array_equal(_bits(got), _bits(ahgo_rhs(z, y, u, cfg, P, inject)))


@pytest.mark.parametrize("theta", [10.0, 20.0])
@pytest.mark.parametrize("inject", [True, False])
@pytest.mark.parametrize("i", range(N_POINTS))
def test_scalar_ahgo_step_is_the_array_rk4_bitwise(i, inject, theta):
    z, y, u = POINTS[i]
    cfg = _cfg(theta)
    if not inject:  # a missing sample: y is not read, NaN must not leak in
        y = np.full(3, np.nan)
    got = ahgo_step(z, y, u, cfg, P, DT, inject)
    assert got.shape == (AHGO_N,) and np.all(np.isfinite(got))
    np.testing.assert_array_equal(_bits(got), _bits(_rk4_arrays(z, y, u, cfg, inject)))
    assert M_LO <= got[Z_RHO] <= M_HI


def test_projection_keeps_rho_on_its_bound_bitwise():
    cfg = _cfg(10.0)
    for z, y, u in POINTS[:4]:
        got = ahgo_step(z, y, u, cfg, P, DT, True)
        assert got[Z_RHO] == z[Z_RHO]
        np.testing.assert_array_equal(_bits(got), _bits(_rk4_arrays(z, y, u, cfg, True)))


@pytest.mark.parametrize("missing", [False, True])
def test_ahgo_update_is_ahgo_step_on_the_work_array(missing):
    cfg = _cfg(10.0)
    w = work_array(AHGO_STATE, cfg, P, DT)
    z = POINTS[6][0].copy()
    z[Z_S] = 1.0
    w[:AHGO_N] = z
    for k, (_, y, u) in enumerate(POINTS[8:20]):
        y_in = np.array([np.nan, y[1], y[2]]) if missing and k % 3 == 0 else y
        inject = bool(np.all(np.isfinite(y_in)))
        expected = ahgo_step(z, y_in, u, cfg, P, DT, inject)
        x_hat, rho, injected = ahgo_update(w, y_in, u)
        assert injected == inject
        np.testing.assert_array_equal(_bits(w[:AHGO_N]), _bits(expected))
        np.testing.assert_array_equal(_bits(x_hat), _bits(expected[:HGO_N]))
        assert _bits(rho) == _bits(expected[Z_RHO])
        x_hat[0] = 1e9  # a copy, not a view of the work array
        assert w[Z_X] == expected[Z_X]
        z = expected
