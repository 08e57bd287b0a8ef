"""Claims of §9 declared with their runs, judged on hand-made results tables."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from benchmarks.metrics import METRICS
from benchmarks.series import RunSeries
from reports.claims import (
    CLAIM_BY_ID,
    CLAIMS,
    FAILS,
    HOLDS,
    MASS_ERR_C3,
    MASS_ERR_C5,
    NOT_MEASURED,
    ClaimResult,
    NotEvaluated,
    evaluate_claim,
    evaluate_claims,
    true_velocity_rms,
)
from reports.rows import GAINS, LAM, RowSpec, annotate, label_of, select


def row(case, label, mode, seed=0, status="ok", name=None, options=None, controller=None,
        **metrics):
    out = {"case": case, "estimator": label, "mode": mode, "seed": seed, "status": status,
           "message": "", "t_end": 20.0, **{m: math.nan for m in METRICS},
           "options": json.dumps({"name": name or label, **(options or {})})}
    if controller is not None:
        out["controller"] = json.dumps(controller)
    out.update(metrics)
    return out


def frame(*rows, manifest=None):
    return annotate(pd.DataFrame(list(rows)), manifest or {})


def judge(claim_id, df, loader=lambda *key: None):
    return evaluate_claim(CLAIM_BY_ID[claim_id], df, loader)


def test_every_claim_declares_its_rows():
    assert [c.id for c in CLAIMS] == ["C1", "C2", "C3", "C4", "C5", "C6", "C6 (UKF)"]
    for c in CLAIMS:
        assert c.rows and all(isinstance(r, RowSpec) for r in c.rows)
    assert CLAIM_BY_ID["C4"].rows[1] == RowSpec("disturbance_noise", "ahgo", "closed",
                                                (("theta", 20.0),))


def test_rows_are_found_by_name_and_options_not_by_label():
    df = frame(row("dn", "ahgo", "closed"),
               row("dn", "fast", "closed", name="ahgo", options={"theta": 20}),
               row("dn", "slow", "closed", name="ahgo", options={"mu": 0.5}),
               row("dn", "ten", "closed", name="ahgo", options={"theta": 10.0}))
    theta20 = RowSpec("dn", "ahgo", "closed", (("theta", 20.0),))
    assert label_of(df, theta20) == "fast"
    assert label_of(df, RowSpec("dn", "ahgo", "closed", (("mu", 0.5),))) == "slow"
    # the default θ = 10 given explicitly is the default run: the first label is taken
    default = RowSpec("dn", "ahgo", "closed")
    assert list(select(df.iloc[::-1], default)["estimator"]) == ["ten"]
    assert label_of(df, default) == "ahgo"
    assert label_of(df, RowSpec("dn", "ahgo", "shadow")) is None
    assert theta20.describe() == "dn/ahgo (theta = 20)/closed"


def test_identity_falls_back_to_the_manifest_for_older_rows():
    raw = pd.DataFrame([{"case": "c", "estimator": "hi", "mode": "closed", "seed": 0,
                         "options": math.nan}])
    manifest = {"estimators": {"hi": {"name": "ahgo", "options": {"theta": 20.0}}},
                "controller_gains": "isotropic", "controller_options": {"lam": 5.0}}
    df = annotate(raw, manifest)
    assert label_of(df, RowSpec("c", "ahgo", "closed", (("theta", 20.0),), "isotropic")) == "hi"
    assert df[GAINS].iloc[0] == "isotropic" and df[LAM].iloc[0] == 5.0
    # no options, no manifest: the label is the name; no controller: the default LQR
    bare = annotate(raw, {})
    assert label_of(bare, RowSpec("c", "hi", "closed")) == "hi"


def test_rows_of_another_controller_are_not_the_claims_rows():
    iso = {"gains": "isotropic", "lam": 5.0}
    df = frame(row("nominal", "ahgo", "closed", controller=iso, track_x_rms=0.01,
                   psi_max=0.01))
    assert isinstance(judge("C1", df), NotEvaluated)
    df = frame(row("nominal", "ahgo", "closed", controller={"gains": "lqr"}, track_x_rms=0.01,
                   psi_max=0.01))
    assert judge("C1", df).verdict == HOLDS


def test_absent_rows_make_a_claim_not_evaluated():
    df = frame(row("nominal", "ahgo", "closed", track_x_rms=0.05, psi_max=0.05,
                   mass_end_err_pct=0.1, mass_final_err_pct=0.1, mass_settle_s=1.0))
    judged, absent = evaluate_claims(df, lambda *key: None)
    assert [r.claim for r in judged] == ["C1", "C3"]
    assert [a.claim for a in absent] == ["C2", "C4", "C5", "C6", "C6 (UKF)"]
    c4 = next(a for a in absent if a.claim == "C4")
    assert c4.absent == ("disturbance_noise/ahgo/closed",
                         "disturbance_noise/ahgo (theta = 20)/closed")


def test_c1_holds_fails():
    good = frame(row("nominal", "ahgo", "closed", track_x_rms=0.05, psi_max=0.05))
    assert judge("C1", good).verdict == HOLDS
    bad = frame(row("nominal", "ahgo", "closed", track_x_rms=0.05, psi_max=0.05),
                row("nominal", "ahgo", "closed", seed=1, track_x_rms=0.15, psi_max=0.05))
    assert judge("C1", bad).verdict == FAILS
    diverged = frame(row("nominal", "ahgo", "closed", status="diverged", track_x_rms=0.01,
                         psi_max=0.01))
    assert judge("C1", diverged).verdict == FAILS
    assert isinstance(judge("C1", frame(row("nominal", "hgo", "closed"))), NotEvaluated)


def _series(velocity) -> RunSeries:
    t = np.linspace(0.0, 5.0, 501)
    n = t.size
    x = np.zeros((n, 6))
    x[:, 3:] = velocity
    z3 = np.zeros((n, 3))
    return RunSeries(t=t, x=x, mass=np.full(n, 6.0), u=np.zeros((n, 2)), y=z3, x_hat=x,
                     mass_hat=np.full(n, 6.0), q_r=z3, qd_r=z3, qdd_r=z3)


def test_c2_uses_the_true_velocity_rms_of_the_series():
    rms = true_velocity_rms(_series([1.0, -2.0, 0.5]))
    np.testing.assert_allclose(rms, [1.0, 2.0, 0.5])
    loader = lambda *key: _series([1.0, 1.0, 1.0])  # noqa: E731
    small = frame(row("nominal", "ahgo", "shadow", vel_x_rms=0.01, vel_psi_rms=0.05,
                      vel_delta_rms=0.09))
    assert judge("C2", small, loader).verdict == HOLDS
    large = frame(row("nominal", "ahgo", "shadow", vel_x_rms=0.01, vel_psi_rms=0.2,
                      vel_delta_rms=0.01))
    assert judge("C2", large, loader).verdict == FAILS
    missing = judge("C2", small)
    assert missing.verdict == NOT_MEASURED and "series of nominal/ahgo/shadow/seed 0" in \
        missing.measured


def test_c3_judges_the_mean_of_the_last_two_seconds():
    assert MASS_ERR_C3 == 1.0
    held = judge("C3", frame(row("nominal", "ahgo", "closed", mass_end_err_pct=0.3,
                                 mass_final_err_pct=1.4, mass_settle_s=2.0)))
    assert held.verdict == HOLDS                       # the last sample alone would fail it
    assert "mass_end_err_pct = 0.3 % (mass_final_err_pct = 1.4 %)" in held.measured
    assert judge("C3", frame(row("nominal", "ahgo", "closed", mass_end_err_pct=3.0,
                                 mass_final_err_pct=0.2, mass_settle_s=2.0))).verdict == FAILS
    assert judge("C3", frame(row("nominal", "ahgo", "closed", mass_end_err_pct=math.nan)
                             )).verdict == FAILS


def _c4_rows(std10, std20, track20=0.05, high_label="ahgo_hi"):
    rows = [row("nominal", "ahgo", "closed", mass_std_after10=0.01)]
    for seed in range(2):
        rows.append(row("disturbance_noise", "ahgo", "closed", seed, track_x_rms=0.07,
                        psi_max=0.06, mass_std_after10=std10))
        rows.append(row("disturbance_noise", high_label, "closed", seed, name="ahgo",
                        options={"theta": 20.0}, track_x_rms=track20, psi_max=0.06,
                        mass_std_after10=std20))
    return frame(*rows)


def test_c4():
    held = judge("C4", _c4_rows(1.0, 3.0))
    assert held.verdict == HOLDS and "θ = 20 (ahgo_hi)" in held.measured
    assert judge("C4", _c4_rows(3.0, 1.0)).verdict == FAILS           # θ = 20 not noisier
    assert judge("C4", _c4_rows(1.0, 3.0, track20=0.2)).verdict == FAILS  # tracking lost
    assert judge("C4", _c4_rows(0.001, 3.0)).verdict == FAILS        # not noisier than nominal
    df = _c4_rows(1.0, 3.0)
    assert isinstance(judge("C4", df[df["estimator"] != "ahgo_hi"]), NotEvaluated)


def _c5_rows(x10, end10=0.3, final10=0.3):
    return frame(row("nominal", "ahgo", "closed", track_x_rms=0.064),
                 row("delay_5ms", "ahgo", "closed", track_x_rms=0.066, mass_end_err_pct=0.2,
                     mass_final_err_pct=0.2),
                 row("delay_10ms", "ahgo", "closed", track_x_rms=x10,
                     mass_end_err_pct=end10, mass_final_err_pct=final10))


def test_c5():
    assert MASS_ERR_C5 == MASS_ERR_C3 == 1.0  # "barely changes rhô": rhô still converges (C3)
    held = judge("C5", _c5_rows(0.07))
    assert isinstance(held, ClaimResult) and held.verdict == HOLDS
    assert "mass_end_err_pct < 1 % (the C3 criterion" in CLAIM_BY_ID["C5"].definition
    assert judge("C5", _c5_rows(0.09)).verdict == FAILS
    assert judge("C5", _c5_rows(0.065, end10=8.0)).verdict == FAILS
    # the measured delay_10ms case: tracking within 20 % but rhô off by 4.6 %: it does not hold
    assert judge("C5", _c5_rows(0.065, end10=4.6)).verdict == FAILS
    # judged on the last 2 s, not on the last sample
    assert judge("C5", _c5_rows(0.065, end10=0.99, final10=4.6)).verdict == HOLDS
    partial = _c5_rows(0.07)
    result = judge("C5", partial[partial["case"] != "delay_10ms"])
    assert isinstance(result, NotEvaluated) and result.absent == ("delay_10ms/ahgo/closed",)


@pytest.mark.parametrize("est, claim", [("ekf", "C6"), ("ukf", "C6 (UKF)")])
def test_c6(est, claim):
    fails = frame(row("nominal", est, "closed", mass_final_err_pct=12.0),
                  row("nominal", est, "shadow", status="diverged", t_end=3.0))
    assert judge(claim, fails).verdict == HOLDS
    converges = frame(row("nominal", est, "closed", mass_final_err_pct=12.0),
                      row("nominal", est, "shadow", mass_final_err_pct=0.4))
    result = judge(claim, converges)
    assert result.claim == claim and result.verdict == FAILS
    assert isinstance(judge(claim, converges.iloc[:1]), NotEvaluated)
