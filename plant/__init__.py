"""The robot: parameters, equations of motion, reference and the common plant interface."""

from plant.decoupling import inputs_to_wheel_torques, wheel_torques_to_inputs
from plant.model import (
    UprightLinearization,
    dynamics,
    dynamics_dmass,
    energy,
    input_power,
    linearize_upright,
)
from plant.params import RobotParams
from plant.reference import Reference
from plant.simulator import DEFAULT_X0, Disturbance, MassSchedule, Simulator

__all__ = [
    "DEFAULT_X0",
    "Disturbance",
    "MassSchedule",
    "Reference",
    "RobotParams",
    "Simulator",
    "UprightLinearization",
    "dynamics",
    "dynamics_dmass",
    "energy",
    "input_power",
    "inputs_to_wheel_torques",
    "linearize_upright",
    "wheel_torques_to_inputs",
]
