"""Optional numba compilation of the numerical kernels.

Set the environment variable ``TWSBR_PURE_PYTHON=1`` before importing the package to run every
kernel as plain Python (the reference path); otherwise kernels are compiled with
``numba.njit(cache=True)``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TypeVar

F = TypeVar("F", bound=Callable)

_FLAG = os.environ.get("TWSBR_PURE_PYTHON", "0").strip().lower()
PURE_PYTHON: bool = _FLAG not in ("", "0", "false", "no")


def jit(func: F) -> F:
    """Compile ``func`` with numba (nopython, cached) unless the pure-Python path is selected."""
    if PURE_PYTHON:
        return func
    import numba

    return numba.njit(cache=True)(func)
