"""The Cramér–Rao bound on the mass (benchmarks/crb.py, docs/model.md §8.1)."""

import dataclasses

import numpy as np
import pytest

from benchmarks.cases import get_case
from benchmarks.crb import mass_bound, mass_bound_fisher, sensitivities
from benchmarks.runner import EstimatorSpec, simulate
from plant import MassSchedule, Simulator
from plant.errors import InputError


@pytest.fixture(scope="module")
def truth():
    """The true trajectory of noise_only, shadow mode (the oracle drives the plant), 2 s."""
    case = dataclasses.replace(get_case("noise_only"), horizon=2.0)
    run = simulate(case, [EstimatorSpec("oracle", "oracle")], seed=0, mode="shadow")[0]
    return case, run.series


def test_the_variational_sensitivities_match_finite_differences_of_the_simulator(truth):
    case, s = truth
    S = sensitivities(s.x, s.u, 6.0, case.dt, case.params)

    def outputs(x0, mass):
        sim = Simulator(case.params, dt=case.dt, x0=x0, mass=MassSchedule(mass))
        ys = [sim.reset(0)]
        for k in range(s.n - 1):  # the recorded inputs, open loop
            ys.append(sim.step(s.u[k]))
        return np.array(ys)

    theta = np.concatenate([s.x[0], [6.0]])
    for j in range(7):
        h = 1e-6 * max(1.0, abs(theta[j]))
        plus, minus = theta.copy(), theta.copy()
        plus[j] += h
        minus[j] -= h
        fd = (outputs(plus[:6], plus[6]) - outputs(minus[:6], minus[6])) / (2 * h)
        for k in (10, 500, 1000, s.n - 1):
            scale = max(np.max(np.abs(S[k, :, j])), 1e-9)
            np.testing.assert_allclose(S[k, :, j], fd[k], rtol=0, atol=1e-5 * scale)


def test_covariance_form_equals_the_fisher_definition(truth):
    case, s = truth
    fisher = mass_bound_fisher(s.x, s.u, s.mass, case.noise_power, case.dt, case.params)
    riccati = mass_bound(s.x, s.u, s.mass, case.noise_power, case.dt, case.params)
    assert np.isnan(fisher[0]) and np.isfinite(fisher[-1])
    ok = np.isfinite(fisher) & (np.arange(s.n) >= 100)
    np.testing.assert_allclose(riccati[ok], fisher[ok], rtol=1e-4)
    assert np.all(np.diff(riccati) <= 1e-12 * riccati[:-1])  # information only accumulates


def test_the_bound_does_not_depend_on_the_uninformative_prior(truth):
    case, s = truth
    args = (s.x, s.u, s.mass, case.noise_power, case.dt, case.params)
    a, b = mass_bound(*args, prior_std=1e3), mass_bound(*args, prior_std=1e5)
    late = s.t >= 0.5
    np.testing.assert_allclose(a[late], b[late], rtol=1e-6)


def test_more_noise_gives_a_proportionally_higher_bound(truth):
    case, s = truth
    args = (s.x, s.u, s.mass)
    low = mass_bound(*args, case.noise_power, case.dt, case.params, prior_std=1e5)
    high = mass_bound(*args, np.asarray(case.noise_power) * 4.0, case.dt, case.params,
                      prior_std=1e5)
    late = s.t >= 0.5  # linear-Gaussian in the noise: std scales with sqrt(power)
    np.testing.assert_allclose(high[late], 2.0 * low[late], rtol=1e-5)


def test_bad_inputs_are_refused(truth):
    case, s = truth
    steps = s.mass.copy()
    steps[100:] = 8.0
    with pytest.raises(InputError, match="constant mass"):
        mass_bound(s.x, s.u, steps, case.noise_power, case.dt, case.params)
    with pytest.raises(InputError, match="power > 0"):
        mass_bound(s.x, s.u, s.mass, 0.0, case.dt, case.params)
