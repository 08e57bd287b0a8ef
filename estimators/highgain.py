"""Options and configuration shared by the high-gain observers (docs/model.md §5.1, §5.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.base import mass0_option
from estimators.layouts import HG_CONFIG
from estimators.options import OptionSet, option
from plant.params import RobotParams


@dataclass(frozen=True, kw_only=True)
class HighGainOptions(OptionSet):
    """Options common to the AHGO and the HGO, with their §5.1 defaults."""

    theta: float = option(10.0, min=0.0, min_inclusive=False,
                          doc="High-gain parameter θ: the speed of the observer (§5.1).")
    K1: float = option(2.0, min=0.0, min_inclusive=False,
                       doc="Gain K1 of K = [K1 I; K2 I]; 2 and 1 put the poles of A - K C at -1.")
    K2: float = option(1.0, min=0.0, min_inclusive=False,
                       doc="Gain K2 of K = [K1 I; K2 I] (§5.1).")
    psi_sat: float = option(0.6, min=0.0, min_inclusive=False, unit="rad",
                            doc="Pitch saturation ± psi_sat of the Lipschitz prolongation phi_s.")
    vel_sat: float = option(5.0, min=0.0, min_inclusive=False, unit="m/s or rad/s",
                            doc="Velocity saturation ± vel_sat of the prolongation phi_s.")
    mass0: float | None = mass0_option(
        "Initial mass estimate rhô(0), the HGO's fixed mass; None: the case's initial guess.")


def high_gain_config(opts: HighGainOptions, params: RobotParams, mu: float = 1.0) -> np.ndarray:
    """Pack the validated ``opts`` as :data:`~estimators.layouts.HG_CONFIG` for the kernels.

    Parameters
    ----------
    opts : HighGainOptions
        The observer's options.
    params : RobotParams
        Their admissible mass range ``[mass_min, mass_max]`` (§1) closes the array.
    mu : float
        Forgetting factor of ``S`` (the AHGO's; unused by the HGO).

    Returns
    -------
    ndarray, shape (8,)
        ``[theta, mu, K1, K2, psi_sat, vel_sat, mass_min, mass_max]``.
    """
    return HG_CONFIG.pack(theta=opts.theta, mu=mu, K1=opts.K1, K2=opts.K2,
                          psi_sat=opts.psi_sat, vel_sat=opts.vel_sat,
                          mass_min=float(params.mass_min), mass_max=float(params.mass_max))
