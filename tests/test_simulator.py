"""The common plant interface: timing, delays, sensor noise, dropout, validation (§5, §7)."""

import copy

import numpy as np
import pytest

from plant import Disturbance, MassSchedule, Reference, Simulator
from plant.kernels import plant_rhs

U_SEQ = np.column_stack([np.sin(np.arange(60) * 0.3), np.cos(np.arange(60) * 0.2)])


def _outputs(sim, inputs):
    ys = [sim.reset(seed=1)]
    states = [sim.state]
    for u in inputs:
        ys.append(sim.step(u))
        states.append(sim.state)
    return np.array(ys), np.array(states)


@pytest.mark.parametrize("k", [1, 5, 10])
def test_output_delay_shifts_by_exactly_k_samples(params, k):
    y0, x0 = _outputs(Simulator(params), U_SEQ)
    yk, xk = _outputs(Simulator(params, output_delay=k * 1e-3), U_SEQ)
    np.testing.assert_array_equal(xk, x0)  # the truth is not delayed
    np.testing.assert_array_equal(yk[k:], y0[:-k])
    np.testing.assert_array_equal(yk[:k], np.tile(x0[0, :3], (k, 1)))


@pytest.mark.parametrize("k", [1, 5, 10])
def test_input_delay_shifts_by_exactly_k_samples(params, k):
    _, x_ref = _outputs(Simulator(params), np.vstack([np.zeros((k, 2)), U_SEQ]))
    sim = Simulator(params, input_delay=k * 1e-3)
    _, x_del = _outputs(sim, np.vstack([U_SEQ, np.zeros((k, 2))]))
    np.testing.assert_array_equal(x_del, x_ref)


def test_noise_std_matches_power_over_dt(params):
    dt, power = 1e-3, np.array([1e-8, 4e-8, 2.5e-9])
    sim = Simulator(params, dt=dt, noise_power=power, x0=np.zeros(6))
    ys = [sim.reset(seed=7)] + [sim.step([0.0, 0.0]) for _ in range(100_000 - 1)]
    std = np.std(np.array(ys), axis=0)
    np.testing.assert_allclose(std, np.sqrt(power / dt), rtol=0.03)


def test_noise_is_reproducible_and_seeded(params):
    def seq(seed):
        sim = Simulator(params, noise_power=1e-8)
        return np.array([sim.reset(seed=seed)] + [sim.step([0.1, 0.0]) for _ in range(200)])

    a, b, c = seq(11), seq(11), seq(12)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_missing_samples_are_nan_and_the_truth_goes_on(params):
    sim = Simulator(params, missing_samples=[0, 3])
    ys = [sim.reset()] + [sim.step([0.0, 0.0]) for _ in range(5)]
    assert np.isnan(ys[0]).all() and np.isnan(ys[3]).all()
    assert all(np.isfinite(ys[k]).all() for k in (1, 2, 4, 5))
    assert np.isfinite(sim.state).all()


def test_dropout_rate_is_seeded_and_about_right(params):
    sim = Simulator(params, dropout_rate=0.2, x0=np.zeros(6))
    ys = np.array([sim.reset(seed=5)] + [sim.step([0.0, 0.0]) for _ in range(9999)])
    frac = np.isnan(ys[:, 0]).mean()
    assert 0.18 < frac < 0.22


def test_deepcopy_mid_run_continues_identically_and_independently(params):
    """A deep copy (``__getstate__``/``__setstate__``) has its own buffer and random streams."""
    sim = Simulator(params, noise_power=1e-8, dropout_rate=0.1, input_delay=3e-3,
                    output_delay=2e-3, mass=MassSchedule(6.0, ((0.9, 7.0),)),
                    disturbance=Disturbance(amplitude=(0.1, 0.1, 0.05),
                                            frequency=(1.0, 1.0, 2.0), phase=(0.0, 1.5, 0.0)))
    sim.reset(seed=4)
    rng = np.random.default_rng(0)
    inputs = rng.normal(0.0, 0.5, (2400, 2))
    for u in inputs[:700]:
        sim.step(u)
    twin = copy.deepcopy(sim)
    assert twin.k == sim.k == 700
    ya, yb, xa, xb = [], [], [], []
    for u in inputs[700:]:  # interleaved, across the 1024-sample block of random numbers
        ya.append(sim.step(u))
        yb.append(twin.step(u))
        xa.append(sim.state)
        xb.append(twin.state)
    np.testing.assert_array_equal(np.array(ya), np.array(yb))  # NaN (dropout) where equal
    np.testing.assert_array_equal(np.array(xa), np.array(xb))
    assert np.isnan(np.array(ya)).any() and sim.mass == twin.mass == 7.0
    np.testing.assert_array_equal(sim.applied_input, twin.applied_input)


def test_mass_schedule_steps_at_the_given_time(params):
    sim = Simulator(params, mass=MassSchedule(6.0, ((0.01, 8.0),)))
    sim.reset()
    masses = []
    for _ in range(20):
        masses.append(sim.mass)
        sim.step([0.0, 0.0])
    assert masses[:10] == [6.0] * 10 and masses[10:] == [8.0] * 10


