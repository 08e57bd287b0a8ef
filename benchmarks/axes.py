"""What a sweep axis names, and how its value is checked and applied (docs/model.md §11).

An axis of a sweep file is named by a dotted key of one of three kinds:

- ``LABEL.OPTION`` (``"ahgo.theta"``): a declared option of the estimator row ``LABEL``
  (:func:`estimators.option_specs`); values are checked against its bounds;
- a dotted path into the case table (``"sensor.noise_power"``, ``"actuator.input_delay"``,
  ``"mass.initial"``, ``"horizon"``), optionally indexed (``"sensor.noise_power[0]"``,
  ``"mass.steps[0][1]"``, ``"disturbance.amplitude[2]"``); values are checked against the
  case schema (:data:`benchmarks.cases.CASE_SCHEMA`) and the swept case is validated whole;
- ``plant.FIELD`` (``"plant.l"``): a :class:`plant.RobotParams` field of the simulated plant
  only, the estimators and the controller keeping the nominal value (a model mismatch,
  :attr:`benchmarks.cases.Case.plant_params`).
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import estimators
from benchmarks.cases import CASE_SCHEMA
from benchmarks.tomlfile import Table, Value, suggest
from plant import DEFAULT_X0, RobotParams
from plant.errors import OptionError, SuiteError
from plant.params import PARAM_LAYOUT


class SweepError(SuiteError):
    """A sweep file that cannot be used: names the file, the key (or axis) and the value."""


#: The kinds of axis.
KINDS: tuple[str, ...] = ("option", "case", "plant")
#: Prefix of the plant-only (model-mismatch) axes.
PLANT = "plant"
#: The :class:`RobotParams` fields a plant axis may change (the parameters of §1).
PLANT_FIELDS: tuple[str, ...] = PARAM_LAYOUT.names
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")
#: Starting value of an indexable leaf the base case does not set.
_INDEXABLE_DEFAULTS: dict[str, list[Any]] = {
    "x0": list(DEFAULT_X0),
    "disturbance.amplitude": [0.0, 0.0, 0.0],
    "disturbance.frequency": [0.0, 0.0, 0.0],
    "disturbance.phase": [0.0, 0.0, 0.0],
    "sensor.noise_power": [0.0, 0.0, 0.0],
    "mass.steps": [],
    "sensor.missing_samples": [],
}


@dataclass(frozen=True)
class AxisTarget:
    """What one axis changes.

    Attributes
    ----------
    name : str
        The axis as written in the sweep file (the column name in the results).
    kind : {"option", "case", "plant"}
        An estimator option, a case parameter, or a parameter of the plant only.
    label : str
        ``kind == "option"``: the estimator row (label) whose option it is.
    option : str
        ``kind == "option"``: the option's name; ``kind == "plant"``: the field.
    path : tuple of str
        ``kind == "case"``: the keys into the case table (``("sensor", "noise_power")``).
    index : tuple of int
        ``kind == "case"``: list indices into that leaf (``(0, 1)`` for ``steps[0][1]``).
    """

    name: str
    kind: str
    label: str = ""
    option: str = ""
    path: tuple[str, ...] = ()
    index: tuple[int, ...] = ()

    @property
    def leaf(self) -> str:
        """Dotted path of the case leaf, without the indices (``"mass.steps"``)."""
        return ".".join(self.path)


def case_leaves(schema: Table = CASE_SCHEMA, prefix: str = "") -> dict[str, Value]:
    """Dotted path -> :class:`Value` of every leaf of the case schema (``description`` aside)."""
    out: dict[str, Value] = {}
    for key, sub in schema.keys.items():
        full = prefix + key
        if isinstance(sub, Table):
            out.update(case_leaves(sub, full + "."))
        elif isinstance(sub, Value) and full != "description":
            out[full] = sub
    return out


_LEAVES = case_leaves()


def valid_axis_names(labels: Mapping[str, str]) -> list[str]:
    """Every axis name a sweep over the estimator rows ``labels`` (label -> name) accepts."""
    names = [f"{lab}.{opt}" for lab, est in labels.items() for opt in estimators.option_specs(est)]
    return sorted([*names, *_LEAVES, *(f"{PLANT}.{f}" for f in PLANT_FIELDS)])


def _unknown(file: str, name: str, why: str, labels: Mapping[str, str]) -> SweepError:
    valid = valid_axis_names(labels)
    options = [v for v in valid if v.split(".")[0] in labels]
    return SweepError(f"{file}: unknown axis {name!r} ({why}); {suggest(name, valid)}"
                      f"valid axes: estimator options {options}, "
                      f"case parameters {sorted(_LEAVES)}, plant parameters "
                      f"{[f'{PLANT}.{f}' for f in PLANT_FIELDS]}", file=file,
                      key=f"axes.{name}", value=name)


def resolve(name: str, labels: Mapping[str, str], file: str) -> AxisTarget:
    """The :class:`AxisTarget` of the axis ``name`` of a sweep over ``labels``.

    Parameters
    ----------
    name : str
        The axis key as written (``"ahgo.theta"``, ``"sensor.noise_power[1]"``, ``"plant.l"``).
    labels : mapping of str to str
        The sweep's estimator rows: label -> registry name.
    file : str
        The sweep file, named in errors.

    Raises
    ------
    SweepError
        For a name of no kind, with the closest valid name and the valid ones.
    """
    head, _, rest = name.partition(".")
    if head in labels:
        specs = estimators.option_specs(labels[head])
        if rest not in specs:
            raise _unknown(file, name, f"estimator {labels[head]!r} of row {head!r} has no "
                           f"option {rest!r}; its options: {sorted(specs)}", labels)
        return AxisTarget(name, "option", label=head, option=rest)
    if head == PLANT:
        if rest not in PLANT_FIELDS:
            raise _unknown(file, name, f"{rest!r} is not a robot parameter of §1", labels)
        return AxisTarget(name, "plant", option=rest)
    parts = name.split(".")
    keys: list[str] = []
    index: tuple[int, ...] = ()
    for i, part in enumerate(parts):
        m = _SEGMENT.match(part)
        if m is None or (m.group(2) and i != len(parts) - 1):
            raise _unknown(file, name, "not a dotted key with list indices only at its end",
                           labels)
        keys.append(m.group(1))
        index = tuple(int(k) for k in re.findall(r"\[(\d+)\]", m.group(2)))
    leaf = ".".join(keys)
    if leaf not in _LEAVES:
        raise _unknown(file, name, "not an estimator row, 'plant' or a case parameter", labels)
    return AxisTarget(name, "case", path=tuple(keys), index=index)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_value(target: AxisTarget, value: Any, est_name: str, file: str,
                limits: Mapping[str, float]) -> Any:
    """Check one value of an axis on its own; return it (an option converted to its kind).

    Parameters
    ----------
    target : AxisTarget
        The axis.
    value : object
        One of its values.
    est_name : str
        ``kind == "option"``: the registry name of the estimator (for its option specs).
    file : str
        The sweep file, named in errors.
    limits : mapping
        Values of bounds given by name (``RobotParams.to_dict()`` of the case).

    Raises
    ------
    SweepError
        Naming the file, the axis and the value: an option out of its declared bounds, a case
        value the case schema refuses, a plant parameter that is not a finite number > 0.
    """
    where = f"{file}: axis {target.name!r} value {value!r}"
    if target.kind == "option":
        try:
            return estimators.option_specs(est_name)[target.option].check(value, est_name,
                                                                           limits)
        except OptionError as exc:
            raise SweepError(f"{where}: {exc}", file=file, key=f"axes.{target.name}",
                             value=value) from None
    if target.kind == "plant":
        if not (_is_number(value) and value > 0):
            raise SweepError(f"{where}: a robot parameter must be a finite number > 0",
                             file=file, key=f"axes.{target.name}", value=value)
        return float(value)
    leaf = _LEAVES[target.leaf]
    if target.index:
        ok, expected = _is_number(value), "a number (an element of a list)"
    else:
        ok, expected = leaf.check(value), leaf.expected
    if not ok:
        raise SweepError(f"{where}: case key {target.leaf!r} must be {expected}", file=file,
                         key=f"axes.{target.name}", value=value)
    return value


def apply_case(table: dict[str, Any], target: AxisTarget, value: Any) -> None:
    """Set ``value`` at the axis's path in a case table (in place; lists are copied).

    A table the base case lacks is created; an indexed leaf it lacks starts from the
    default (``x0``, zeros for the disturbance and the noise power); a scalar noise power
    indexed per channel is first broadcast to three channels.

    Raises
    ------
    ValueError
        When an index is beyond the list (e.g. ``mass.steps[1]`` of a case with one step).
    """
    node = table
    for key in target.path[:-1]:
        node = node.setdefault(key, {})
    last = target.path[-1]
    if not target.index:
        node[last] = copy.deepcopy(value)
        return
    current = copy.deepcopy(node.get(last, _INDEXABLE_DEFAULTS.get(target.leaf, [])))
    if _is_number(current):  # a scalar noise power, per channel from now on
        current = [current] * 3
    inner = current
    for depth, i in enumerate(target.index):
        if not isinstance(inner, list) or i >= len(inner):
            shown = target.leaf + "".join(f"[{k}]" for k in target.index[:depth + 1])
            raise ValueError(f"the base case has no {shown} (its {target.leaf} is "
                             f"{node.get(last)!r})")
        if depth == len(target.index) - 1:
            inner[i] = value
        else:
            inner = inner[i]
    node[last] = current


def plant_params(nominal: RobotParams, changes: Mapping[str, float]) -> RobotParams | None:
    """The plant's parameters: ``nominal`` with ``changes``; ``None`` when equal to ``nominal``.

    ``mass_min`` follows the plant's ``m_l`` (§1); ``mass_max`` is the nominal one.

    Raises
    ------
    plant.errors.ParameterError
        For parameters the robot model refuses.
    """
    if not changes:
        return None
    values = {name: getattr(nominal, name) for name in PLANT_FIELDS}
    values.update({k: float(v) for k, v in changes.items()})
    params = RobotParams(**values, mass_max=nominal.mass_max)
    return None if params == nominal else params


__all__ = ["KINDS", "PLANT", "PLANT_FIELDS", "AxisTarget", "SweepError", "apply_case",
           "case_leaves", "check_value", "plant_params", "resolve", "valid_axis_names"]
