"""The markdown report: sections, figures, claims (model.md §4, §8, §9)."""

import math
import re
import shutil

import numpy as np
import pandas as pd
import pytest

import reports.tables as tables_mod
from benchmarks.cli import main
from benchmarks.metrics import METRIC_BY_NAME, METRICS
from benchmarks.results import COLUMNS, series_path
from benchmarks.series import RunSeries
from plant import RobotParams
from reports.claims import (
    FAILS,
    HOLDS,
    MASS_ERR_C3,
    MASS_ERR_C5,
    NOT_MEASURED,
    claim_c1,
    claim_c2,
    claim_c3,
    claim_c4,
    claim_c5,
    claim_c6,
    closed_loop_eigenvalues,
    true_velocity_rms,
)
from reports.figures import (
    SeriesStore,
    derived_estimates,
    estimator_colors,
    new_figure,
    save_figure,
)
from reports.report import SECTIONS, build_report
from reports.tables import SUMMARY, heading, markdown_table, mean_std, nees_bounds

PNG = b"\x89PNG\r\n\x1a\n"
# named "nominal" so that the paper's nominal figures (Figs 2-10) are drawn
SHORT = """
horizon = 2.0
[sensor]
noise_power = 1e-8
"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    base = tmp_path_factory.mktemp("report")
    case = base / "nominal.toml"
    case.write_text(SHORT)
    results = base / "results"
    common = ["run", "--case", str(case), "--estimator", "ahgo", "--estimator", "hgo",
              "--estimator", "oracle", "--seeds", "2", "--quiet", "--jobs", "1",
              "--out", str(results)]
    assert main(common) == 0
    assert main([*common, "--mode", "shadow"]) == 0
    path = build_report(results, base / "out")
    return path, path.read_text(encoding="utf-8")


def test_report_has_every_section(report):
    path, text = report
    assert path.name == "REPORT.md"
    for title in SECTIONS:
        assert f"\n## {title}\n" in text
    assert "not recoverable" in text and "ours" in text
    assert "All 12 runs finished with status ok." in text
    for est in ("ahgo", "hgo", "oracle"):
        assert f"| nominal | {est} | 2/2 |" in text


def test_report_figures_exist_and_are_png(report):
    path, text = report
    links = re.findall(r"!\[[^\]]*\]\((figures/[^)]+\.png)\)", text)
    assert len(links) >= 11
    for link in links:
        png = path.parent / link
        data = png.read_bytes()
        assert data.startswith(PNG) and len(data) > 5000, link
    names = {p.name for p in (path.parent / "figures").iterdir()}
    assert {"fig02_x_tracking.png", "fig10_inertia_com.png", "cmp_mass_nominal.png",
            "cmp_track_nominal.png"} <= names
    # cases that were not run are skipped with the reason, not drawn
    assert "`fig12_noise_mass` not drawn" in text and "`fig15_delay_mass` not drawn" in text
    # every figure has a caption
    assert len(re.findall(r"^\*Figure \d+: .+\*$", text, flags=re.M)) == len(links)


def test_report_claims_not_measured_without_rows(report):
    _, text = report
    rows = {line.split("|")[1].strip(): line for line in text.splitlines()
            if re.match(r"\| C\d", line)}
    assert set(rows) == {"C1", "C2", "C3", "C4", "C5", "C6", "C6 (UKF)"}
    for claim in ("C4", "C5", "C6", "C6 (UKF)"):
        assert f"**{NOT_MEASURED}**" in rows[claim], rows[claim]
    for claim in ("C1", "C2", "C3"):
        assert f"**{NOT_MEASURED}**" not in rows[claim], rows[claim]


def test_report_controller_finding(report):
    _, text = report
    section = text.split(f"## {SECTIONS[4]}")[1].split("\n## ")[0]
    assert section.count("| isotropic |") == 4 and "| lqr |" in section
    assert section.count("diverged at t =") == 4


def test_metric_headings_and_legend_come_from_the_records(report):
    _, text = report
    assert not hasattr(tables_mod, "METRIC_UNITS")
    summary = text.split(f"\n## {SECTIONS[2]}\n")[1].split("\n## ")[0]
    assert "| case | estimator | ok/total | " + " | ".join(heading(m) for m in SUMMARY) \
        in summary
    for m in SUMMARY:
        rec = METRIC_BY_NAME[m]
        assert f"- **{rec.title}** (`{m}`, {rec.unit}, {rec.window}): {rec.doc}" in summary
    cases = text.split(f"\n## {SECTIONS[6]}\n")[1].split("\n## ")[0]
    for rec in METRIC_BY_NAME.values():
        assert f"- **{rec.title}** (`{rec.name}`, {rec.unit}, {rec.window}): {rec.doc}" in cases
        assert f"| {rec.title} | `{rec.name}` | {rec.unit} |" in cases
    assert heading("track_x_rms") == "x RMS (m)" and heading("update_us_mean") == "µs/update"
    assert heading("mass_final_err_pct") == "mass err end (%)"
    assert heading("nees_mean") == "mean NEES" and heading("no_such_column") == "no_such_column"


def test_report_of_an_empty_folder(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    (results / "results.csv").write_text(",".join(COLUMNS) + "\n")
    text = build_report(results, tmp_path / "out").read_text()
    for title in SECTIONS:
        assert f"## {title}" in text
    assert text.count(f"**{NOT_MEASURED}**") == 7
    with pytest.raises(FileNotFoundError):
        build_report(tmp_path / "nothing", tmp_path / "out2")


# ---------------------------------------------------------------- claims on hand-made rows


def row(case, est, mode, seed=0, status="ok", **metrics):
    out = {"case": case, "estimator": est, "mode": mode, "seed": seed, "status": status,
           "message": "", "t_end": 20.0, **{m: math.nan for m in METRICS}}
    out.update(metrics)
    return out


def frame(*rows):
    return pd.DataFrame(list(rows))


def test_c1_holds_fails_and_not_measured():
    good = frame(row("nominal", "ahgo", "closed", track_x_rms=0.05, psi_max=0.05))
    assert claim_c1(good).verdict == HOLDS
    bad = frame(row("nominal", "ahgo", "closed", track_x_rms=0.05, psi_max=0.05),
                row("nominal", "ahgo", "closed", seed=1, track_x_rms=0.15, psi_max=0.05))
    assert claim_c1(bad).verdict == FAILS
    diverged = frame(row("nominal", "ahgo", "closed", status="diverged", track_x_rms=0.01,
                         psi_max=0.01))
    assert claim_c1(diverged).verdict == FAILS
    assert claim_c1(frame(row("nominal", "hgo", "closed"))).verdict == NOT_MEASURED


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
    assert claim_c2(small, loader).verdict == HOLDS
    large = frame(row("nominal", "ahgo", "shadow", vel_x_rms=0.01, vel_psi_rms=0.2,
                      vel_delta_rms=0.01))
    assert claim_c2(large, loader).verdict == FAILS
    assert claim_c2(small, lambda *key: None).verdict == NOT_MEASURED
    assert claim_c2(frame(row("nominal", "ahgo", "closed")), loader).verdict == NOT_MEASURED


def test_c3():
    assert claim_c3(frame(row("nominal", "ahgo", "closed", mass_final_err_pct=0.3,
                              mass_settle_s=2.0))).verdict == HOLDS
    assert claim_c3(frame(row("nominal", "ahgo", "closed", mass_final_err_pct=3.0,
                              mass_settle_s=2.0))).verdict == FAILS
    assert claim_c3(frame(row("nominal", "ahgo", "closed", mass_final_err_pct=math.nan)
                          )).verdict == FAILS


def _c4_rows(std10, std20, track20=0.05):
    rows = [row("nominal", "ahgo", "closed", mass_std_after10=0.01)]
    for seed in range(2):
        rows.append(row("disturbance_noise", "ahgo", "closed", seed, track_x_rms=0.07,
                        psi_max=0.06, mass_std_after10=std10))
        rows.append(row("disturbance_noise", "ahgo_theta20", "closed", seed,
                        track_x_rms=track20, psi_max=0.06, mass_std_after10=std20))
    return frame(*rows)


def test_c4():
    assert claim_c4(_c4_rows(1.0, 3.0)).verdict == HOLDS
    assert claim_c4(_c4_rows(3.0, 1.0)).verdict == FAILS           # θ = 20 not noisier
    assert claim_c4(_c4_rows(1.0, 3.0, track20=0.2)).verdict == FAILS  # tracking lost
    assert claim_c4(_c4_rows(0.001, 3.0)).verdict == FAILS        # not noisier than nominal
    no_theta20 = _c4_rows(1.0, 3.0)
    no_theta20 = no_theta20[no_theta20["estimator"] != "ahgo_theta20"]
    assert claim_c4(no_theta20).verdict == NOT_MEASURED


def _c5_rows(x10, err10=0.3):
    return frame(row("nominal", "ahgo", "closed", track_x_rms=0.064),
                 row("delay_5ms", "ahgo", "closed", track_x_rms=0.066, mass_final_err_pct=0.2),
                 row("delay_10ms", "ahgo", "closed", track_x_rms=x10,
                     mass_final_err_pct=err10))


def test_c5():
    assert MASS_ERR_C5 == MASS_ERR_C3 == 1.0  # "barely changes rhô": rhô still converges (C3)
    held = claim_c5(_c5_rows(0.07))
    assert held.verdict == HOLDS
    assert "mass_final_err_pct < 1 % (the C3 criterion)" in held.definition
    assert claim_c5(_c5_rows(0.09)).verdict == FAILS
    assert claim_c5(_c5_rows(0.065, err10=8.0)).verdict == FAILS
    # the measured delay_10ms case: tracking within 20 % but rhô off by 4.6 %: it does not hold
    assert claim_c5(_c5_rows(0.065, err10=4.6)).verdict == FAILS
    assert claim_c5(_c5_rows(0.065, err10=0.99)).verdict == HOLDS
    partial = _c5_rows(0.07)
    result = claim_c5(partial[partial["case"] != "delay_10ms"])
    assert result.verdict == NOT_MEASURED and "delay_5ms: track_x_rms" in result.measured


def test_c6():
    fails = frame(row("nominal", "ekf", "closed", mass_final_err_pct=12.0),
                  row("nominal", "ekf", "shadow", status="diverged", t_end=3.0))
    assert claim_c6(fails).verdict == HOLDS
    converges = frame(row("nominal", "ekf", "closed", mass_final_err_pct=12.0),
                      row("nominal", "ekf", "shadow", mass_final_err_pct=0.4))
    assert claim_c6(converges).verdict == FAILS
    assert claim_c6(converges.iloc[:1]).verdict == NOT_MEASURED
    ukf = claim_c6(converges.replace({"ekf": "ukf"}), "ukf", claim="C6 (UKF)")
    assert ukf.claim == "C6 (UKF)" and ukf.verdict == FAILS


def test_closed_loop_eigenvalues_isotropic_unstable_lqr_stable():
    iso = closed_loop_eigenvalues("isotropic", 5.0)
    assert iso[0].real > 0.5
    assert closed_loop_eigenvalues("lqr")[0].real < 0.0


# ------------------------------------------------------------------------ tables, figures


def test_series_store_gives_run_series_or_the_reason(report, tmp_path):
    folder = shutil.copytree(report[0].parent.parent / "results", tmp_path / "s")
    store = SeriesStore(folder)
    s = store("nominal", "ahgo", "closed", 0)
    assert isinstance(s, RunSeries) and s.x.shape == (s.n, 6) and s.x.dtype == np.float64
    assert store.problem("nominal", "ahgo", "closed", 0) == ""
    series_path(folder, "nominal", "hgo", "closed", 0).write_bytes(b"not a zip")
    assert store("nominal", "hgo", "closed", 0) is None
    assert "not a readable series file" in store.problem("nominal", "hgo", "closed", 0)
    assert store("nominal", "ekf", "closed", 0) is None
    assert "no such series file" in store.problem("nominal", "ekf", "closed", 0)




def test_markdown_table_and_cells():
    text = markdown_table(["a", "b"], [["x|y", 1]])
    assert text.splitlines() == ["| a | b |", "| :--- | ---: |", "| x\\|y | 1 |"]
    with pytest.raises(ValueError):
        markdown_table(["a", "b"], [[1]])
    assert mean_std([1.0, 3.0]) == "2 ± 1.4"
    assert mean_std([1.0, math.inf]) == "1 (+1 ∞)"
    assert mean_std([math.inf]) == "∞" and mean_std([math.nan]) == "—"
    lo, hi = nees_bounds(1)
    assert lo == pytest.approx(1.690, abs=1e-3) and hi == pytest.approx(16.013, abs=1e-3)


def test_derived_estimates_at_the_truth():
    p = RobotParams()
    x = np.zeros((2, 6))
    m = np.full(2, 6.0)
    d = derived_estimates(x, m, x, m, p)
    np.testing.assert_allclose(d["L"], 2.0 * 0.5 / 6.0)
    np.testing.assert_allclose(d["L_hat"], d["L"])
    i3 = p.K_l + 2 * p.K_w + (p.m_w + p.J_w / p.R**2) * p.D**2 / 2
    np.testing.assert_allclose(d["I3_hat"], i3)


def test_colors_are_stable_and_png_is_deterministic(tmp_path):
    a = estimator_colors(["ahgo", "mine", "ekf"])
    assert a == estimator_colors(["ahgo", "mine", "ekf"]) and a["ahgo"] != a["mine"]
    paths = []
    for name in ("a.png", "b.png"):
        fig, (ax,) = new_figure()
        ax.plot([0, 1], [0, 1], label="line")
        ax.legend()
        paths.append(save_figure(fig, tmp_path / name))
    assert paths[0].read_bytes() == paths[1].read_bytes()
