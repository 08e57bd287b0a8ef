"""Which rows of a results table are which run: estimator name, options and controller.

A row of ``results.csv`` is named by its estimator *label* (``ahgo_theta20``), which a suite
chooses freely. What a claim (docs/model.md §9) or a figure needs is a run: an estimator name with
its options (§5), a case (§7), a mode (§6) and the controller's gains (§4). :func:`annotate`
adds that identity to every row, from the row's ``options`` and ``controller`` JSON cells and,
where those are empty (older results), from ``manifest.json``; :class:`RowSpec` declares a run
and :func:`select` finds its rows.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import pandas as pd

#: Defaults of the options that claims and figures select on (docs/model.md §5.1: θ = 10). An
#: option given with its default value names the same run as the option left out.
DEFAULT_OPTIONS: dict[str, dict[str, float]] = {"ahgo": {"theta": 10.0}}
#: Gains of the controller when neither the row nor the manifest says (§4: the default).
DEFAULT_GAINS = "lqr"
#: Columns added by :func:`annotate`.
NAME, OPTIONS, GAINS, LAM = "est_name", "est_options", "ctrl_gains", "ctrl_lam"


def _json_object(cell: object) -> dict[str, Any] | None:
    """The JSON object of a cell, or ``None`` when the cell is empty or not an object."""
    if not isinstance(cell, str) or not cell.strip():
        return None
    try:
        value = json.loads(cell)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def _number(value: object) -> object:
    """Numbers as floats (``20`` and ``20.0`` name the same option value), others as they are."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return value


def normalise_options(name: str, options: Mapping[str, object]) -> str:
    """Canonical JSON of the options that differ from :data:`DEFAULT_OPTIONS` of ``name``."""
    defaults = DEFAULT_OPTIONS.get(name, {})
    kept = {k: _number(v) for k, v in options.items()
            if k != "name" and not (k in defaults and _number(v) == defaults[k])}
    return json.dumps(kept, sort_keys=True)


@dataclass(frozen=True)
class RowSpec:
    """A run that a claim or a figure needs: the rows of every seed of one estimator setup.

    Attributes
    ----------
    case : str
        Case name (§7).
    estimator : str
        Estimator name (§5: ``ahgo``, ``hgo``, ``ekf``, ``ukf``, ``oracle``), not its label.
    mode : str
        ``"closed"`` or ``"shadow"`` (§6).
    options : tuple of (str, float)
        The options that differ from the defaults; ``()``: the estimator's defaults.
    gains : str
        Gains of the controller (§4), the default LQR unless said.
    """

    case: str
    estimator: str
    mode: str
    options: tuple[tuple[str, float], ...] = ()
    gains: str = DEFAULT_GAINS

    def describe(self) -> str:
        """``case/estimator (options)/mode``: ``disturbance_noise/ahgo (theta = 20)/closed``."""
        opts = ", ".join(f"{k} = {v:g}" for k, v in self.options)
        est = f"{self.estimator} ({opts})" if opts else self.estimator
        ctrl = "" if self.gains == DEFAULT_GAINS else f", {self.gains} gains"
        return f"{self.case}/{est}/{self.mode}{ctrl}"


def annotate(df: pd.DataFrame, manifest: Mapping[str, Any]) -> pd.DataFrame:
    """A copy of ``df`` with the identity of every row (estimator name, options, gains, λ).

    Added columns: :data:`NAME`, :data:`OPTIONS`, :data:`GAINS` and :data:`LAM`. The
    estimator's name and options come from the row's ``options`` cell
    (``{"name": ..., **options}``), else from ``manifest["estimators"][label]``, else the
    label is taken as the name (``--estimator ahgo`` gives label = name). The gains and λ come from
    the row's ``controller`` cell, else from the manifest's ``controller_gains`` and
    ``controller_options`` (results written before the per-row column), else
    :data:`DEFAULT_GAINS`.

    Parameters
    ----------
    df : pandas.DataFrame
        A results table (``case``, ``estimator``, ``mode``, ``seed`` at least).
    manifest : mapping
        ``manifest.json`` of the results folder (may be empty).

    Returns
    -------
    pandas.DataFrame
        ``df`` with the four columns added; :data:`OPTIONS` is :func:`normalise_options`.
    """
    specs = manifest.get("estimators") or {}
    plan_gains = str(manifest.get("controller_gains") or DEFAULT_GAINS)
    plan_lam = (manifest.get("controller_options") or {}).get("lam", math.nan)
    names, options, gains, lams = [], [], [], []
    for i in range(len(df)):
        label = str(df["estimator"].iloc[i])
        est = (_json_object(df["options"].iloc[i]) if "options" in df else None)
        if est is None and isinstance(specs.get(label), Mapping):
            est = {"name": specs[label].get("name", label), **(specs[label].get("options") or {})}
        est = est or {"name": label}
        name = str(est.get("name", label))
        ctrl = _json_object(df["controller"].iloc[i]) if "controller" in df else None
        ctrl = ctrl or {"gains": plan_gains, "lam": plan_lam}
        names.append(name)
        options.append(normalise_options(name, est))
        gains.append(str(ctrl.get("gains", plan_gains)))
        lams.append(float(ctrl["lam"]) if ctrl.get("lam") is not None else math.nan)
    out = df.copy()
    out[NAME], out[OPTIONS], out[GAINS], out[LAM] = names, options, gains, lams
    return out


def select(df: pd.DataFrame, spec: RowSpec) -> pd.DataFrame:
    """The rows of ``spec`` in an :func:`annotate`-d table, every seed, in seed order.

    When several labels are the same run (two labels with identical options), the rows of the
    first label in table order are returned. Empty when there is no such row.
    """
    if df.empty:
        return df
    sel = ((df["case"].astype(str) == spec.case) & (df["mode"].astype(str) == spec.mode)
           & (df[NAME] == spec.estimator) & (df[GAINS] == spec.gains)
           & (df[OPTIONS] == normalise_options(spec.estimator, dict(spec.options))))
    rows = df[sel]
    if rows.empty:
        return rows
    first = str(rows["estimator"].iloc[0])
    return rows[rows["estimator"].astype(str) == first].sort_values("seed")


def label_of(df: pd.DataFrame, spec: RowSpec) -> str | None:
    """The estimator label of ``spec``'s rows, ``None`` when absent."""
    rows = select(df, spec)
    return None if rows.empty else str(rows["estimator"].iloc[0])
