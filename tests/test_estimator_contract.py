"""One contract over every registered estimator (§5): shapes, determinism, NaN, reset."""

import numpy as np
import pytest

import estimators
from estimators import EstimatorSetup

Y0 = np.array([0.0, 0.05, 0.0])


def _drive(est, n=300, nan_at=()):
    """Feed a fixed, moving measurement and input stream; return the estimates."""
    t = np.arange(1, n + 1) * 1e-3
    out = [est.reset(Y0)]
    for k, tk in enumerate(t):
        y = np.array([0.1 * tk**2, 0.05 * np.cos(3 * tk), 0.2 * tk])
        if k in nan_at:
            y[1] = np.nan
        out.append(est.update(tk, y, np.array([2.0 * np.sin(5 * tk), 0.3])))
    return out


def _make(name, **options):
    est = estimators.make(name, EstimatorSetup(noise_power=np.full(3, 1e-8)), **options)
    if name == "oracle":
        state = {"x": np.r_[Y0, 0.0, 0.0, 0.0]}
        est.bind(lambda: (state["x"], 6.0))
    return est


@pytest.mark.parametrize("name", estimators.names())
def test_estimate_shapes_and_types(name):
    for e in _drive(_make(name), n=20):
        assert isinstance(e.state, np.ndarray) and e.state.shape == (6,)
        assert e.state.dtype == np.float64
        assert isinstance(e.mass, float) and np.isfinite(e.mass)
        if e.covariance is not None:
            assert e.covariance.shape == (7, 7)
            np.testing.assert_allclose(e.covariance, e.covariance.T, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", estimators.names())
def test_deterministic_under_identical_inputs(name):
    a, b = _drive(_make(name)), _drive(_make(name))
    np.testing.assert_array_equal(np.array([e.state for e in a]), np.array([e.state for e in b]))
    assert [e.mass for e in a] == [e.mass for e in b]


@pytest.mark.parametrize("name", estimators.names())
def test_nan_sample_is_counted_and_does_not_poison_the_estimate(name):
    est = _make(name)
    out = _drive(est, nan_at=(10, 11, 200))
    assert est.nan_samples == 3
    assert all(np.all(np.isfinite(e.state)) and np.isfinite(e.mass) for e in out)


@pytest.mark.parametrize("name", estimators.names())
def test_reset_really_resets(name):
    """A reset forgets the state, the mass and the NaN count of the previous run (§5)."""
    est = _make(name)
    first = _drive(est, nan_at=(10,))
    assert est.nan_samples == 1
    second = _drive(est, nan_at=(10,))  # the same estimator, reset and driven again
    assert est.nan_samples == 1  # not 2: the counter was zeroed by the reset
    np.testing.assert_array_equal(np.array([e.state for e in first]),
                                  np.array([e.state for e in second]))
    assert [e.mass for e in first] == [e.mass for e in second]
    fresh = _drive(_make(name), nan_at=(10,))  # and both equal a never-used estimator's
    np.testing.assert_array_equal(np.array([e.state for e in first]),
                                  np.array([e.state for e in fresh]))
    assert [e.mass for e in first] == [e.mass for e in fresh]


@pytest.mark.parametrize("name", [n for n in estimators.names() if n != "oracle"])
def test_measurements_move_the_estimate(name):
    """An estimator that ignored y would pass the tests above; this one it would not."""
    a, b = _make(name), _make(name)
    a.reset(Y0)
    b.reset(Y0)
    u = np.array([0.0, 0.0])
    for k in range(50):
        ea = a.update((k + 1) * 1e-3, Y0, u)
        eb = b.update((k + 1) * 1e-3, Y0 + np.array([0.01, 0.0, 0.0]), u)
    assert eb.state[0] - ea.state[0] > 1e-3


@pytest.mark.parametrize(
    ("name", "option"),
    [(n, o) for n in estimators.names() for o in estimators.get(n).OPTIONS],
)
def test_boolean_option_is_rejected_naming_it(name, option):
    """``theta = true`` in a suite file is not 1.0: every numeric option refuses booleans."""
    with pytest.raises(ValueError, match=rf"{option!r}.*True"):
        _make(name, **{option: True}).reset(Y0)
