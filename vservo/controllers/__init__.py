"""Controllers: the kinematic-loop and dynamic-loop plugin interfaces and built-ins."""

from vservo.controllers.adaptive_point_ibvs import AdaptivePointIBVS
from vservo.controllers.base import (
    Controller,
    ControllerContext,
    DynamicController,
    DynamicInput,
    FeatureInput,
    KinematicController,
    ParameterError,
    SingularJacobianError,
    StateBlock,
    StateLayout,
    StopSimulation,
    VelocityReference,
    rate_along_known_rates,
)
from vservo.controllers.calibrated_ibvs import CalibratedIBVS
from vservo.controllers.computed_torque import ComputedTorque
from vservo.controllers.direct_mrac_ibvs import DirectMRACIBVS
from vservo.controllers.feature_ibvs import FeatureIBVS
from vservo.controllers.indirect_ibvs import IndirectAdaptiveIBVS
from vservo.controllers.pd_gravity import PDGravity
from vservo.controllers.point_ibvs import PointIBVS
from vservo.controllers.sliding_mode import SlidingMode
from vservo.controllers.slotine_li import SlotineLiAdaptive
from vservo.controllers.variable_structure_ibvs import VariableStructureIBVS
from vservo.controllers.velocity_servo import VelocityServo
from vservo.controllers.vs_relay import VSRelayAdaptive

__all__ = [
    "AdaptivePointIBVS",
    "CalibratedIBVS",
    "ComputedTorque",
    "Controller",
    "ControllerContext",
    "DirectMRACIBVS",
    "DynamicController",
    "DynamicInput",
    "FeatureIBVS",
    "FeatureInput",
    "IndirectAdaptiveIBVS",
    "KinematicController",
    "PDGravity",
    "ParameterError",
    "PointIBVS",
    "SingularJacobianError",
    "SlidingMode",
    "SlotineLiAdaptive",
    "StateBlock",
    "StateLayout",
    "StopSimulation",
    "VSRelayAdaptive",
    "VariableStructureIBVS",
    "VelocityReference",
    "VelocityServo",
    "rate_along_known_rates",
]