def test_disturbance_enters_the_accelerations(params):
    d = Disturbance(amplitude=(0.1, 0.2, 0.3), frequency=(1.0, 0.0, 2.0), phase=(0.0, 1.0, 0.0))
    x, u, p = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]), np.array([1.0, -1.0]), params.as_array()
    for t in (0.0, 0.7, 3.0):
        with_d = plant_rhs(x, u, 6.0, p, d.as_array(), t)
        without = plant_rhs(x, u, 6.0, p, Disturbance().as_array(), t)
        expected = [0.1 * np.sin(t), 0.2 * np.sin(1.0), 0.3 * np.sin(2 * t)]
        np.testing.assert_allclose(with_d - without, np.r_[0, 0, 0, expected], atol=1e-15)
        np.testing.assert_allclose(d(t), expected, atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": -1e-3}, "dt"),
        ({"input_delay": 1.5e-3}, "input_delay"),
        ({"output_delay": -1e-3}, "output_delay"),
        ({"noise_power": -1e-8}, "noise_power"),
        ({"noise_power": float("nan")}, "noise_power"),
        ({"mass": 3.0}, "mass"),
        ({"mass": MassSchedule(6.0, ((5.0, 8.0), (2.0, 9.0)))}, "mass.steps"),
        ({"x0": [0.0] * 5}, "x0"),
        ({"dropout_rate": 1.0}, "dropout_rate"),
        ({"missing_samples": [-1]}, "missing_samples"),
    ],
)
def test_bad_simulator_options_name_the_field(params, kwargs, field):
    with pytest.raises(ValueError, match=field):
        Simulator(params, **kwargs)


def test_step_rejects_bad_input(params):
    sim = Simulator(params)
    with pytest.raises(ValueError, match="u must be"):
        sim.step([np.nan, 0.0])


def test_reference_profile_and_derivatives():
    ref = Reference()
    t = np.arange(0, 20, 1e-3)
    q, qd, qdd = ref.at(t)
    assert q[-1, 0] == pytest.approx(ref.distance, abs=1e-6)
    assert q[-1, 2] == pytest.approx(ref.yaw_step, abs=1e-6)
    assert np.all(q[:, 1] == 0)
    assert np.max(qd[:, 0]) == pytest.approx(ref.speed, rel=1e-3)
    # derivatives agree with finite differences of the positions
    np.testing.assert_allclose(np.gradient(q[:, 0], t), qd[:, 0], atol=1e-5)
    np.testing.assert_allclose(np.gradient(qd[:, 0], t), qdd[:, 0], atol=1e-4)
    smooth = np.abs(t - ref.yaw_time) > 2e-3  # q_r'' of a filtered step jumps at the step
    np.testing.assert_allclose(np.gradient(q[:, 2], t)[smooth], qd[smooth, 2], atol=2e-5)
    np.testing.assert_allclose(np.gradient(qd[:, 2], t)[smooth], qdd[smooth, 2], atol=1e-3)
    assert q[int(0.999 / 1e-3), 0] == 0.0 and q[int(3.999 / 1e-3), 2] == 0.0


def test_reference_generator_matches_vectorised(params):
    ref = Reference(speed=0.3, cruise_time=2.0)
    gen = list(ref.samples(0.01, 500))
    q, qd, qdd = ref.at(np.arange(500) * 0.01)
    np.testing.assert_array_equal(np.array([g[0] for g in gen]), q)
    np.testing.assert_array_equal(np.array([g[2] for g in gen]), qdd)


@pytest.mark.parametrize("field", ["accel_time", "filter_tau", "start", "cruise_time"])
def test_reference_rejects_bad_profile(field):
    with pytest.raises(ValueError, match=field):
        Reference(**{field: -1.0})


def test_work_arrays_follow_their_layout(params):
    """Floats in a float64 array, integers in an int64 one, both laid out by name."""
    from plant import sim_buffer as sb

    sim = Simulator(params, mass=MassSchedule(6.0, ((0.002, 7.0),)), input_delay=2e-3,
                    output_delay=1e-3, missing_samples=[4, 2], noise_power=1e-8)
    fl, il = sim._layouts
    fw, iw = sim._fw, sim._iw
    assert fw.dtype == np.float64 and fw.shape == (fl.length,)
    assert iw.dtype == np.int64 and iw.shape == (il.length,)
    # the kernels' constant offsets are those of the heads of both layouts
    for head, lay in ((sb.SIM_FLOAT, fl), (sb.SIM_INT, il)):
        assert lay.names[:len(head.names)] == head.names
        assert all(lay.offset(n) == head.offset(n) for n in head.names)
    for region in sb.FLOAT_REGIONS:
        assert iw[il.offset(f"off_{region}")] == fl.offset(region)
    for region in sb.INT_REGIONS:
        assert iw[il.offset(f"off_{region}")] == il.offset(region)
    np.testing.assert_array_equal(fl.view(fw, "p"), params.as_array())
    np.testing.assert_array_equal(fl.view(fw, "masses"), [6.0, 7.0])
    np.testing.assert_array_equal(fl.view(fw, "noise_std"), np.full(3, np.sqrt(1e-8 / 1e-3)))
    np.testing.assert_array_equal(il.view(iw, "steps"), [2, sb.K_NEVER])
    np.testing.assert_array_equal(il.view(iw, "missed"), [2, 4, sb.K_NEVER])
    assert [iw[il.offset(n)] for n in ("n_in", "n_out", "n_steps", "n_miss")] == [3, 2, 1, 2]
    masses = []
    for _ in range(3):
        masses.append(sim.mass)
        sim.step([0.0, 0.0])
    assert masses == [6.0, 6.0, 7.0] and iw[sb.IW_K] == sim.k == 3
