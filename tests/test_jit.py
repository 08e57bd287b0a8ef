"""The numba cache is keyed by the kernels' sources: a changed layout never loads stale code."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBE = "import plant._jit as j; print(j.cache_dir())"


def _cache_dir(pythonpath: Path, env_extra: dict | None = None) -> str:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "TWSBR_NUMBA_CACHE_BASE")}
    env.update(env_extra or {})
    env["PYTHONPATH"] = str(pythonpath)
    env["TWSBR_PURE_PYTHON"] = "1"  # no compilation needed to ask for the folder
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                         text=True, check=True, cwd=pythonpath)
    return out.stdout.strip()


def test_a_change_of_a_layout_module_gives_another_cache(tmp_path):
    for pkg in ("plant", "estimators", "benchmarks"):
        shutil.copytree(ROOT / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    base = {"TWSBR_NUMBA_CACHE_BASE": str(tmp_path / "cache")}
    before = _cache_dir(tmp_path, base)
    assert before == _cache_dir(tmp_path, base)  # stable while nothing changes
    params = tmp_path / "plant" / "params.py"  # declares the parameter layout the kernels read
    params.write_text(params.read_text() + "\n# a change\n")
    after = _cache_dir(tmp_path, base)
    assert after != before and Path(after).parent == Path(before).parent
    report = tmp_path / "benchmarks" / "gate.py"  # no kernel in it: the cache stays
    report.write_text(report.read_text() + "\n# a change\n")
    assert _cache_dir(tmp_path, base) == after


def test_workers_inherit_the_same_cache_folder(tmp_path):
    parent = _cache_dir(ROOT, {"XDG_CACHE_HOME": str(tmp_path)})
    assert parent.startswith(str(tmp_path / "twsbr-bench" / "numba"))
    # a worker gets the parent's environment, NUMBA_CACHE_DIR already pointing at the folder
    child = _cache_dir(ROOT, {"TWSBR_NUMBA_CACHE_BASE": str(Path(parent).parent),
                              "NUMBA_CACHE_DIR": parent})
    assert child == parent
