"""Controller registry: names → classes, plugins and ``module:Class`` references.

Resolution of a ``type:`` in YAML, in order:

1. a name registered with :func:`register` (the built-ins register themselves);
2. an entry point of the group ``vservo.controllers`` (third-party packages), loaded lazily
   on first use — a broken plugin gives a clear error and never breaks ``import vservo``;
3. ``package.module:Class`` — the only code a config file can name.

``params:`` are bound against the class constructor; an unknown name gets a did-you-mean
error listing the valid ones.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
from importlib import metadata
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
from vservo.controllers.point_ibvs import PointIBVS
from vservo.controllers.variable_structure_ibvs import VariableStructureIBVS

__all__ = ["RegistryError", "available", "make_controller", "register", "resolve"]

ENTRY_POINT_GROUP = "vservo.controllers"
_BASES = {"kinematic": KinematicController, "dynamic": DynamicController}
_REGISTRY: dict[str, dict[str, type[Controller]]] = {"kinematic": {}, "dynamic": {}}


class RegistryError(ValueError):
    """A controller name or its parameters cannot be resolved."""


def register(name: str, cls: type[Controller]) -> type[Controller]:
    """Register ``cls`` under ``name`` for its loop (``cls.loop``). Returns ``cls``."""
    if cls.loop not in _REGISTRY:
        raise RegistryError(
            f"{cls.__name__} must subclass KinematicController or DynamicController"
        )
    _REGISTRY[cls.loop][name] = cls
    return cls


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def available(loop: str) -> dict[str, type[Controller]]:
    """Registered controllers of one loop, by name."""
    return dict(_REGISTRY[loop])


def resolve(loop: str, name: str) -> type[Controller]:
    """The controller class for ``name`` in ``loop`` (``"kinematic"`` or ``"dynamic"``)."""
    base = _BASES[loop]
    if name in _REGISTRY[loop]:
        cls = _REGISTRY[loop][name]
    elif name in (eps := _entry_points()):
        try:
            cls = eps[name].load()
        except Exception as exc:  # a broken plugin must not take the framework down
            raise RegistryError(
                f"plugin controller {name!r} ({eps[name].value}) failed to load: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
    elif ":" in name:
        module_name, _, attr = name.partition(":")
        try:
            cls = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise RegistryError(f"cannot import {name!r}: {exc}") from exc
    else:
        choices = sorted(_REGISTRY[loop]) + sorted(_entry_points())
        close = difflib.get_close_matches(name, choices, n=3)
        hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise RegistryError(
            f"unknown {loop} controller {name!r}.{hint} Valid: {', '.join(choices)}, "
            "or 'package.module:Class'."
        )
    if not (inspect.isclass(cls) and issubclass(cls, base)):
        raise RegistryError(f"{name!r} is not a {base.__name__} subclass")
    return cls


def make_controller(loop: str, name: str, params: dict[str, Any] | None = None) -> Controller:
    """Instantiate the controller ``name`` with ``params`` bound to its constructor."""
    cls = resolve(loop, name)
    params = dict(params or {})
    sig = inspect.signature(cls.__init__)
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
        for n, p in sig.parameters.items()
        if n in valid and p.default is inspect.Parameter.empty and n not in params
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
register("adaptive_point_ibvs", AdaptivePointIBVS)
