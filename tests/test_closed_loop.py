"""Closed-loop claims of the paper (§9) and the controller finding of §4."""

import numpy as np
import pytest

from benchmarks.cases import get_case
from benchmarks.metrics import compute_metrics
from benchmarks.runner import PSI_DIVERGED, EstimatorSpec, simulate


def _run(case, label="ahgo", name="ahgo", seed=0, gains="lqr", **options):
    res = simulate(get_case(case), [EstimatorSpec(label, name, options)], seed=seed,
                   gains=gains)[0]
    return res, compute_metrics(res)


@pytest.fixture(scope="module")
def nominal():
    return _run("nominal")


def test_closed_loop_ahgo_tracks_on_nominal(nominal):
    res, m = nominal
    assert res.status == "ok" and res.t_end == pytest.approx(20.0)
    assert m["psi_max"] < 0.1
    assert m["track_x_rms"] < 0.1
    assert m["mass_final_err_pct"] < 1.0


def test_lqr_controller_with_oracle_meets_the_spec():
    """§4: exact states and mass track with max |x - x_r| about 0.15 m and |psi| < 0.06 rad."""
    res, m = _run("nominal", "oracle", "oracle")
    assert res.status == "ok"
    assert 0.10 < m["track_x_max"] < 0.20
    assert m["psi_max"] < 0.06
    assert m["track_delta_max"] < 0.01


@pytest.mark.parametrize("lam", [2.0, 5.0, 20.0])
def test_isotropic_gains_diverge_even_with_the_oracle(lam):
    """§4 finding: the paper's isotropic gains leave an unstable unactuated direction."""
    res = simulate(get_case("nominal"), [EstimatorSpec("oracle", "oracle")],
                   gains="isotropic", controller_options={"lam": lam})[0]
    assert res.status == "diverged"
    assert "psi" in res.message
    assert res.t_end < 20.0


def test_noise_makes_the_mass_noisier_at_higher_gain():
    """C4: std of rhô after 10 s is larger with θ = 20 than θ = 10."""
    _, m10 = _run("disturbance_noise", theta=10.0)
    _, m20 = _run("disturbance_noise", theta=20.0)
    assert m10["psi_max"] < 0.1 and m20["psi_max"] < 0.1
    assert m20["mass_std_after10"] > m10["mass_std_after10"]


def test_small_delay_barely_changes_tracking(nominal):
    """C5: x tracking RMS under 10 ms delays within 20 % of nominal."""
    _, m_nom = nominal
    res, m_del = _run("delay_10ms")
    assert res.status == "ok"
    assert abs(m_del["track_x_rms"] - m_nom["track_x_rms"]) < 0.2 * m_nom["track_x_rms"]


def test_mass_step_is_tracked_by_the_ahgo():
    res, m = _run("mass_step")
    assert res.status == "ok"
    assert res.series.mass[-1] == 8.0
    assert m["mass_final_err_pct"] < 2.0
    assert m["mass_settle_s"] > 10.0  # it had to re-converge after the step


def test_estimator_exception_is_an_error_status_not_a_crash(monkeypatch):
    from estimators.hgo import HighGainObserver

    calls = {"n": 0}
    original = HighGainObserver.update

    def broken(self, t, y, u):
        calls["n"] += 1
        if calls["n"] == 100:
            raise FloatingPointError("boom")
        return original(self, t, y, u)

    monkeypatch.setattr(HighGainObserver, "update", broken)
    res = simulate(get_case("nominal"), [EstimatorSpec("hgo", "hgo")])[0]
    assert res.status == "error"
    assert "FloatingPointError: boom" in res.message
    assert res.t_end == pytest.approx(0.099)


def test_shadow_estimator_error_leaves_the_others_running(monkeypatch):
    from estimators.hgo import HighGainObserver

    def broken(self, t, y, u):
        raise RuntimeError("always")

    monkeypatch.setattr(HighGainObserver, "update", broken)
    case = get_case("nominal")
    res = {r.estimator: r for r in simulate(
        case, [EstimatorSpec("hgo", "hgo"), EstimatorSpec("ahgo", "ahgo")], mode="shadow")}
    assert res["hgo"].status == "error" and "always" in res["hgo"].message
    assert res["ahgo"].status == "ok" and res["ahgo"].t_end == pytest.approx(20.0)


def test_diverging_run_reports_time_and_metrics_of_the_truncated_series():
    """§8: the run stops at the first sample with |psi| > 1 rad; metrics cover what ran."""
    res, m = _run("mass_step", "hgo", "hgo")
    s = res.series
    assert res.status == "diverged" and "psi" in res.message
    assert 10.0 < res.t_end < 25.0  # after the mass step, before the horizon
    # the last recorded sample is the diverged one, and only that one
    assert abs(s.x[-1, 1]) > PSI_DIVERGED
    assert np.all(np.abs(s.x[:-1, 1]) <= PSI_DIVERGED)
    n = int(round(res.t_end / 1e-3)) + 1
    assert s.n == n and {len(v) for v in s.arrays().values()} == {n}
    assert s.t[-1] == pytest.approx(res.t_end)
    assert len(res.update_s) == n - 1
    # metrics over the truncated series, not the planned horizon
    e_x = s.x[:, 0] - s.q_r[:, 0]
    assert m["track_x_rms"] == pytest.approx(np.sqrt(np.mean(e_x**2)), rel=1e-12)
    assert m["psi_max"] == pytest.approx(abs(s.x[-1, 1]), rel=1e-12)
    assert m["mass_final_err_kg"] == pytest.approx(3.0)  # the HGO keeps 5 kg, M(T) = 8 kg
    assert m["mass_settle_s"] == np.inf
