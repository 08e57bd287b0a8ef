"""The timing table reads whole-run benchmarks: the 30 ms targets and the filter overhead."""

from benchmarks.perf.table import markdown, rows


def _bench(group, target, impl, median_s, **info):
    stats = {"median": median_s, "min": median_s, "iqr": 0.0, "rounds": 3, "iterations": 1}
    return {"group": group, "name": target, "stats": stats,
            "extra_info": {"target": target, "impl": impl, **info}}


def test_whole_runs_get_the_ms_targets_the_speedup_and_the_overhead():
    data = {"benchmarks": [
        _bench("whole run", "ahgo closed 20 s", "compiled", 0.025),
        _bench("whole run", "ahgo closed 20 s", "general", 0.100),
        _bench("whole run", "hgo closed 20 s", "compiled", 0.035),
        _bench("whole run", "ekf closed 20 s", "general", 0.60, overhead=0.15,
               overhead_vs_sum=0.1),
        _bench("whole run", "ukf closed 20 s", "general", 1.2, overhead=0.25,
               overhead_vs_sum=0.2),
    ]}
    by = {(r["target"], r["impl"]): r for r in rows(data)}
    assert by[("ahgo closed 20 s", "compiled")]["met"] is True
    assert by[("ahgo closed 20 s", "compiled")]["speedup"] == 4.0
    assert by[("hgo closed 20 s", "compiled")]["met"] is False
    assert by[("ekf closed 20 s", "general")]["met"] is True
    assert by[("ukf closed 20 s", "general")]["met"] is False
    text = markdown(data)
    assert "overhead 25 % of N x median update (<= 20 %), 20 % of their sum" in text
    assert "| whole run | oracle closed 20 s | compiled | | | | | | not measured |" in text
