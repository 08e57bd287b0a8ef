"""Equations of motion of the robot: typed public functions (docs/model.md §2, §4)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant import kernels
from plant.params import RobotParams


def _state(q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = np.asarray(q, dtype=np.float64)
    qd = np.asarray(qd, dtype=np.float64)
    if q.shape != (3,) or qd.shape != (3,):
        raise ValueError(f"q and qd must have shape (3,), got {q.shape} and {qd.shape}")
    return q, qd


def _fg_arrays(vals: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    f1, f2, f3, g11, g21, g32 = vals
    F = np.array([f1, f2, f3])
    G = np.array([[g11, 0.0], [g21, 0.0], [0.0, g32]])
    return F, G


def dynamics(
    q: np.ndarray, qd: np.ndarray, mass: float, params: RobotParams
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``F`` (3,) and ``G`` (3, 2) of ``q'' = F(q, q', M) + G(q, M) u`` (§2).

    Parameters
    ----------
    q : array_like, shape (3,)
        ``[x, psi, delta]`` (m, rad, rad).
    qd : array_like, shape (3,)
        ``[x', psi', delta']``.
    mass : float
        Body mass ``M = m_l + m_u`` (kg), must exceed ``m_l``.
    params : RobotParams
        Known parameters (§1).
    """
    q, qd = _state(q, qd)
    mass = params.check_mass(mass)
    return _fg_arrays(kernels.fg(q[1], qd[0], qd[1], qd[2], mass, params.as_array()))


def dynamics_dmass(
    q: np.ndarray, qd: np.ndarray, mass: float, params: RobotParams
) -> tuple[np.ndarray, np.ndarray]:
    """Return the analytic ``dF/dM`` (3,) and ``dG/dM`` (3, 2) (§2)."""
    q, qd = _state(q, qd)
    mass = params.check_mass(mass)
    return _fg_arrays(kernels.fg_dmass(q[1], qd[0], qd[1], qd[2], mass, params.as_array()))


def energy(q: np.ndarray, qd: np.ndarray, mass: float, params: RobotParams) -> float:
    """Mechanical energy ``E = ½ I1 x'² + b c x' psi' + ½ I2 psi'² + ½ I3 delta'² + b g c`` (§2)."""
    q, qd = _state(q, qd)
    mass = params.check_mass(mass)
    return float(kernels.energy_k(q[1], qd[0], qd[1], qd[2], mass, params.as_array()))


def input_power(qd: np.ndarray, u: np.ndarray, params: RobotParams) -> float:
    """Power delivered by the inputs, ``tau_psi (x'/R - psi') + tau_delta (D/2R) delta'`` (§2)."""
    qd = np.asarray(qd, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    return float(u[0] * (qd[0] / params.R - qd[1]) + u[1] * params.D / (2 * params.R) * qd[2])


@dataclass(frozen=True)
class UprightLinearization:
    """The (x, psi) block of the model linearised at upright rest (§4).

    ``A`` acts on ``z = [x, psi, x', psi']`` and ``B`` on ``tau_psi``.
    """

    a1: float
    a2: float
    g1: float
    g2: float
    A: np.ndarray
    B: np.ndarray

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (open loop)."""
        return np.linalg.eigvals(self.A)


def linearize_upright(mass: float, params: RobotParams) -> UprightLinearization:
    """Linearise the (x, psi) dynamics at ``q = q' = 0`` (§4).

    ``a1 = df1/dpsi = -b² g / Den0``, ``a2 = df2/dpsi = I1 b g / Den0``, ``g1 = g11``,
    ``g2 = g21`` with ``Den0 = I1 I2 - b²`` and ``I1``, ``b``, ``I2`` of §2 from
    :func:`plant.kernels.inertias`.

    Parameters
    ----------
    mass : float
        Body mass ``M`` (kg), must exceed ``m_l``.
    params : RobotParams
        Known parameters (§1).

    Returns
    -------
    UprightLinearization
        ``a1``, ``a2``, ``g1``, ``g2`` and ``A`` (4, 4), ``B`` (4, 1) on ``[x, psi, x', psi']``.
    """
    mass = params.check_mass(mass)
    _, _, I1, b, I2, _, _ = kernels.inertias(0.0, mass, params.as_array())
    den0 = I1 * I2 - b * b
    a1 = -b * b * params.g / den0
    a2 = I1 * b * params.g / den0
    g1 = (I2 / params.R + b) / den0
    g2 = -(I1 + b / params.R) / den0
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, a1, 0, 0], [0, a2, 0, 0]], dtype=float)
    B = np.array([[0.0], [0.0], [g1], [g2]])
    return UprightLinearization(a1=a1, a2=a2, g1=g1, g2=g2, A=A, B=B)
