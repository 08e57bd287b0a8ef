"""The high-gain observers of §5.1 and §5.2 on known cases, and the estimator registry."""

import dataclasses

import numpy as np
import pytest

import estimators
from benchmarks.cases import get_case
from benchmarks.runner import EstimatorSpec, simulate
from estimators import EstimatorSetup
from estimators.kernels import ahgo_step, hgo_step


@pytest.fixture(scope="module")
def shadow_nominal():
    case = get_case("nominal")
    specs = [EstimatorSpec("ahgo", "ahgo"), EstimatorSpec("hgo", "hgo"),
             EstimatorSpec("oracle", "oracle")]
    return {r.estimator: r for r in simulate(case, specs, mode="shadow")}


def test_ahgo_mass_converges_in_shadow_of_the_oracle(shadow_nominal):
    r = shadow_nominal["ahgo"]
    assert r.status == "ok" and r.mode == "shadow"
    assert r.series.mass[-1] == 6.0
    assert abs(r.series.mass_hat[-1] - 6.0) < 0.01 * 6.0
    assert r.series.mass_hat[0] == 5.0


def test_ahgo_velocity_estimates_converge(shadow_nominal):
    s = shadow_nominal["ahgo"].series
    late = s.t >= 2.0
    err = s.x_hat[late, 3:] - s.x[late, 3:]
    err_rms = np.sqrt(np.mean(err**2, axis=0))
    sig_rms = np.sqrt(np.mean(s.x[late, 3:] ** 2, axis=0))
    assert np.all(err_rms < 0.05 * sig_rms), (err_rms, sig_rms)


def test_hgo_keeps_the_nominal_mass(shadow_nominal):
    s = shadow_nominal["hgo"].series
    assert np.all(s.mass_hat == 5.0)
    # with the wrong mass its velocity estimates are biased, worse than the AHGO's
    a = shadow_nominal["ahgo"].series
    late = s.t >= 2.0
    e_h = np.sqrt(np.mean((s.x_hat[late, 4] - s.x[late, 4]) ** 2))
    e_a = np.sqrt(np.mean((a.x_hat[late, 4] - a.x[late, 4]) ** 2))
    assert e_a < e_h


def test_oracle_is_the_truth(shadow_nominal):
    s = shadow_nominal["oracle"].series
    np.testing.assert_array_equal(s.x_hat, s.x)
    np.testing.assert_array_equal(s.mass_hat, s.mass)


def test_ahgo_excitation_is_not_floored():
    """S falls by decades while the robot stands still (§5.1 trap): no floor at 1e-3."""
    ahgo = estimators.make("ahgo", EstimatorSetup())
    ahgo.reset(np.array([0.0, 0.0, 0.0]))
    for k in range(3000):
        ahgo.update((k + 1) * 1e-3, np.zeros(3), np.zeros(2))
    assert ahgo.excitation < 1e-10


def test_ahgo_mass_stays_in_the_admissible_range():
    setup = EstimatorSetup()
    ahgo = estimators.make("ahgo", setup, theta=20.0, mass0=4.6)
    ahgo.reset(np.array([0.0, 0.05, 0.0]))
    rng = np.random.default_rng(0)
    masses = [ahgo.update((k + 1) * 1e-3, rng.normal(0, 0.2, 3), rng.normal(0, 20, 2)).mass
              for k in range(2000)]
    lo, hi = setup.params.mass_min, setup.params.mass_max
    assert min(masses) >= lo and max(masses) <= hi
    assert min(masses) == lo or max(masses) == hi  # the projection was active


def test_nan_sample_is_prediction_only_and_counted():
    y0 = np.array([0.01, 0.05, 0.0])
    u = np.array([1.0, 0.5])
    a = estimators.make("ahgo", EstimatorSetup())
    a.reset(y0)
    z0 = np.r_[y0, np.zeros(3), np.zeros(6), 1.0, 5.0]
    e_nan = a.update(1e-3, np.array([np.nan, 0.05, 0.0]), u)
    assert a.nan_samples == 1
    cfg = a._cfg
    p = a.setup.params.as_array()
    predicted = ahgo_step(z0, np.zeros(3), u, cfg, p, 1e-3, False)
    np.testing.assert_array_equal(e_nan.state, predicted[:6])
    assert e_nan.mass == predicted[13]
    # an informative sample would have moved the estimate
    injected = ahgo_step(z0, y0 + 0.01, u, cfg, p, 1e-3, True)
    assert not np.allclose(injected[:6], predicted[:6], rtol=0, atol=1e-9)


def test_hgo_nan_sample_is_prediction_only():
    y0 = np.array([0.01, 0.05, 0.0])
    u = np.array([1.0, 0.5])
    h = estimators.make("hgo", EstimatorSetup())
    h.reset(y0)
    e = h.update(1e-3, np.full(3, np.nan), u)
    expected = hgo_step(np.r_[y0, 0, 0, 0], np.zeros(3), u, 5.0, h._cfg,
                        h.setup.params.as_array(), 1e-3, False)
    assert h.nan_samples == 1
    np.testing.assert_array_equal(e.state, expected)


def test_registry_lists_and_rejects():
    assert {"ahgo", "hgo", "oracle"} <= set(estimators.names())
    with pytest.raises(ValueError, match=r"unknown estimator 'akf'.*valid names.*ahgo"):
        estimators.make("akf")
    with pytest.raises(ValueError, match=r"unknown option.*'tehta'.*valid options.*theta"):
        estimators.make("ahgo", tehta=20)
    with pytest.raises(ValueError, match=r"'theta'.*> 0.*-1"):
        estimators.make("ahgo", theta=-1)
    with pytest.raises(ValueError, match=r"'mass0'.*\[4.5, 30.0\]"):
        estimators.make("hgo", mass0=40.0)


def test_same_inputs_give_identical_estimates():
    case = dataclasses.replace(get_case("disturbance_noise"), horizon=2.0)
    runs = [simulate(case, [EstimatorSpec("ahgo", "ahgo")], seed=3)[0] for _ in range(2)]
    np.testing.assert_array_equal(runs[0].series.x_hat, runs[1].series.x_hat)
    np.testing.assert_array_equal(runs[0].series.mass_hat, runs[1].series.mass_hat)
