"""Named layouts of the estimators' flat kernel arrays (docs/model.md §5.1-§5.3).

One :class:`plant.layout.Layout` per array; the integer offsets the compiled kernels use are
module-level constants derived from it here (numba freezes them at compile time: a name costs
nothing). The constants are offsets into the array of their layout, so a kernel reads
``z[Z_S]`` and ``cfg[C_THETA]``, never a bare integer position.

- :data:`AHGO_STATE`: the AHGO state ``z = [X̂ (6), Λ1 (3), Λ2 (3), S, rhô]`` (§5.1);
- :data:`HGO_STATE`: the HGO state ``X̂`` (6) (§5.2);
- :data:`HG_CONFIG`: the high-gain configuration ``cfg`` of both observers;
- :data:`AHGO_WORK`, :data:`HGO_WORK`: an observer's work array, its state followed by its
  constants ``[state, cfg, p, dt, rho]`` (one array, few arguments to unbox per sample);
- :data:`AUG_STATE`: the augmented state ``z = [X; M]`` of the EKF and UKF (§5.3);
- :data:`AUG_PARAMS`: their kernel parameters ``pa``, the ten §1 parameters of
  :meth:`plant.params.RobotParams.as_array` then the admissible mass range.
"""

from __future__ import annotations

from plant.layout import Layout
from plant.params import RobotParams

#: Number of robot parameters in :meth:`RobotParams.as_array` (§1).
N_ROBOT = RobotParams().as_array().size
#: Length of the state ``X`` of §2.
N_X = 6

# --- high-gain observers (§5.1, §5.2) -------------------------------------------------------
AHGO_STATE = Layout(("x_hat", N_X), ("lam1", 3), ("lam2", 3), ("S", 1), ("rho", 1))
HGO_STATE = Layout(("x_hat", N_X))
HG_CONFIG = Layout(("theta", 1), ("mu", 1), ("K1", 1), ("K2", 1), ("psi_sat", 1),
                   ("vel_sat", 1), ("mass_min", 1), ("mass_max", 1))


def observer_work(state: Layout) -> Layout:
    """The work array of an observer with state ``state``: ``[state, cfg, p, dt, rho]``.

    ``rho`` is the fixed mass of the HGO (§5.2), unused by the AHGO.
    """
    return Layout(("state", state.length), ("cfg", HG_CONFIG.length), ("p", N_ROBOT),
                  ("dt", 1), ("rho", 1))


AHGO_WORK = observer_work(AHGO_STATE)
HGO_WORK = observer_work(HGO_STATE)

#: Lengths of the observer states.
AHGO_N = AHGO_STATE.length
HGO_N = HGO_STATE.length
#: Offsets in ``z`` of the AHGO (§5.1): ``X̂``, ``Λ1``, ``Λ2``, ``S``, ``rhô``.
Z_X = AHGO_STATE.offset("x_hat")
Z_L1 = AHGO_STATE.offset("lam1")
Z_L2 = AHGO_STATE.offset("lam2")
Z_S = AHGO_STATE.offset("S")
Z_RHO = AHGO_STATE.offset("rho")
#: Offsets in ``cfg``.
C_THETA = HG_CONFIG.offset("theta")
C_MU = HG_CONFIG.offset("mu")
C_K1 = HG_CONFIG.offset("K1")
C_K2 = HG_CONFIG.offset("K2")
C_PSI_SAT = HG_CONFIG.offset("psi_sat")
C_VEL_SAT = HG_CONFIG.offset("vel_sat")
C_MASS_MIN = HG_CONFIG.offset("mass_min")
C_MASS_MAX = HG_CONFIG.offset("mass_max")
#: Offsets in the AHGO's work array (``AW_``) and in the HGO's (``HW_``); ``*_END`` is the
#: end of a block.
AW_CFG = AHGO_WORK.offset("cfg")
AW_CFG_END = AW_CFG + HG_CONFIG.length
AW_P = AHGO_WORK.offset("p")
AW_P_END = AW_P + N_ROBOT
AW_DT = AHGO_WORK.offset("dt")
HW_CFG = HGO_WORK.offset("cfg")
HW_CFG_END = HW_CFG + HG_CONFIG.length
HW_P = HGO_WORK.offset("p")
HW_P_END = HW_P + N_ROBOT
HW_DT = HGO_WORK.offset("dt")
HW_RHO = HGO_WORK.offset("rho")

# --- Kalman filters on the augmented state (§5.3) -------------------------------------------
AUG_STATE = Layout(("X", N_X), ("M", 1))
AUG_PARAMS = Layout(("robot", N_ROBOT), ("mass_min", 1), ("mass_max", 1))

#: Dimension of ``z = [X; M]`` and the index of the mass in it.
DIM_Z = AUG_STATE.length
MASS = AUG_STATE.offset("M")
#: Offsets of the admissible mass range in ``pa``.
PA_MASS_MIN = AUG_PARAMS.offset("mass_min")
PA_MASS_MAX = AUG_PARAMS.offset("mass_max")

# The kernels pass ``pa`` itself to the plant's kernels, which read the robot parameters from
# index 0 on, and take ``X`` as the first six entries of a state.
if AUG_PARAMS.offset("robot") != 0 or AUG_STATE.offset("X") != 0 or Z_X != 0:
    raise RuntimeError("the robot parameters and X must start at index 0 of their arrays")
