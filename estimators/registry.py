"""Registry of estimators by name: ``make``, ``names``, ``describe``, ``option_specs``."""

from __future__ import annotations

from typing import Any

from estimators.base import Estimator, EstimatorSetup
from estimators.options import OptionSpec
from plant.errors import OptionError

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
    """Return the class registered as ``name``.

    Raises
    ------
    plant.errors.OptionError
        For an unknown name; the message lists the valid ones.
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise OptionError(f"unknown estimator {name!r}; valid names: {names()}", key=name,
                          value=name) from None


def option_specs(name: str) -> dict[str, OptionSpec]:
    """Option name -> :class:`~estimators.options.OptionSpec` of the estimator ``name``.

    In declaration order; each record holds the default, the bounds, the unit and the doc
    line (docs/model.md §5). A new dict: changing it changes nothing.
    """
    return get(name).Options.specs()


def describe() -> dict[str, dict[str, Any]]:
    """Name -> ``{"summary": str, "options": {option: default}}`` for every estimator."""
    return {n: {"summary": _REGISTRY[n].summary, "options": dict(_REGISTRY[n].OPTIONS)}
            for n in names()}


def make(name: str, setup: EstimatorSetup | None = None, **options: Any) -> Estimator:
    """Build the estimator ``name`` for ``setup`` with ``options`` (checked by its ``Options``)."""
    cls = get(name)
    return cls(setup if setup is not None else EstimatorSetup(), **options)
