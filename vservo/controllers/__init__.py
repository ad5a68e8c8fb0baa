"""Controllers: the kinematic-loop and dynamic-loop plugin interfaces and built-ins."""

from vservo.controllers.base import (
    Controller,
    ControllerContext,
    DynamicController,
    DynamicInput,
    KinematicController,
    KinematicInput,
    ParameterError,
    SingularJacobianError,
    StateBlock,
    StopSimulation,
    VelocityReference,
)
from vservo.controllers.indirect_ibvs import IndirectAdaptiveIBVS
from vservo.controllers.slotine_li import SlotineLiAdaptive

__all__ = [
    "Controller",
    "ControllerContext",
    "DynamicController",
    "DynamicInput",
    "IndirectAdaptiveIBVS",
    "KinematicController",
    "KinematicInput",
    "ParameterError",
    "SingularJacobianError",
    "SlotineLiAdaptive",
    "StateBlock",
    "StopSimulation",
    "VelocityReference",
]
