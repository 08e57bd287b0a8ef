"""Named layouts of the flat arrays that the compiled kernels share with Python.

A kernel compiled by numba reads its state and constants from flat float64 arrays (few
arguments to unbox on the hot path). Each such array gets **one** declaration, a
:class:`Layout` of named blocks; the integer offsets that the kernels use are derived from it
as module-level constants (numba freezes module globals at compile time, so a named offset
costs nothing), and Python code takes named views and packs values by name::

    AHGO_STATE = Layout(("x_hat", 6), ("lam1", 3), ("lam2", 3), ("S", 1), ("rho", 1))
    Z_S = AHGO_STATE.offset("S")          # 12, used as z[Z_S] in the kernel
    AHGO_STATE.view(z, "lam1")            # z[6:9]
    AHGO_STATE.pack(x_hat=..., S=1.0, rho=5.0)

Integers are never stored in a float layout: they get an int64 array of their own.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np


class Layout:
    """Blocks of a flat array, in order: ``Layout(("x", 6), ("u", 2), ...)``.

    Parameters
    ----------
    *blocks : tuple of (str, int)
        Name and length (>= 1) of each block; names are unique.
    dtype : numpy dtype
        Element type of the arrays of this layout (float64 unless said).
    """

    def __init__(self, *blocks: tuple[str, int], dtype: Any = np.float64) -> None:
        offsets: dict[str, tuple[int, int]] = {}
        start = 0
        for name, size in blocks:
            if name in offsets:
                raise ValueError(f"block {name!r} declared twice")
            if not isinstance(size, int) or size < 1:
                raise ValueError(f"block {name!r} must have an integer size >= 1, got {size!r}")
            offsets[name] = (start, size)
            start += size
        self._blocks = offsets
        self.length = start
        self.dtype = np.dtype(dtype)

    @property
    def names(self) -> tuple[str, ...]:
        """Block names in order."""
        return tuple(self._blocks)

    def offset(self, name: str) -> int:
        """First index of block ``name``."""
        return self._blocks[self._known(name)][0]

    def size(self, name: str) -> int:
        """Length of block ``name``."""
        return self._blocks[self._known(name)][1]

    def slice(self, name: str) -> slice:
        """``slice(offset, offset + size)`` of block ``name``."""
        start, size = self._blocks[self._known(name)]
        return slice(start, start + size)

    def view(self, array: np.ndarray, name: str) -> np.ndarray:
        """The block ``name`` of ``array`` as a view (shares its memory)."""
        return array[self.slice(name)]

    def views(self, array: np.ndarray) -> dict[str, np.ndarray]:
        """Every block of ``array`` as a named view."""
        return {n: self.view(array, n) for n in self._blocks}

    def zeros(self) -> np.ndarray:
        """A new zero array of this layout."""
        return np.zeros(self.length, dtype=self.dtype)

    def pack(self, values: Mapping[str, Any] | None = None, **more: Any) -> np.ndarray:
        """A new array with the named blocks filled (scalars broadcast), the others zero."""
        out = self.zeros()
        for name, value in {**(values or {}), **more}.items():
            out[self.slice(name)] = np.broadcast_to(np.asarray(value, dtype=self.dtype),
                                                    (self.size(name),))
        return out

    def element_names(self) -> list[str]:
        """One name per element: ``"x"`` for a block of one, ``"x[i]"`` otherwise."""
        return [name if size == 1 else f"{name}[{i}]"
                for name, (_, size) in self._blocks.items() for i in range(size)]

    def _known(self, name: str) -> str:
        if name not in self._blocks:
            raise KeyError(f"no block {name!r} in this layout; blocks: {list(self._blocks)}")
        return name

    def __repr__(self) -> str:
        inner = ", ".join(f"({n!r}, {s})" for n, (_, s) in self._blocks.items())
        return f"Layout({inner})"
