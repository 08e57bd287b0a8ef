"""A batch of runs: jobs over (case, mode, seed, estimators), from flags or a suite file (§6, §7).

A suite file (TOML) is data; users add their own::

    root_seed = 2020
    modes = ["closed", "shadow"]
    controller_gains = "lqr"
    cases = ["nominal", "disturbance_noise"]     # built-in names or paths to case files
    [seeds]
    stochastic = 10      # seeds for cases with noise or dropout
    deterministic = 1    # seeds for the others
    [estimators.ahgo]
    name = "ahgo"
    [estimators.ahgo_theta20]
    name = "ahgo"
    options = { theta = 20.0 }
    cases = ["disturbance_noise"]                # optional: only these cases

Seeds (§6): one root seed per suite; the noise stream of (case, seed) is
``SeedSequence([root_seed, crc32(case), seed])``, shared by every estimator.
``controller_options`` (a table, e.g. ``{ lam = 5.0 }`` for the isotropic gains) go to
:class:`benchmarks.controller.TrackingController`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import estimators
from benchmarks.cases import get_case
from benchmarks.controller import GAINS
from benchmarks.runner import MODES, EstimatorSpec
from benchmarks.tomlfile import read_toml
from plant.errors import CaseError, SuiteError

SUITES_DIR = Path(__file__).with_name("suites")


@dataclass(frozen=True)
class Job:
    """One pass of the runner: a case and seed, in one mode, for one or more estimators."""

    case: str
    mode: str
    seed: int
    specs: tuple[EstimatorSpec, ...]
    source: str = ""  # built-in name or file of the case; defaults to ``case``

    @property
    def case_ref(self) -> str:
        """What :func:`benchmarks.cases.get_case` loads."""
        return self.source or self.case

    def keys(self) -> list[tuple[str, str, str, int]]:
        """``(case, estimator, mode, seed)`` of every row this job writes."""
        return [(self.case, s.label, self.mode, self.seed) for s in self.specs]


@dataclass
class Plan:
    """Everything a batch runs, in a deterministic order."""

    jobs: list[Job]
    root_seed: int = 0
    gains: str = "lqr"
    controller_options: dict[str, float] = field(default_factory=dict)
    suite_file: str = ""
    suite_sha256: str = ""
    estimator_specs: dict[str, EstimatorSpec] = field(default_factory=dict)

    @property
    def n_rows(self) -> int:
        """Number of result rows the plan writes."""
        return sum(len(j.specs) for j in self.jobs)


def parse_value(text: str) -> Any:
    """Parse a ``--option`` value: bool, int, float, or else the string itself."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def parse_options(items: list[str], labels: list[str]) -> dict[str, dict[str, Any]]:
    """``key=value`` (every estimator declaring ``key``) or ``label.key=value`` -> per label."""
    out: dict[str, dict[str, Any]] = {lab: {} for lab in labels}
    for item in items:
        if "=" not in item:
            raise SuiteError(f"--option must be key=value or estimator.key=value, got {item!r}")
        key, value = item.split("=", 1)
        target = [lab for lab in labels if key.startswith(f"{lab}.")]
        if target:
            lab = target[0]
            out[lab][key[len(lab) + 1:]] = parse_value(value)
            continue
        takers = [lab for lab in labels if key in estimators.get(lab).OPTIONS]
        if not takers:
            valid = {lab: sorted(estimators.get(lab).OPTIONS) for lab in labels}
            raise SuiteError(f"--option {key!r} is not an option of {labels}; valid: {valid}")
        for lab in takers:
            out[lab][key] = parse_value(value)
    return out


def _seeds_for(case_name: str, stochastic: int, deterministic: int) -> list[int]:
    return list(range(stochastic if get_case(case_name).stochastic else deterministic))


def unique_cases(refs: list[str], where: str = "--case") -> list[str]:
    """Drop repeated case references; two different files with one case name are an error."""
    names: dict[str, str] = {}
    out = []
    for ref in refs:
        name = get_case(ref).name
        if name in names and names[name] != ref:
            raise SuiteError(f"{where}: {names[name]!r} and {ref!r} are both case {name!r}; "
                             "case names must be unique in a batch")
        if name not in names:
            names[name] = ref
            out.append(ref)
    return out


def _jobs(cases: list[str], modes: list[str], specs: list[EstimatorSpec],
          only: dict[str, list[str] | None], seeds: dict[str, list[int]]) -> list[Job]:
    jobs = []
    for ref in cases:
        case = get_case(ref).name
        chosen = tuple(s for s in specs if only.get(s.label) is None or ref in only[s.label])
        if not chosen:
            continue
        for mode in modes:
            for seed in seeds[ref]:
                if mode == "shadow":
                    jobs.append(Job(case, mode, seed, chosen, ref))
                else:
                    jobs.extend(Job(case, mode, seed, (s,), ref) for s in chosen)
    return jobs


CONTROLLER_OPTIONS = ("lam", "torque_limit", "mass_grid")


def check_controller_options(options: Any, where: str) -> dict[str, float]:
    """Validate controller options: known keys, numbers > 0; errors name ``where`` and key."""
    if not isinstance(options, dict):
        raise SuiteError(f"{where} must be a table of {list(CONTROLLER_OPTIONS)}, "
                         f"got {options!r}")
    out = {}
    for key, value in options.items():
        if key not in CONTROLLER_OPTIONS:
            raise SuiteError(f"{where}: unknown key {key!r} (value {value!r}); "
                             f"valid keys: {list(CONTROLLER_OPTIONS)}")
        if (not isinstance(value, (int, float)) or isinstance(value, bool)
                or not value > 0 or value == float("inf")):
            raise SuiteError(f"{where}: key {key!r} must be a finite number > 0, got {value!r}")
        out[key] = float(value)
    return out


