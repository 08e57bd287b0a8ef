"""C6, the paper's Remark 2 ("an EKF cannot jointly estimate states and mass"), tested.

What we observe (docs/findings.md): both the EKF and the UKF converge on this robot; the
linearisation loses mass observability only at upright rest without torque.
"""

import numpy as np
import pytest

from benchmarks.cases import get_case
from benchmarks.metrics import compute_metrics
from benchmarks.runner import EstimatorSpec, simulate


@pytest.fixture(scope="module")
def shadow_nominal():
    specs = [EstimatorSpec("ekf", "ekf"), EstimatorSpec("ukf", "ukf")]
    return {r.estimator: compute_metrics(r) for r in
            simulate(get_case("nominal"), specs, mode="shadow")}


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_kalman_filters_estimate_the_mass_on_nominal(shadow_nominal, name):
    m = shadow_nominal[name]
    assert m["mass_final_err_pct"] < 2.0  # the claim of Remark 2 does not hold here
    assert m["mass_settle_s"] < 5.0
    assert np.isfinite(m["nees_mean"])


def test_ekf_in_closed_loop_tracks_and_estimates():
    res = simulate(get_case("nominal"), [EstimatorSpec("ekf", "ekf")])[0]
    m = compute_metrics(res)
    assert res.status == "ok"
    assert m["mass_final_err_pct"] < 2.0 and m["track_x_rms"] < 0.1 and m["psi_max"] < 0.1
