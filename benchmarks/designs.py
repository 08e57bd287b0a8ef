"""Designs of experiments for sweeps: the full grid and space-filling Sobol' and LHS (§11).

A design places points in the unit hypercube ``[0, 1)^d``, one coordinate per swept factor;
:func:`scale` maps a coordinate to an axis's range, linearly or on a log scale. The grid is
the Cartesian product of given levels (:func:`grid`). The space-filling designs come from
:mod:`scipy.stats.qmc`, seeded, so that a sweep file gives the same points on every machine.

References
----------
.. [1] I. M. Sobol', "On the distribution of points in a cube and the approximate evaluation
   of integrals", *USSR Computational Mathematics and Mathematical Physics*, 7(4), 86-112,
   1967.
.. [2] A. B. Owen, "Scrambling Sobol' and Niederreiter-Xing points", *Journal of
   Complexity*, 14(4), 466-489, 1998.
.. [3] M. D. McKay, R. J. Beckman, W. J. Conover, "A comparison of three methods for
   selecting values of input variables in the analysis of output from a computer code",
   *Technometrics*, 21(2), 239-245, 1979.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from scipy.stats import qmc

#: The designs a sweep file may name (``[design] kind``).
DESIGNS: tuple[str, ...] = ("grid", "sobol", "lhs")


def grid(levels: Sequence[int]) -> list[tuple[int, ...]]:
    """Indices of the full factorial design over factors of ``levels[i]`` levels each.

    The last factor varies fastest (:func:`itertools.product` order).

    Parameters
    ----------
    levels : sequence of int
        Number of levels of each factor.

    Returns
    -------
    list of tuple of int
        ``prod(levels)`` index tuples; ``[()]`` for no factor.
    """
    return list(itertools.product(*(range(n) for n in levels)))


def is_power_of_two(n: int) -> bool:
    """Whether ``n`` is a positive power of two (1, 2, 4, ...)."""
    return n >= 1 and n & (n - 1) == 0


def unit_points(kind: str, n: int, d: int, seed: int) -> np.ndarray:
    """``n`` points of a space-filling design in ``[0, 1)^d``.

    Parameters
    ----------
    kind : {"sobol", "lhs"}
        ``"sobol"``: the first ``n`` points of a Sobol' sequence [1]_ with Owen's scrambling
        [2]_ (:class:`scipy.stats.qmc.Sobol`, ``n`` a power of two so that the points keep
        their balance properties); ``"lhs"``: a Latin hypercube sample [3]_
        (:class:`scipy.stats.qmc.LatinHypercube`, one point in each of ``n`` equal strata
        of every coordinate).
    n : int
        Number of points (>= 1).
    d : int
        Dimension (>= 1).
    seed : int
        Seed of the scrambling or of the sample: the same seed gives the same points.

    Returns
    -------
    ndarray, shape (n, d)

    Raises
    ------
    ValueError
        For an unknown kind, ``n`` or ``d`` below 1, or a Sobol' ``n`` that is not a power of
        two.

    References
    ----------
    .. [1] Sobol' 1967 (see the module references).
    .. [2] Owen 1998.
    .. [3] McKay, Beckman and Conover 1979.
    """
    if n < 1 or d < 1:
        raise ValueError(f"a design needs n >= 1 points in d >= 1 dimensions, got n={n}, d={d}")
    if kind == "sobol":
        if not is_power_of_two(n):
            below = 2 ** int(math.log2(n)) if n > 1 else 1
            raise ValueError(f"a Sobol' design needs a power of two points (balance), got {n}; "
                             f"use {below} or {2 * below}")
        return qmc.Sobol(d, scramble=True, rng=seed).random_base2(int(math.log2(n)))
    if kind == "lhs":
        return qmc.LatinHypercube(d, rng=seed).random(n)
    raise ValueError(f"unknown space-filling design {kind!r}; valid: ['sobol', 'lhs']")


def scale(u: np.ndarray | float, lo: float, hi: float, log: bool = False) -> np.ndarray:
    """Map unit coordinates ``u`` in ``[0, 1]`` to ``[lo, hi]``.

    ``lo + u (hi - lo)``, or ``lo (hi / lo)^u`` on a log scale (``lo``, ``hi`` > 0): equal
    steps of ``u`` are then equal ratios, the spacing of a parameter known only to an order
    of magnitude (a noise power, a process-noise intensity).
    """
    u = np.asarray(u, dtype=float)
    if log:
        if lo <= 0 or hi <= 0:
            raise ValueError(f"a log-scale range needs positive ends, got [{lo}, {hi}]")
        return np.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
    return lo + u * (hi - lo)


def levels(lo: float, hi: float, n: int, log: bool = False) -> list[float]:
    """``n`` evenly spaced levels from ``lo`` to ``hi`` (both included), for a grid axis.

    Evenly spaced on a log scale when ``log``; the ends are returned exactly.
    """
    if n < 1:
        raise ValueError(f"a range axis of a grid needs points >= 1, got {n}")
    if n == 1:
        return [float(lo)]
    out = [float(v) for v in scale(np.linspace(0.0, 1.0, n), lo, hi, log)]
    out[0], out[-1] = float(lo), float(hi)
    return out


__all__ = ["DESIGNS", "grid", "is_power_of_two", "levels", "scale", "unit_points"]