def plan_from_flags(cases: list[str], names: list[str], options: list[str], seeds: int,
                    modes: list[str], gains: str, root_seed: int = 0,
                    controller_options: dict[str, float] | None = None) -> Plan:
    """A plan from the command line: every case x estimator, ``seeds`` seeds each."""
    if seeds < 1:
        raise SuiteError(f"--seeds must be >= 1, got {seeds}")
    if root_seed < 0:
        raise SuiteError(f"--root-seed must be >= 0, got {root_seed}")
    for name in names:
        estimators.get(name)
    for mode in modes:
        if mode not in MODES:
            raise SuiteError(f"unknown mode {mode!r}; valid: {list(MODES)}")
    if gains not in GAINS:
        raise SuiteError(f"unknown controller gains {gains!r}; valid: {list(GAINS)}")
    cases = unique_cases(cases)
    labels = list(dict.fromkeys(names))
    per = parse_options(options, labels)
    specs = [EstimatorSpec(lab, lab, per[lab]) for lab in labels]
    for spec in specs:  # options are checked now, not in a worker halfway through
        spec.build(estimators.EstimatorSetup())
    jobs = _jobs(cases, modes, specs, {}, {c: list(range(seeds)) for c in cases})
    ctrl = check_controller_options(controller_options or {}, "controller options")
    return Plan(jobs, root_seed, gains, ctrl, estimator_specs={s.label: s for s in specs})


_SUITE_KEYS = {"description", "root_seed", "modes", "controller_gains", "controller_options",
               "cases", "seeds", "estimators"}
_SPEC_KEYS = {"name", "options", "cases"}


def load_suite(path: str | Path) -> Plan:
    """Load and validate a suite file into a :class:`Plan`."""
    path = Path(path)
    if not path.exists() and (SUITES_DIR / f"{path}.toml").exists():
        path = SUITES_DIR / f"{path}.toml"
    data, raw = read_toml(path, SuiteError, "suite")

    def fail(key: str, value: Any, expected: str) -> SuiteError:
        return SuiteError(f"{path}: key {key!r} must be {expected}, got {value!r}")

    for key, value in data.items():
        if key not in _SUITE_KEYS:
            raise SuiteError(f"{path}: unknown key {key!r} (value {value!r}); "
                             f"valid keys: {sorted(_SUITE_KEYS)}")
    root_seed = data.get("root_seed", 0)
    if not isinstance(root_seed, int) or isinstance(root_seed, bool) or root_seed < 0:
        raise fail("root_seed", root_seed, "an integer >= 0")
    modes = data.get("modes", ["closed"])
    if not isinstance(modes, list) or not modes or any(m not in MODES for m in modes):
        raise fail("modes", modes, f"a non-empty list of {list(MODES)}")
    gains = data.get("controller_gains", "lqr")
    if gains not in GAINS:
        raise fail("controller_gains", gains, f"one of {list(GAINS)}")
    ctrl = check_controller_options(data.get("controller_options", {}),
                                    f"{path}: key 'controller_options'")
    cases = data.get("cases")
    if not isinstance(cases, list) or not cases or not all(isinstance(c, str) for c in cases):
        raise fail("cases", cases, "a non-empty list of case names or files")
    try:
        cases = unique_cases(cases, f"{path}: key 'cases'")
    except CaseError as exc:
        raise SuiteError(f"{path}: key 'cases': {exc}") from None
    seeds = data.get("seeds", {})
    if not isinstance(seeds, dict):
        raise fail("seeds", seeds, "a table")
    counts = {}
    for key, value in seeds.items():
        if key not in ("stochastic", "deterministic"):
            raise SuiteError(f"{path}: unknown key 'seeds.{key}' (value {value!r}); "
                             "valid keys: ['seeds.deterministic', 'seeds.stochastic']")
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise fail(f"seeds.{key}", value, "an integer >= 1")
        counts[key] = value
    table = data.get("estimators")
    if not isinstance(table, dict) or not table:
        raise fail("estimators", table, "a table of estimator rows")
    specs, only = [], {}
    for label, entry in table.items():
        where = f"estimators.{label}"
        if not isinstance(entry, dict):
            raise fail(where, entry, "a table")
        for key in entry:
            if key not in _SPEC_KEYS:
                raise SuiteError(f"{path}: unknown key '{where}.{key}' (value {entry[key]!r}); "
                                 f"valid keys: {sorted(_SPEC_KEYS)}")
        name = entry.get("name", label)
        options = entry.get("options", {})
        if not isinstance(options, dict):
            raise fail(f"{where}.options", options, "a table")
        spec = EstimatorSpec(label, name, options)
        try:
            spec.build(estimators.EstimatorSetup())
        except ValueError as exc:
            raise SuiteError(f"{path}: key {where!r}: {exc}") from None
        sub = entry.get("cases")
        if sub is not None and (not isinstance(sub, list) or any(c not in cases for c in sub)):
            raise fail(f"{where}.cases", sub, f"a list of cases of this suite {cases}")
        specs.append(spec)
        only[label] = sub
    seed_lists = {c: _seeds_for(c, counts.get("stochastic", 1), counts.get("deterministic", 1))
                  for c in cases}
    jobs = _jobs(cases, modes, specs, only, seed_lists)
    return Plan(jobs, root_seed, gains, ctrl, str(path), hashlib.sha256(raw).hexdigest(),
                {s.label: s for s in specs})
