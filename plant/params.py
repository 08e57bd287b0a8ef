"""Robot parameters (docs/model.md §1)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from plant.errors import ParameterError
from plant.layout import Layout

#: The parameter array ``p`` of the compiled kernels (:meth:`RobotParams.as_array`): one
#: element per known parameter of §1, named as the :class:`RobotParams` field it holds, in
#: this order. The index constants below and :meth:`RobotParams.as_array` derive from it;
#: the kernels read ``p[R_]``, ``p[G_]``... (numba freezes these module globals when it
#: compiles, and its cache keys on the kernel's own file only: clear ``__pycache__`` after
#: reordering this declaration).
PARAM_LAYOUT = Layout(("m_w", 1), ("R", 1), ("D", 1), ("J_w", 1), ("K_w", 1),
                      ("m_l", 1), ("J_l", 1), ("K_l", 1), ("l", 1), ("g", 1))
M_W = PARAM_LAYOUT.offset("m_w")
R_ = PARAM_LAYOUT.offset("R")
D_ = PARAM_LAYOUT.offset("D")
J_W = PARAM_LAYOUT.offset("J_w")
K_W = PARAM_LAYOUT.offset("K_w")
M_L = PARAM_LAYOUT.offset("m_l")
J_L = PARAM_LAYOUT.offset("J_l")
K_L = PARAM_LAYOUT.offset("K_l")
L_ = PARAM_LAYOUT.offset("l")
G_ = PARAM_LAYOUT.offset("g")
#: Length of the parameter array.
N_PARAMS = PARAM_LAYOUT.length


@dataclass(frozen=True)
class RobotParams:
    """Known parameters of the two-wheeled robot (docs/model.md §1).

    Parameters
    ----------
    m_w : float
        Mass of one wheel (kg).
    R : float
        Wheel radius (m).
    D : float
        Lateral distance between the wheels' contact patches (m).
    J_w : float
        Spin inertia of one wheel (kg m²).
    K_w : float
        Inertia of one wheel about a diameter (kg m²).
    m_l : float
        Mass of the lower body, centre of mass on the axle (kg).
    J_l : float
        Pitch inertia of the lower body about the axle (kg m²).
    K_l : float
        Yaw inertia of the lower body about the vertical axis (kg m²).
    l : float
        Height of the payload point mass on the stem (m).
    g : float
        Gravitational acceleration (m/s²).
    mass_min, mass_max : float
        Admissible range of the body mass M (kg); ``mass_min`` defaults to ``m_l + 0.5``.

    The body mass ``M = m_l + m_u`` is not a field: it is the unknown parameter rho.
    """

    m_w: float = 0.5
    R: float = 0.10
    D: float = 0.40
    J_w: float = 2.5e-3
    K_w: float = 1.25e-3
    m_l: float = 4.0
    J_l: float = 0.10
    K_l: float = 0.10
    l: float = 0.50
    g: float = 9.81
    mass_min: float | None = None
    mass_max: float = 30.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "mass_min" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise ParameterError(f"RobotParams.{f.name} must be a real number, got {value!r}")
            if not math.isfinite(value) or value <= 0.0:
                raise ParameterError(f"RobotParams.{f.name} must be finite and > 0, got {value!r}")
        if self.mass_min is None:
            object.__setattr__(self, "mass_min", self.m_l + 0.5)
        if self.mass_min <= self.m_l:
            raise ParameterError(
                f"RobotParams.mass_min must exceed m_l = {self.m_l}, got {self.mass_min!r}"
            )
        if self.mass_max <= self.mass_min:
            raise ParameterError(
                f"RobotParams.mass_max must exceed mass_min = {self.mass_min}, "
                f"got {self.mass_max!r}"
            )

    def as_array(self) -> np.ndarray:
        """The parameter array ``p`` of the compiled kernels, laid out by :data:`PARAM_LAYOUT`.

        Returns
        -------
        ndarray, shape (N_PARAMS,)
            A new float64 array; element ``PARAM_LAYOUT.offset(name)`` is the field ``name``.
        """
        out = PARAM_LAYOUT.zeros()
        for name in PARAM_LAYOUT.names:
            out[PARAM_LAYOUT.offset(name)] = getattr(self, name)
        return out

    def to_dict(self) -> dict[str, float]:
        """Return the parameters as a plain dictionary (for reports and manifests)."""
        return asdict(self)

    def check_mass(self, mass: float, name: str = "mass") -> float:
        """Return ``mass`` as a float; raise ``ValueError`` unless finite and ``> m_l``."""
        mass = float(mass)
        if not math.isfinite(mass) or mass <= self.m_l:
            raise ParameterError(f"{name} must be finite and > m_l = {self.m_l} kg, got {mass!r}")
        return mass
