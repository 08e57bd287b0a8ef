"""Estimator options declared once: a frozen dataclass per estimator (docs/model.md §5).

Each estimator declares its options as the fields of one frozen dataclass derived from
:class:`OptionSet`, every field made by :func:`option` with its default, bounds, unit and a
one-line description, in the manner of Stone Soup's ``Property``::

    @dataclass(frozen=True, kw_only=True)
    class AHGOOptions(HighGainOptions):
        mu: float = option(1.0, min=0.0, doc="Forgetting factor of S.")

Options shared by a family (the high-gain observers, the Kalman filters) are declared once in
a common base and inherited. Everything else is derived from that one declaration:

- validation, :meth:`OptionSet.parse`: unknown names, booleans, non-numbers, non-finite
  values and values out of bounds raise :class:`plant.errors.OptionError` naming the option,
  the estimator and the value;
- the records :class:`OptionSpec` returned by :meth:`OptionSet.specs` (and
  :func:`estimators.option_specs`);
- the name -> default mapping ``OPTIONS`` and the "Options" section of each estimator's class
  docstring (:func:`options_section`), both set by :class:`estimators.base.Estimator`.

A bound may be a number or the name of a field of :class:`plant.params.RobotParams` (§1),
e.g. ``"mass_min"``: it is then resolved against the parameters of the run when the options
are parsed. An option whose default is ``None`` also accepts ``None`` (its doc line says what
``None`` means).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self

import numpy as np

from plant.errors import OptionError

#: Key of an option's :class:`OptionSpec` in its dataclass field's metadata.
_META_KEY = "twsbr_option"
#: Option kinds :func:`option` accepts.
KINDS: tuple[type, ...] = (float, int)

Bound = float | str | None
#: The specs of each option class, built once.
_SPECS: dict[type, dict[str, OptionSpec]] = {}


@dataclass(frozen=True)
class OptionSpec:
    """The declaration of one estimator option.

    Attributes
    ----------
    name : str
        The option's name (its dataclass field).
    default : float, int or None
        Value used when the option is not given; ``None`` also makes ``None`` a valid value.
    kind : type
        ``float`` or ``int``: the type a given value is converted to.
    min, max : float, str or None
        Lower and upper bound; a string names a :class:`plant.params.RobotParams` field
        resolved when the options are parsed; ``None``: unbounded on that side.
    min_inclusive, max_inclusive : bool
        Whether the value may equal the bound.
    unit : str
        Unit of the value, empty if dimensionless.
    doc : str
        One-line description.
    """

    name: str
    default: Any
    kind: type = float
    min: Bound = None
    max: Bound = None
    min_inclusive: bool = True
    max_inclusive: bool = True
    unit: str = ""
    doc: str = ""

    @property
    def nullable(self) -> bool:
        """Whether ``None`` is a valid value (it is the default)."""
        return self.default is None

    @property
    def type_name(self) -> str:
        """``"float"``, ``"int"``, or ``"float or None"`` when ``None`` is allowed."""
        return self.kind.__name__ + (" or None" if self.nullable else "")

    def bounds_text(self, limits: Mapping[str, float] | None = None) -> str:
        """The bounds as text: ``"> 0.0"``, ``">= 0.0"``, ``"in [mass_min, mass_max]"``.

        Parameters
        ----------
        limits : mapping, optional
            Values of the named bounds; without it the names are shown.
        """
        lo, hi = (_show(b, limits) for b in (self.min, self.max))
        if self.min is not None and self.max is not None:
            left = "[" if self.min_inclusive else "("
            right = "]" if self.max_inclusive else ")"
            return f"in {left}{lo}, {hi}{right}"
        if self.min is not None:
            return f"{'>=' if self.min_inclusive else '>'} {lo}"
        if self.max is not None:
            return f"{'<=' if self.max_inclusive else '<'} {hi}"
        return "any"

    def check(self, value: Any, owner: str, limits: Mapping[str, float] | None = None) -> Any:
        """Return ``value`` converted to :attr:`kind`, or ``None`` where allowed.

        Parameters
        ----------
        value : object
            The given value.
        owner : str
            Name of the estimator, for the messages.
        limits : mapping, optional
            Values of the bounds given by name (the fields of ``RobotParams``).

        Raises
        ------
        plant.errors.OptionError
            Naming the option, the estimator and the value, if the value is a boolean (a TOML
            ``true`` is not a number here, although Python's ``float(True)`` is 1.0), not a
            number (a string is not one), not finite, not whole for an ``int`` option, or out
            of bounds.
        """
        if value is None and self.nullable:
            return None
        where = f"option {self.name!r} of estimator {owner!r}"
        if isinstance(value, (bool, np.bool_)):
            raise OptionError(f"{where} must be a number, got the boolean {value!r}",
                              key=self.name, value=value)
        if not isinstance(value, numbers.Real):
            raise OptionError(f"{where} must be a number, got {value!r}", key=self.name,
                              value=value)
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the float range
            number = math.inf
        if self.kind is int and math.isfinite(number) and number != math.floor(number):
            raise OptionError(f"{where} must be a whole number, got {value!r}", key=self.name,
                              value=value)
        lo, hi = (_resolve(b, limits) for b in (self.min, self.max))
        bad = not math.isfinite(number)
        if lo is not None:
            bad = bad or (number < lo if self.min_inclusive else number <= lo)
        if hi is not None:
            bad = bad or (number > hi if self.max_inclusive else number >= hi)
        if bad:
            bounds = "" if lo is None and hi is None else f" and {self.bounds_text(limits)}"
            unit = f" {self.unit}" if self.unit and bounds else ""
            raise OptionError(f"{where} must be finite{bounds}{unit}, got {value!r}",
                              key=self.name, value=value)
        return int(number) if self.kind is int else number


def _resolve(bound: Bound, limits: Mapping[str, float] | None) -> float | None:
    if bound is None or not isinstance(bound, str):
        return bound
    if limits is None or bound not in limits:
        raise KeyError(f"bound {bound!r} is not among the limits given: {sorted(limits or {})}")
    return float(limits[bound])


def _show(bound: Bound, limits: Mapping[str, float] | None) -> str:
    if bound is None:
        return ""
    if isinstance(bound, str) and limits is None:
        return bound
    return repr(float(_resolve(bound, limits)))


def option(default: Any, *, min: Bound = None, max: Bound = None,
           min_inclusive: bool = True, max_inclusive: bool = True, unit: str = "",
           doc: str, kind: type = float) -> Any:
    """Declare an option: a dataclass field carrying its :class:`OptionSpec` as metadata.

    Parameters
    ----------
    default : float, int or None
        The default; ``None`` also makes ``None`` a valid value.
    min, max : float, str or None
        Bounds (a string: a :class:`plant.params.RobotParams` field, resolved at parse time).
    min_inclusive, max_inclusive : bool
        Whether the bounds themselves are allowed.
    unit : str
        Unit of the value.
    doc : str
        One-line description (required).
    kind : type
        ``float`` or ``int``.

    Returns
    -------
    dataclasses.Field
        To be assigned to a field of an :class:`OptionSet` dataclass.
    """
    if kind not in KINDS:
        raise TypeError(f"option kind must be one of {KINDS}, got {kind!r}")
    if not doc or "\n" in doc:
        raise ValueError(f"an option needs a one-line doc, got {doc!r}")
    spec = OptionSpec(name="", default=default, kind=kind, min=min, max=max,
                      min_inclusive=min_inclusive, max_inclusive=max_inclusive, unit=unit,
                      doc=doc)
    return dataclasses.field(default=default, metadata={_META_KEY: spec})


@dataclass(frozen=True, kw_only=True)
class OptionSet:
    """Base of the option dataclasses: an estimator's validated options as attributes.

    Subclasses are frozen, keyword-only dataclasses whose fields are all made by
    :func:`option`. Build an instance with :meth:`parse`, which validates; the constructor
    itself checks nothing.
    """

    @classmethod
    def specs(cls) -> dict[str, OptionSpec]:
        """Name -> :class:`OptionSpec` of every option, in declaration order (a new dict)."""
        cached = _SPECS.get(cls)
        if cached is None:
            cached = {}
            for f in dataclasses.fields(cls):
                spec = f.metadata.get(_META_KEY)
                if spec is None:
                    raise TypeError(f"{cls.__qualname__}.{f.name} is not declared with option()")
                cached[f.name] = dataclasses.replace(spec, name=f.name)
            _SPECS[cls] = cached
        return dict(cached)

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """Name -> default of every option, in declaration order."""
        return {name: spec.default for name, spec in cls.specs().items()}

    @classmethod
    def parse(cls, values: Mapping[str, Any], *, owner: str,
              limits: Mapping[str, float] | None = None) -> Self:
        """Validate ``values`` (the options given, the others take their defaults).

        Parameters
        ----------
        values : mapping
            Option name -> given value.
        owner : str
            Name of the estimator, for the messages.
        limits : mapping, optional
            Values of the bounds given by name (``RobotParams.to_dict()``).

        Returns
        -------
        OptionSet
            An instance of ``cls`` holding the converted values.

        Raises
        ------
        plant.errors.OptionError
            For an unknown option or a bad value (see :meth:`OptionSpec.check`).
        """
        specs = cls.specs()
        unknown = sorted(set(values) - set(specs))
        if unknown:
            raise OptionError(f"unknown option(s) {unknown} for estimator {owner!r}; "
                              f"valid options: {sorted(specs)}", key=unknown[0],
                              value=values[unknown[0]])
        checked = {name: spec.check(values.get(name, spec.default), owner, limits)
                   for name, spec in specs.items()}
        opts = cls(**checked)
        opts.check_together(owner)
        return opts

    def check_together(self, owner: str) -> None:
        """Check constraints that tie several options together (none here; for subclasses).

        Called by :meth:`parse` once every option is within its own bounds.

        Raises
        ------
        plant.errors.OptionError
            With "together" in the message, naming the options, the estimator and the values.
        """


@dataclass(frozen=True, kw_only=True)
class NoOptions(OptionSet):
    """The options of an estimator that has none."""


#: Heading of the generated section of the class docstrings.
SECTION = "Options"
#: numpydoc sections the generated one is placed before, when the docstring has them.
_LATER_SECTIONS = ("Notes", "References", "Examples")


def options_section(options: type[OptionSet]) -> str:
    """The numpydoc-style "Options" section of ``options`` (no indentation, ends in a newline).

    One entry per option: ``name : type, default D, bounds[, unit]`` and its doc line
    indented below, in declaration order.
    """
    lines = [SECTION, "-" * len(SECTION)]
    specs = options.specs()
    if not specs:
        lines.append("None: this estimator has no options.")
    for spec in specs.values():
        head = f"{spec.name} : {spec.type_name}, default {spec.default!r}, {spec.bounds_text()}"
        lines.append(head + (f", {spec.unit}" if spec.unit else ""))
        lines.append(f"    {spec.doc}")
    return "\n".join(lines) + "\n"


def with_options_section(doc: str | None, options: type[OptionSet]) -> str:
    """``doc`` (cleaned of its indentation) with :func:`options_section` inserted.

    The section goes before the first "Notes", "References" or "Examples" section of ``doc``
    if it has one, at its end otherwise.
    """
    text = inspect.cleandoc(doc or "")
    lines = text.splitlines()
    at = len(lines)
    for i in range(len(lines) - 1):
        if lines[i].strip() in _LATER_SECTIONS and set(lines[i + 1].strip()) == {"-"}:
            at = i
            break
    head = "\n".join(lines[:at]).rstrip()
    tail = "\n".join(lines[at:]).strip()
    parts = [head, options_section(options).rstrip()] + ([tail] if tail else [])
    return "\n\n".join(p for p in parts if p) + "\n"


def section_of(doc: str) -> str:
    """The "Options" section of a docstring made by :func:`with_options_section` (or "")."""
    lines = doc.splitlines()
    for i in range(len(lines) - 1):
        if lines[i] == SECTION and lines[i + 1] == "-" * len(SECTION):
            end = i + 2
            while end < len(lines) and lines[end].strip():
                end += 1
            return "\n".join(lines[i:end]) + "\n"
    return ""
