"""The estimator interface every observer and filter of the suite implements (model.md §5).

Timing contract (§5): at ``t_k = k dt`` an estimator receives the measurement ``y_k``
(``[x, psi, delta]``, possibly noisy, delayed, or NaN when missing) and the input
``u_{k-1}`` that acted over ``[t_{k-1}, t_k)``; it returns the estimate of ``X(t_k)`` and of the
body mass ``M``. The estimate at ``t_k`` may use ``y_k``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np

from plant import RobotParams
from plant.kernels import all_finite


class Estimate(NamedTuple):
    """What an estimator returns at ``t_k`` (§5).

    A named tuple (immutable, cheap to build: it is made once per sample on the hot path),
    built by keyword as ``Estimate(state=..., mass=..., covariance=...)`` or by position.

    Attributes
    ----------
    state : ndarray, shape (6,)
        ``X̂ = [x, psi, delta, x', psi', delta']``.
    mass : float
        ``rhô``, the estimated body mass M (kg).
    covariance : ndarray, shape (7, 7), optional
        Error covariance of ``[X; M]`` for estimators that have one.
    """

    state: np.ndarray
    mass: float
    covariance: np.ndarray | None = None


_F64 = np.dtype(np.float64)


def as_measurement(y: np.ndarray) -> np.ndarray:
    """Return ``y`` as a float64 array of shape (3,), without a copy when it is one already.

    Raises
    ------
    ValueError
        If ``y`` does not have shape (3,) (§5: ``y = [x, psi, delta]``).
    """
    if type(y) is not np.ndarray or y.dtype is not _F64:
        y = np.asarray(y, dtype=np.float64)
    if y.shape != (3,):
        raise ValueError(f"measurement must have shape (3,), got {y.shape}")
    return y


@dataclass(frozen=True)
class EstimatorSetup:
    """The information every estimator gets, identical for all (§5).

    Attributes
    ----------
    params : RobotParams
        Known robot parameters (§1); the body mass is not among them.
    dt : float
        Sample time (s).
    initial_mass : float
        The initial mass guess ``rhô(0)`` of the case (kg).
    noise_power : ndarray, shape (3,)
        The case's measurement-noise power per channel (variance ``power/dt``); zeros if none.
    """

    params: RobotParams = field(default_factory=RobotParams)
    dt: float = 1e-3
    initial_mass: float = 5.0
    noise_power: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if not math.isfinite(self.dt) or self.dt <= 0:
            raise ValueError(f"dt must be finite and > 0 s, got {self.dt!r}")
        self.params.check_mass(self.initial_mass, "initial_mass")
        power = np.broadcast_to(np.asarray(self.noise_power, dtype=np.float64), (3,)).copy()
        if not np.all(np.isfinite(power)) or np.any(power < 0):
            raise ValueError(f"noise_power must be finite and >= 0, got {self.noise_power!r}")
        object.__setattr__(self, "noise_power", power)


class Estimator(ABC):
    """Base class: a joint state-and-mass estimator driven by ``reset`` then ``update``.

    Subclasses declare ``name`` and ``OPTIONS`` (option name -> default value); the registry
    (:func:`estimators.make`) checks options against it. ``nan_samples`` counts the
    measurements that were missing (NaN) and so were not used.
    """

    name: ClassVar[str] = ""
    OPTIONS: ClassVar[dict[str, Any]] = {}
    #: One-line description shown by ``twsbr-bench list``.
    summary: ClassVar[str] = ""

    def __init__(self, setup: EstimatorSetup, **options: Any) -> None:
        self.setup = setup
        unknown = sorted(set(options) - set(self.OPTIONS))
        if unknown:
            raise ValueError(
                f"unknown option(s) {unknown} for estimator {self.name!r}; "
                f"valid options: {sorted(self.OPTIONS)}"
            )
        self.options: dict[str, Any] = {**self.OPTIONS, **options}
        self.nan_samples = 0

    @abstractmethod
    def reset(self, y0: np.ndarray) -> Estimate:
        """Start from the first measurement ``y_0`` at ``t_0 = 0`` and return the estimate there."""

    @abstractmethod
    def update(self, t: float, y: np.ndarray, u_prev: np.ndarray) -> Estimate:
        """Fold in ``y_k`` at ``t_k = t`` after ``u_{k-1} = u_prev`` acted; return the estimate."""

    # helpers shared by subclasses -------------------------------------------------------------
    def _measurement(self, y: np.ndarray) -> tuple[np.ndarray, bool]:
        """Return ``(y, usable)``; a sample with any NaN is counted and flagged unusable."""
        y = as_measurement(y)
        if all_finite(y):
            return y, True
        self.nan_samples += 1
        return np.zeros(3), False

    @property
    def mass_bounds(self) -> tuple[float, float]:
        """Admissible mass range of §1."""
        p = self.setup.params
        return float(p.mass_min), float(p.mass_max)

    def _option_float(self, key: str, minimum: float | None = None, strict: bool = True) -> float:
        """Return the option ``key`` as a finite float, checked against ``minimum`` (§5).

        Parameters
        ----------
        key : str
            The option name.
        minimum : float, optional
            Lower bound: the value must be ``> minimum`` (``strict``) or ``>= minimum``.
        strict : bool
            Whether the bound is strict.

        Raises
        ------
        ValueError
            Naming the option, the estimator and the value, if the value is a boolean (a TOML
            ``true`` is not a number here, although Python's ``float(True)`` is 1.0), not a
            number, not finite, or out of bounds.
        """
        value = self.options[key]
        if isinstance(value, (bool, np.bool_)):
            raise ValueError(
                f"option {key!r} of estimator {self.name!r} must be a number, "
                f"got the boolean {value!r}"
            )
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(
                f"option {key!r} of estimator {self.name!r} must be a number, got {value!r}"
            ) from None
        bad = not math.isfinite(value)
        if minimum is not None:
            bad = bad or (value <= minimum if strict else value < minimum)
        if bad:
            cmp = ">" if strict else ">="
            bound = f" and {cmp} {minimum}" if minimum is not None else ""
            raise ValueError(
                f"option {key!r} of estimator {self.name!r} must be finite{bound}, got {value!r}"
            )
        return value
