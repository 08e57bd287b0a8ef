"""Registry of estimators by name: ``make``, ``names``, ``describe``."""

from __future__ import annotations

from typing import Any

from estimators.base import Estimator, EstimatorSetup

_REGISTRY: dict[str, type[Estimator]] = {}


def register(cls: type[Estimator]) -> type[Estimator]:
    """Class decorator: register ``cls`` under ``cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__qualname__} has no name")
    if cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise ValueError(f"estimator name {cls.name!r} is already registered")
    _REGISTRY[cls.name] = cls
    return cls


def names() -> list[str]:
    """Names of the registered estimators, sorted."""
    return sorted(_REGISTRY)


def get(name: str) -> type[Estimator]:
    """Return the class registered as ``name``; unknown names list the valid ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown estimator {name!r}; valid names: {names()}") from None


def describe() -> dict[str, dict[str, Any]]:
    """Name -> ``{"summary": str, "options": {option: default}}`` for every estimator."""
    return {n: {"summary": _REGISTRY[n].summary, "options": dict(_REGISTRY[n].OPTIONS)}
            for n in names()}


def make(name: str, setup: EstimatorSetup | None = None, **options: Any) -> Estimator:
    """Build the estimator ``name`` for ``setup`` with ``options`` (checked against its list)."""
    cls = get(name)
    return cls(setup if setup is not None else EstimatorSetup(), **options)
