"""The sweep store (§11): atomic Parquet shards, scans, quarantine, duplicates."""

import math

import pandas as pd
import pytest

from benchmarks.metrics import METRICS
from benchmarks.store import SweepStore, is_sweep_dir, read_runs, shard_schema
from plant.errors import ResultsError

AXES = {"ahgo.theta": "float64", "sensor.noise_power": "string"}


def row(i, theta=5.0):
    r = {"key": f"k{i:03d}", "run": i, "point": i // 2, "case": "c", "estimator": "ahgo",
         "estimator_name": "ahgo", "mode": "closed", "seed": i % 2, "ahgo.theta": theta,
         "sensor.noise_power": "[1e-09, 1e-09, 1e-08]", "status": "ok", "message": "",
         "t_end": 2.0, "options": "{}", "controller": "{}"}
    r.update({m: float(i) for m in METRICS})
    return r


@pytest.fixture
def store(tmp_path):
    s = SweepStore(tmp_path / "sweep")
    s.create()
    return s


def test_shards_are_written_whole_and_read_back(store):
    schema = shard_schema(AXES)
    store.write_shard([row(0), row(1)], schema, "part-a")
    store.write_shard([row(2), {**row(3), "ahgo.theta": None}], schema, "part-b")
    assert sorted(p.name for p in store.runs.iterdir()) == ["part-a.parquet", "part-b.parquet"]
    df = pd.read_parquet(store.runs)  # the documented way: the folder is the table
    assert len(df) == 4 and {"ahgo.theta", "sensor.noise_power", *METRICS} <= set(df.columns)
    ordered, scan = read_runs(store.root)
    assert list(ordered["run"]) == [0, 1, 2, 3] and math.isnan(ordered["ahgo.theta"].iloc[3])
    assert scan.problems == [] and set(scan.keys) == {"k000", "k001", "k002", "k003"}
    with pytest.raises(ResultsError, match="exists already"):
        store.write_shard([row(5)], schema, "part-a")


def test_a_leftover_tmp_and_a_truncated_shard_are_moved_aside(store):
    schema = shard_schema(AXES)
    store.write_shard([row(0)], schema, "part-a")
    good = store.write_shard([row(1)], schema, "part-b")
    raw = good.read_bytes()
    bad = store.runs / "part-c.parquet"
    bad.write_bytes(raw[: len(raw) // 2])
    (store.runs / ".part-d.123.tmp").write_bytes(raw[:100])
    (store.runs / "notes.txt").write_text("hello")
    _, peek = read_runs(store.root, warn=False)  # a reader only reports, moves nothing
    assert len(peek.problems) == 3 and bad.exists()
    scan = store.scan(required=AXES)
    assert set(scan.keys) == {"k000", "k001"}
    text = "\n".join(scan.problems)
    assert "part-c.parquet: not a readable Parquet file" in text
    assert ".part-d.123.tmp: a leftover temporary file" in text and "not a Parquet shard" in text
    assert sorted(p.name for p in store.quarantine.iterdir()) == [
        "notes.txt", "part-c.parquet", "part-d.123.tmp"]
    assert len(pd.read_parquet(store.runs)) == 2  # the folder reads again


def test_a_shard_of_another_layout_is_not_merged(store):
    pd.DataFrame({"key": ["x"], "run": [0]}).to_parquet(store.runs / "part-x.parquet")
    scan = store.scan(required=AXES)
    assert scan.keys == {} and "without the columns" in scan.problems[0]


def test_duplicate_keys_keep_the_first_shard(store):
    schema = shard_schema(AXES)
    store.write_shard([row(0), row(1)], schema, "part-a")
    store.write_shard([{**row(1), "t_end": 99.0}, row(2)], schema, "part-b")
    with pytest.warns(UserWarning, match="1 row.*repeat a key"):
        df, scan = read_runs(store.root)
    assert scan.duplicates == 1 and scan.keys["k001"] == "part-a.parquet"
    assert list(df["key"]) == ["k000", "k001", "k002"]
    assert df.loc[df["key"] == "k001", "t_end"].item() == 2.0


def test_folders_and_fresh(tmp_path, store):
    assert is_sweep_dir(store.root) and not is_sweep_dir(tmp_path)
    store.write_shard([row(0)], shard_schema(AXES), "part-a")
    store.write_manifest({"kind": "twsbr-sweep"})
    assert store.read_manifest() == {"kind": "twsbr-sweep"}
    store.create(fresh=True)
    assert list(store.runs.iterdir()) == [] and not store.manifest_path.exists()
    (tmp_path / "batch").mkdir()
    (tmp_path / "batch" / "results.csv").write_text("case\n")
    with pytest.raises(ResultsError, match="results.csv of `twsbr-bench run`"):
        SweepStore(tmp_path / "batch").create()
    with pytest.raises(ResultsError, match="no runs/ folder"):
        read_runs(tmp_path / "nothing")
