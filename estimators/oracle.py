"""The oracle: true state and true mass, a reference row (docs/model.md §5.4)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from estimators.base import Estimate, Estimator, EstimatorSetup
from estimators.registry import register

Truth = Callable[[], tuple[np.ndarray, float]]


@register
class Oracle(Estimator):
    """Returns the plant's true state and mass (§5.4): separates estimator from controller error.

    It must be bound to the plant's truth with :meth:`bind` before use (the runner does so).
    """

    name: ClassVar[str] = "oracle"
    summary: ClassVar[str] = "true state and true mass (§5.4), reference row"

    def __init__(self, setup: EstimatorSetup, **options: Any) -> None:
        super().__init__(setup, **options)
        self._truth: Truth | None = None

    def bind(self, truth: Truth) -> None:
        """Give the oracle a callable returning ``(state, mass)`` of the plant now."""
        self._truth = truth

    def _read(self) -> Estimate:
        if self._truth is None:
            raise RuntimeError("the oracle is not bound to a plant: call bind(truth) first")
        state, mass = self._truth()
        return Estimate(state=np.array(state, dtype=np.float64), mass=float(mass))

    def reset(self, y0: np.ndarray) -> Estimate:
        """Return the truth at ``t_0``."""
        self.nan_samples = 0
        return self._read()

    def update(self, t: float, y: np.ndarray, u_prev: np.ndarray) -> Estimate:
        """Return the truth at ``t_k``."""
        self._measurement(y)
        return self._read()
