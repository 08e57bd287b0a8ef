"""A sweep on real processes: a Dask cluster losing a worker, the sweep killed and resumed.

The sweep twins of tests/test_dask_engine.py (whose process helpers and cluster fixture are
reused): 40 runs of a short noisy case, EKF q_mass x seeds (about 0.1 s each, so that tasks
are in flight when the kill comes), run (a) on a ``dask scheduler`` with
two ``dask worker`` processes, one of them SIGKILLed while it holds a task, and (b) as a
``twsbr-bench sweep`` subprocess SIGKILLed after its first shards and run again. Both must
give the rows of an uninterrupted local run, every key once.
"""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.results import TIMING_COLUMNS
from benchmarks.store import read_runs
from benchmarks.sweep import run_sweep
from benchmarks.sweepfile import load_sweep

pytest.importorskip("distributed")
from test_dask_engine import CASE, DEADLINE, ENV, cluster, kill_group  # noqa: E402,F401


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    """40 runs: EKF q_mass ∈ {1e-5, ..., 1e-2} x 10 seeds on a 3 s noisy case, closed loop."""
    root = tmp_path_factory.mktemp("dask_sweep")
    (root / "short.toml").write_text(CASE)
    path = root / "sweep.toml"
    path.write_text("""\
base = "short.toml"
root_seed = 5
modes = ["closed"]
seeds = 10
[estimators.ekf]
name = "ekf"
[axes]
"ekf.q_mass" = [1e-5, 1e-4, 1e-3, 1e-2]
""")
    return path


@pytest.fixture(scope="module")
def reference(sweep_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep_reference")
    outcome = run_sweep(load_sweep(sweep_file), out, jobs=1, progress=False)
    assert outcome.planned == 40
    return out


def shards(out: Path) -> int:
    return len(list((out / "runs").glob("*.parquet"))) if (out / "runs").exists() else 0


def assert_same_table(out: Path, reference: Path) -> None:
    df, _ = read_runs(out)
    ref, _ = read_runs(reference)
    assert not df["key"].duplicated().any() and len(df) == len(ref) == 40
    cols = [c for c in ref.columns if c not in TIMING_COLUMNS]
    df = df.sort_values("run").reset_index(drop=True)
    ref = ref.sort_values("run").reset_index(drop=True)
    pd.testing.assert_frame_equal(df[cols], ref[cols])


def test_a_sweep_survives_a_worker_killed_mid_task(cluster, sweep_file, reference,  # noqa: F811
                                                   tmp_path):
    address, procs, client = cluster
    names = {w["name"]: a for a, w in client.scheduler_info(n_workers=-1)["workers"].items()}
    victim = names["wa"]
    out = tmp_path / "out"
    killed: dict[str, int] = {}
    stop = threading.Event()

    def kill_wa_mid_task() -> None:
        end = time.monotonic() + DEADLINE
        while not stop.is_set() and time.monotonic() < end:
            if client.processing(workers=[victim]).get(victim):
                os.killpg(procs["wa"].pid, signal.SIGKILL)
                killed["shards"] = shards(out)
                return
            time.sleep(0.005)

    killer = threading.Thread(target=kill_wa_mid_task, daemon=True)
    killer.start()
    try:
        run_sweep(load_sweep(sweep_file), out, scheduler=address, progress=False)
    finally:
        stop.set()
        killer.join(timeout=DEADLINE)
    assert "shards" in killed, "worker wa was never killed while it held a task"
    assert procs["wa"].wait(timeout=30) == -signal.SIGKILL
    assert victim not in client.nthreads()
    assert_same_table(out, reference)


def test_a_killed_sweep_resumes_to_the_same_table(sweep_file, reference, tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "benchmarks", "sweep", str(sweep_file), "--out", str(out),
           "--jobs", "2", "--quiet"]
    with (tmp_path / "sweep.log").open("wb") as log:
        proc = subprocess.Popen(cmd, env=ENV, cwd=tmp_path, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
    try:
        end = time.monotonic() + DEADLINE
        while shards(out) == 0:
            assert proc.poll() is None, (tmp_path / "sweep.log").read_text()
            assert time.monotonic() < end, "no shard written in time"
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        kill_group(proc)
    done = shards(out)
    assert 0 < done < 8, f"{done} of the 8 tasks' shards were there when the sweep was killed"
    subprocess.run(cmd, env=ENV, cwd=tmp_path, check=True, timeout=DEADLINE,
                   capture_output=True)
    assert_same_table(out, reference)
