"""The named layouts of the estimators' kernel arrays (estimators.layouts, docs/model.md §5)."""

import numpy as np

from estimators import layouts as L
from estimators.augmented import augmented_params
from estimators.kernels import work_array
from plant import RobotParams


def test_ahgo_state_is_x_hat_lambda_s_rho():
    assert L.AHGO_STATE.element_names() == (
        [f"x_hat[{i}]" for i in range(6)] + [f"lam1[{i}]" for i in range(3)]
        + [f"lam2[{i}]" for i in range(3)] + ["S", "rho"])
    assert (L.AHGO_N, L.Z_L1, L.Z_L2, L.Z_S, L.Z_RHO) == (14, 6, 9, 12, 13)
    assert L.HG_CONFIG.names == ("theta", "mu", "K1", "K2", "psi_sat", "vel_sat", "mass_min",
                                 "mass_max")
    assert [L.HG_CONFIG.offset(n) for n in L.HG_CONFIG.names] == [
        L.C_THETA, L.C_MU, L.C_K1, L.C_K2, L.C_PSI_SAT, L.C_VEL_SAT, L.C_MASS_MIN, L.C_MASS_MAX]


def test_work_arrays_hold_state_then_constants_by_name():
    p = RobotParams().as_array()
    cfg = np.arange(1.0, 9.0)
    for state, lay, (cfg0, cfg1, p0, p1, dt) in (
            (L.AHGO_STATE, L.AHGO_WORK, (L.AW_CFG, L.AW_CFG_END, L.AW_P, L.AW_P_END, L.AW_DT)),
            (L.HGO_STATE, L.HGO_WORK, (L.HW_CFG, L.HW_CFG_END, L.HW_P, L.HW_P_END, L.HW_DT))):
        w = work_array(state, cfg, p, 1e-3, 5.5)
        assert w.shape == (lay.length,) and lay.size("state") == state.length
        np.testing.assert_array_equal(w[cfg0:cfg1], cfg)
        np.testing.assert_array_equal(w[p0:p1], p)
        assert w[dt] == 1e-3 and lay.view(w, "rho")[0] == 5.5
        assert not np.any(lay.view(w, "state"))
    assert L.HW_RHO == L.HGO_WORK.offset("rho")


def test_augmented_layouts():
    params = RobotParams()
    pa = augmented_params(params)
    assert (L.DIM_Z, L.MASS) == (7, 6)
    np.testing.assert_array_equal(pa[:L.N_ROBOT], params.as_array())
    assert pa[L.PA_MASS_MIN] == params.mass_min and pa[L.PA_MASS_MAX] == params.mass_max
