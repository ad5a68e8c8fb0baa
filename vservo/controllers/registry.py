"""Controller registry: names → classes of the kinematic and dynamic loops.

The controllers' family of the one plug-in mechanism (:mod:`vservo.plugins`): a ``type:`` in
YAML resolves to a registered name (the built-ins below), an entry point of the group
``vservo.controllers`` (loaded lazily; a broken plugin gives a clear error and never breaks
``import vservo``), or ``package.module:Class``. ``params:`` are bound against the class
constructor; an unknown name gets a did-you-mean error listing the valid ones.
"""

from __future__ import annotations

import difflib
import inspect
from typing import Any

from vservo.controllers import (
    ComputedTorque,
    IndirectAdaptiveIBVS,
    PDGravity,
    SlidingMode,
    SlotineLiAdaptive,
    VelocityServo,
    VSRelayAdaptive,
)
from vservo.controllers.adaptive_point_ibvs import AdaptivePointIBVS
from vservo.controllers.base import (
    Controller,
    DynamicController,
    KinematicController,
    ParameterError,
)
from vservo.controllers.calibrated_ibvs import CalibratedIBVS
from vservo.controllers.direct_mrac_ibvs import DirectMRACIBVS
from vservo.controllers.feature_ibvs import FeatureIBVS
from vservo.controllers.point_ibvs import PointIBVS
from vservo.controllers.variable_structure_ibvs import VariableStructureIBVS
from vservo.plugins import PluginError, Registry

__all__ = [
    "CONTROLLERS",
    "RegistryError",
    "available",
    "make_controller",
    "register",
    "resolve",
]

ENTRY_POINT_GROUP = "vservo.controllers"


class RegistryError(PluginError):
    """A controller name or its parameters cannot be resolved."""


CONTROLLERS: dict[str, Registry[Controller]] = {
    "kinematic": Registry(
        "kinematic controller", KinematicController, ENTRY_POINT_GROUP, RegistryError
    ),
    "dynamic": Registry("dynamic controller", DynamicController, ENTRY_POINT_GROUP, RegistryError),
}
"""The two loops' registries (one entry-point group: each keeps its own base class)."""


def register(name: str, cls: type[Controller]) -> type[Controller]:
    """Register ``cls`` under ``name`` for its loop (``cls.loop``). Returns ``cls``."""
    if cls.loop not in CONTROLLERS:
        raise RegistryError(
            f"{cls.__name__} must subclass KinematicController or DynamicController"
        )
    return CONTROLLERS[cls.loop].register(name, cls)


def available(loop: str) -> dict[str, type[Controller]]:
    """Registered controllers of one loop, by name."""
    return CONTROLLERS[loop].available()


def resolve(loop: str, name: str) -> type[Controller]:
    """The controller class for ``name`` in ``loop`` (``"kinematic"`` or ``"dynamic"``)."""
    return CONTROLLERS[loop].resolve(name)


def make_controller(loop: str, name: str, params: dict[str, Any] | None = None) -> Controller:
    """Instantiate the controller ``name`` with ``params`` bound to its constructor."""
    cls = resolve(loop, name)
    params = dict(params or {})
    valid = cls.param_names()
    for key in params:
        if key not in valid:
            close = difflib.get_close_matches(key, valid, n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ParameterError(
                key, f"unknown parameter of {cls.__name__}.{hint} Valid: {', '.join(valid)}"
            )
    missing = [
        n
        for n, p in cls.init_parameters().items()
        if p.default is inspect.Parameter.empty and n not in params
    ]
    if missing:
        raise ParameterError(missing[0], f"required by {cls.__name__} (no default)")
    return cls(**params)


register("indirect_adaptive_ibvs", IndirectAdaptiveIBVS)
register("slotine_li", SlotineLiAdaptive)
register("sliding_mode", SlidingMode)
register("vs_relay", VSRelayAdaptive)
register("computed_torque", ComputedTorque)
register("pd_gravity", PDGravity)
register("velocity_servo", VelocityServo)
register("calibrated_ibvs", CalibratedIBVS)
register("direct_mrac_ibvs", DirectMRACIBVS)
register("variable_structure_ibvs", VariableStructureIBVS)
register("point_ibvs", PointIBVS)
register("feature_ibvs", FeatureIBVS)
register("adaptive_point_ibvs", AdaptivePointIBVS)
