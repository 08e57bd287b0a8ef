"""The one TOML validator (benchmarks/tomlfile.py): file, key, value, valid keys, near misses."""

import pytest

from benchmarks.cases import load_case
from benchmarks.tomlfile import ArrayOf, Table, integer, load, number, one_of, string
from plant.errors import CaseError, InputError, SuiteError

SCHEMA = Table({"name": string(), "n": integer(ge=1), "mode": one_of(["a", "b"]),
                "rows": Table(other=Table({"x": number(gt=0, unit="m")})),
                "run": ArrayOf(Table({"case": string()}, required=("case",)))})


def _load(tmp_path, text):
    path = tmp_path / "f.toml"
    path.write_text(text)
    return load(path, SCHEMA, SuiteError, "suite")


def test_a_good_file_passes(tmp_path):
    data, raw = _load(tmp_path, 'name = "x"\nn = 2\n[rows.one]\nx = 1.0\n[[run]]\ncase = "c"\n')
    assert data["rows"]["one"]["x"] == 1.0 and raw.startswith(b"name")


@pytest.mark.parametrize(("text", "pattern"), [
    ("nmae = 'x'", r"f\.toml: unknown key 'nmae' \(value 'x'\); did you mean 'name'\?"),
    ("zzz = 1", r"unknown key 'zzz' \(value 1\); valid keys: \['mode', 'n', 'name'"),
    ("n = 0", r"key 'n' must be an integer >= 1, got 0"),
    ("n = true", r"key 'n' must be an integer >= 1, got True"),
    ("mode = 'c'", r"key 'mode' must be one of \['a', 'b'\], got 'c'"),
    ("[rows.one]\nx = -1.0", r"key 'rows.one.x' must be a number > 0 \(m\), got -1.0"),
    ("[rows.one]\ny = 1.0", r"unknown key 'rows.one.y'.*valid keys: \['rows.one.x'\]"),
    ("rows = 3", r"key 'rows' must be a table, got 3"),
    ("[[run]]\nkase = 'c'", r"key 'run\[0\].case' is missing"),
    ("run = 1", r"key 'run' must be an array of tables, got 1"),
])
def test_errors_name_file_key_value_and_near_misses(tmp_path, text, pattern):
    with pytest.raises(SuiteError, match=pattern) as info:
        _load(tmp_path, text + "\n")
    assert isinstance(info.value, InputError) and isinstance(info.value, ValueError)
    assert info.value.file.endswith("f.toml")


def test_a_case_typo_gets_the_key_it_meant(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text("[sensor]\nnoise_powr = 1e-8\n")
    with pytest.raises(CaseError, match=r"did you mean 'sensor.noise_power'\?") as info:
        load_case(path)
    assert info.value.key == "sensor.noise_powr" and info.value.value == 1e-8


def test_a_folder_or_missing_file_is_named(tmp_path):
    with pytest.raises(SuiteError, match="a folder"):
        load(tmp_path, SCHEMA, SuiteError, "suite")
    with pytest.raises(SuiteError, match="no such suite file"):
        load(tmp_path / "nope.toml", SCHEMA, SuiteError, "suite")


def test_every_input_error_is_one_family_the_cli_catches():
    from benchmarks.controller import TrackingController
    from plant import RobotParams, Simulator
    from plant.errors import OptionError, ParameterError, TwsbrError

    with pytest.raises(ParameterError):
        RobotParams(R=-1.0)
    with pytest.raises(ParameterError):
        Simulator(dt=0.001, input_delay=0.0015)
    with pytest.raises(OptionError):
        TrackingController(RobotParams(), "fancy")
    for cls in (ParameterError, OptionError, CaseError, SuiteError):
        assert issubclass(cls, InputError) and issubclass(cls, TwsbrError)
