"""The option declaration machinery (estimators.options): specs, parsing, docstrings."""

import dataclasses
import math

import pytest

from estimators.options import (
    NoOptions,
    OptionSet,
    OptionSpec,
    option,
    options_section,
    section_of,
    with_options_section,
)
from plant.errors import InputError, OptionError


@dataclasses.dataclass(frozen=True, kw_only=True)
class Base(OptionSet):
    gain: float = option(2.0, min=0.0, min_inclusive=False, unit="1/s", doc="A gain.")
    lim: float | None = option(None, min="lo", max="hi", doc="Limited; None: none.")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Child(Base):
    frac: float = option(0.5, min=0.0, max=1.0, max_inclusive=False, doc="A fraction.")
    count: int = option(3, min=1, max=10, kind=int, doc="A count.")


LIMITS = {"lo": -1.0, "hi": 4.0}


def test_specs_follow_the_declaration_and_inheritance():
    specs = Child.specs()
    assert list(specs) == ["gain", "lim", "frac", "count"]
    assert specs["gain"] == OptionSpec("gain", 2.0, float, 0.0, None, False, True, "1/s",
                                       "A gain.")
    assert Child.defaults() == {"gain": 2.0, "lim": None, "frac": 0.5, "count": 3}
    assert list(Base.specs()) == ["gain", "lim"]
    assert NoOptions.specs() == {}


def test_bounds_text():
    s = Child.specs()
    assert s["gain"].bounds_text() == "> 0.0"
    assert s["lim"].bounds_text() == "in [lo, hi]"
    assert s["lim"].bounds_text(LIMITS) == "in [-1.0, 4.0]"
    assert s["frac"].bounds_text() == "in [0.0, 1.0)"
    assert dataclasses.replace(s["gain"], min=None, max=3.0, max_inclusive=False
                               ).bounds_text() == "< 3.0"
    assert s["lim"].type_name == "float or None" and s["count"].type_name == "int"


def test_parse_converts_and_checks():
    o = Child.parse({"gain": 3, "lim": 4, "count": 7.0}, owner="demo", limits=LIMITS)
    assert o == Child(gain=3.0, lim=4.0, frac=0.5, count=7)
    assert type(o.gain) is float and type(o.count) is int
    assert Child.parse({}, owner="demo", limits=LIMITS) == Child()
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.gain = 1.0


@pytest.mark.parametrize(("values", "match"), [
    ({"gain": 0.0}, r"option 'gain' of estimator 'demo' must be finite and > 0.0 1/s, got 0.0"),
    ({"lim": 4.5}, r"'lim'.*in \[-1.0, 4.0\], got 4.5"),
    ({"frac": 1.0}, r"'frac'.*in \[0.0, 1.0\), got 1.0"),
    ({"count": 2.5}, r"'count'.*whole number, got 2.5"),
    ({"count": 11}, r"'count'.*in \[1.0, 10.0\], got 11"),
    ({"gain": 10**400}, r"'gain'.*finite.*got 1000"),
    ({"gain": "2"}, r"'gain'.*must be a number, got '2'"),
    ({"gain": None}, r"'gain'.*must be a number, got None"),
    ({"gain": False}, r"'gain'.*boolean False"),
    ({"gian": 1.0}, r"unknown option\(s\) \['gian'\] for estimator 'demo'; valid options"),
])
def test_parse_refuses(values, match):
    with pytest.raises(OptionError, match=match) as info:
        Child.parse(values, owner="demo", limits=LIMITS)
    assert isinstance(info.value, InputError) and isinstance(info.value, ValueError)
    assert info.value.key == next(iter(values))


def test_named_bounds_need_their_limits():
    with pytest.raises(KeyError, match="'lo'"):
        Child.parse({"lim": 1.0}, owner="demo")


def test_declaration_errors():
    with pytest.raises(ValueError, match="one-line doc"):
        option(1.0, doc="")
    with pytest.raises(ValueError, match="one-line doc"):
        option(1.0, doc="two\nlines")
    with pytest.raises(TypeError, match="kind"):
        option(1.0, kind=complex, doc="A number.")

    @dataclasses.dataclass(frozen=True, kw_only=True)
    class Plain(OptionSet):
        x: float = 1.0

    with pytest.raises(TypeError, match="not declared with option"):
        Plain.specs()


def test_docstring_section_is_generated_and_placed_before_notes():
    doc = """Summary.

    More text.

    Notes
    -----
    A note.
    """
    out = with_options_section(doc, Child)
    assert out.index("Options\n-------") < out.index("Notes\n-----")
    assert section_of(out) == options_section(Child)
    assert "gain : float, default 2.0, > 0.0, 1/s\n    A gain.\n" in out
    assert "count : int, default 3, in [1.0, 10.0]\n    A count.\n" in out
    assert with_options_section(None, NoOptions) == options_section(NoOptions)
    assert section_of("no section here") == ""


def test_spec_check_of_a_nullable_option_accepts_none_only_there():
    s = Child.specs()
    assert s["lim"].check(None, "demo", LIMITS) is None
    assert math.isclose(s["lim"].check(-1, "demo", LIMITS), -1.0)
