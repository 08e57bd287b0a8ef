"""Optional numba compilation of the numerical kernels, with a cache that cannot go stale.

Set the environment variable ``TWSBR_PURE_PYTHON=1`` before importing the package to run every
kernel as plain Python (the reference path); otherwise kernels are compiled with
``numba.njit(cache=True)``.

numba's on-disk cache is invalidated only when the file of the kernel itself changes, not when
a module-level constant it reads from another module does (numba freezes globals at compile
time). The kernels read the offsets of their array layouts from other modules
(:mod:`plant.layout` declarations in :mod:`plant.params`, :mod:`plant.sim_buffer`,
:mod:`estimators` ...), so the cache directory is keyed by a hash of the source of every
kernel-bearing module (:data:`KERNEL_SOURCES`): any change of them compiles afresh. The base
directory is ``$NUMBA_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/twsbr-bench/numba`` (default
``~/.cache/twsbr-bench/numba``); folders of other source trees unused for
:data:`STALE_DAYS` days are removed.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

F = TypeVar("F", bound=Callable)

_FLAG = os.environ.get("TWSBR_PURE_PYTHON", "0").strip().lower()
PURE_PYTHON: bool = _FLAG not in ("", "0", "false", "no")

_ROOT = Path(__file__).resolve().parent.parent
#: Source folders and files whose text decides the compiled kernels (hashed into the cache key).
KERNEL_SOURCES = ("plant", "estimators", "benchmarks/controller.py", "benchmarks/fastloop.py")
#: Cache folders of other source trees untouched for this many days are removed.
STALE_DAYS = 14


def kernel_source_hash() -> str:
    """SHA-256 (16 hex digits) over the Python source of :data:`KERNEL_SOURCES`."""
    digest = hashlib.sha256()
    for item in KERNEL_SOURCES:
        path = _ROOT / item
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        for f in files:
            if f.is_file():
                digest.update(str(f.relative_to(_ROOT)).encode())
                digest.update(f.read_bytes())
    return digest.hexdigest()[:16]


def cache_dir() -> Path:
    """The numba cache directory of this source tree (see the module docstring)."""
    base = os.environ.get("TWSBR_NUMBA_CACHE_BASE") or os.environ.get("NUMBA_CACHE_DIR")
    if not base:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        base = str(Path(xdg) / "twsbr-bench" / "numba")
        os.environ["TWSBR_NUMBA_CACHE_BASE"] = base
    else:
        os.environ.setdefault("TWSBR_NUMBA_CACHE_BASE", base)
    return Path(base) / kernel_source_hash()


_numba = None


def _numba_with_cache():
    """Import numba with its cache directory set to :func:`cache_dir` (once per process)."""
    global _numba
    if _numba is None:
        directory = str(cache_dir())
        _prune(Path(directory))
        # the environment first, so that a reload of numba's config keeps it, and workers
        # started from this process inherit it
        os.environ["NUMBA_CACHE_DIR"] = directory
        import numba

        numba.config.CACHE_DIR = directory
        _numba = numba
    return _numba


def _prune(keep: Path) -> None:
    """Remove the sibling cache folders of ``keep`` unused for :data:`STALE_DAYS` days."""
    import shutil
    import time

    try:
        siblings = [p for p in keep.parent.iterdir() if p.is_dir() and p != keep]
    except OSError:
        return
    limit = time.time() - STALE_DAYS * 86400
    for p in siblings:
        try:
            if p.stat().st_mtime < limit:
                shutil.rmtree(p, ignore_errors=True)
        except OSError:
            pass


def jit(func: F) -> F:
    """Compile ``func`` with numba (nopython, cached) unless the pure-Python path is selected."""
    if PURE_PYTHON:
        return func
    return _numba_with_cache().njit(cache=True)(func)
