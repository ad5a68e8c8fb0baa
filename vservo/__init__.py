"""vservo: adaptive visual servoing of robot arms on Pinocchio.

The public API, one concept per module:

* :class:`Robot` (:mod:`vservo.model.robot`) — Pinocchio model + target point.
* :class:`Camera`, :class:`SphereTarget` (:mod:`vservo.model.camera`) — features, J*, visibility.
* :class:`CameraMount`, :class:`TargetMount`, :class:`View` (:mod:`vservo.model.mounts`) — camera
  and target fixed in the world or on a robot frame (eye-to-hand, eye-in-hand).
* Feature models of camera-frame points, :class:`SphereFeatures`, :class:`ImagePoints`
  (:mod:`vservo.model.features`) — features, point Jacobian, interaction matrix.
* Kinematic parameterizations (:mod:`vservo.model.kinematic_regressors`) and dynamic regressors
  (:mod:`vservo.model.dynamic_regressors`).
* The controller plugin API and built-ins (:mod:`vservo.controllers`), resolved by name
  (:mod:`vservo.controllers.registry`).
* :class:`CascadeRunner` (:mod:`vservo.simulation.runner`), integrators
  (:mod:`vservo.simulation.integrators`),
  :class:`Result` (:mod:`vservo.simulation.results`).
* YAML experiments: the typed :class:`ExperimentSpec` every config change goes through
  (:mod:`vservo.experiments.spec`), its values checked and built into an :class:`Experiment`
  (:mod:`vservo.experiments.config`, :mod:`vservo.experiments.experiment`).
* Run metrics (:mod:`vservo.simulation.metrics`), comparisons (:mod:`vservo.experiments.compare`),
  sweeps
  (:mod:`vservo.experiments.sweep`) and the Dask client they share
  (:mod:`vservo.experiments.cluster`).
"""

from vservo.controllers import (
    AdaptivePointIBVS,
    CalibratedIBVS,
    ComputedTorque,
    Controller,
    ControllerContext,
    DirectMRACIBVS,
    DynamicController,
    DynamicInput,
    FeatureIBVS,
    FeatureInput,
    IndirectAdaptiveIBVS,
    KinematicController,
    ParameterError,
    PDGravity,
    PointIBVS,
    SingularJacobianError,
    SlidingMode,
    SlotineLiAdaptive,
    StateBlock,
    StateLayout,
    StopSimulation,
    VariableStructureIBVS,
    VelocityReference,
    VelocityServo,
    VSRelayAdaptive,
    rate_along_known_rates,
)
from vservo.controllers.registry import make_controller, register
from vservo.experiments.cluster import dask_client
from vservo.experiments.compare import Comparison, load_comparison, run_comparison
from vservo.experiments.config import ConfigError
from vservo.experiments.experiment import Experiment, experiment_from_dict, load_experiment
from vservo.experiments.robustness import perturbed, verdict
from vservo.experiments.spec import ExperimentSpec
from vservo.experiments.sweep import Sweep, SweepEffect, load_sweep, run_sweep
from vservo.model.basis import BasisError, LinearBasis, independent_columns
from vservo.model.camera import (
    Camera,
    CameraError,
    SphereTarget,
    look_at_rotation,
    rotation_from_sequence,
)
from vservo.model.dynamic_regressors import (
    BaseParameters,
    DynamicRegressor,
    FullInertial,
    Paper3RDynamics,
    make_dynamic_regressor,
)
from vservo.model.features import FeatureModel, ImagePoints, SphereFeatures, rigid_motion_map
from vservo.model.kinematic_regressors import (
    CameraGeometry,
    CameraOnly,
    KinematicRegressor,
    Paper3R,
    make_kinematic_regressor,
)
from vservo.model.moments import ImageMoments
from vservo.model.mounts import CameraMount, TargetMount, View, ViewKinematics
from vservo.model.reference import ConstantFeatures, SumOfSines
from vservo.model.robot import Robot, RobotError, TargetKinematics, available_robots
from vservo.model.scene import PointMeasurement, PointScene
from vservo.provenance import provenance
from vservo.reports.overview import overview
from vservo.simulation.digital import Command, DigitalController
from vservo.simulation.integrators import RK4, EmbeddedRK, Integrator, make_integrator
from vservo.simulation.metrics import run_metrics
from vservo.simulation.results import Result
from vservo.simulation.runner import CascadeRunner
from vservo.simulation.sampled import ControllerClock
from vservo.simulation.sensing import ActuationOptions, Actuator, SensingOptions
from vservo.simulation.sensors import PointSensor, SphereSensor

__all__ = [
    "RK4",
    "ActuationOptions",
    "Actuator",
    "AdaptivePointIBVS",
    "BaseParameters",
    "BasisError",
    "CalibratedIBVS",
    "Camera",
    "CameraError",
    "CameraGeometry",
    "CameraMount",
    "CameraOnly",
    "CascadeRunner",
    "Command",
    "Comparison",
    "ComputedTorque",
    "ConfigError",
    "ConstantFeatures",
    "Controller",
    "ControllerClock",
    "ControllerContext",
    "DigitalController",
    "DirectMRACIBVS",
    "DynamicController",
    "DynamicInput",
    "DynamicRegressor",
    "EmbeddedRK",
    "Experiment",
    "ExperimentSpec",
    "FeatureIBVS",
    "FeatureInput",
    "FeatureModel",
    "FullInertial",
    "ImageMoments",
    "ImagePoints",
    "IndirectAdaptiveIBVS",
    "Integrator",
    "KinematicController",
    "KinematicRegressor",
    "LinearBasis",
    "PDGravity",
    "Paper3R",
    "Paper3RDynamics",
    "ParameterError",
    "PointIBVS",
    "PointMeasurement",
    "PointScene",
    "PointSensor",
    "Result",
    "Robot",
    "RobotError",
    "SensingOptions",
    "SingularJacobianError",
    "SlidingMode",
    "SlotineLiAdaptive",
    "SphereFeatures",
    "SphereSensor",
    "SphereTarget",
    "StateBlock",
    "StateLayout",
    "StopSimulation",
    "SumOfSines",
    "Sweep",
    "SweepEffect",
    "TargetKinematics",
    "TargetMount",
    "VSRelayAdaptive",
    "VariableStructureIBVS",
    "VelocityReference",
    "VelocityServo",
    "View",
    "ViewKinematics",
    "available_robots",
    "dask_client",
    "experiment_from_dict",
    "independent_columns",
    "load_comparison",
    "load_experiment",
    "load_sweep",
    "look_at_rotation",
    "make_controller",
    "make_dynamic_regressor",
    "make_integrator",
    "make_kinematic_regressor",
    "overview",
    "perturbed",
    "provenance",
    "rate_along_known_rates",
    "register",
    "rigid_motion_map",
    "rotation_from_sequence",
    "run_comparison",
    "run_metrics",
    "run_sweep",
    "verdict",
]
__version__ = "0.1.0"
