"""What a swept parameter does to a run: sweep effects, a plug-in family.

A :class:`SweepEffect` turns a value into a change of an
:class:`~vservo.experiments.spec.ExperimentSpec` (:meth:`SweepEffect.apply`) and, where the
change is to a built object rather than to the config, of the built
:class:`~vservo.experiments.experiment.Experiment` (:meth:`SweepEffect.after_build`).
:data:`EFFECTS` resolves a name like every family (:class:`vservo.plugins.Registry`): a
built-in (documented in :mod:`vservo.experiments.sweep`), an entry point of the group
``vservo.sweep_effects``, or ``package.module:Class``. The generic targets ``set:``, ``scale:``
and ``add:`` are :meth:`ExperimentSpec.set`, :meth:`~ExperimentSpec.scale` and
:meth:`~ExperimentSpec.add`.
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from vservo.experiments.section import ConfigError, Section
from vservo.experiments.spec import ExperimentSpec
from vservo.plugins import Registry

if TYPE_CHECKING:
    from vservo.experiments.experiment import Experiment

__all__ = ["EFFECTS", "SweepEffect", "scale_masses"]


class SweepEffect:
    """What a swept value does (subclass it; register with ``EFFECTS.register(name)`` or an
    entry point of ``vservo.sweep_effects``).

    ``unit`` labels the value in plots and tables; ``options`` names the extra keys a sweep
    parameter may give (they reach :meth:`apply` as ``options``).
    """

    unit: ClassVar[str | None] = None
    options: ClassVar[tuple[str, ...]] = ()

    def apply(self, spec: ExperimentSpec, value: Any, options: dict[str, Any]) -> ExperimentSpec:
        """The spec of a run at ``value`` (default: unchanged)."""
        return spec

    def after_build(self, exp: Experiment, value: Any, options: dict[str, Any]) -> None:
        """Change the built experiment of a run at ``value``, in place (default: nothing)."""

    def check_options(self, sec: Section) -> None:
        """Check a sweep parameter's ``options`` when the sweep is loaded, before any run.

        ``sec`` holds the options (the keys of :attr:`options` the parameter gives) at the
        parameter's path; raise with ``sec.error(key, message)``. Default: nothing to check.
        """


EFFECTS: Registry[SweepEffect] = Registry(
    "sweep effect", SweepEffect, "vservo.sweep_effects", error=ConfigError
)
"""The sweep-effect family: built-ins ``paper_camera_angle``, ``prior_rotation``,
``prior_focal_error``, ``prior_beta_error``, ``mass_scale``."""


def _kin_params(spec: ExperimentSpec) -> dict[str, Any]:
    return dict(spec.kinematic_loop.params or {})


@EFFECTS.register("paper_camera_angle")
class PaperCameraAngle(SweepEffect):
    """The misalignment ``m = φ̂ − φ`` [deg] of the prior's camera angle from the true one.

    Sets the true camera angle φ and turns θ1(0) with it, so the image at t = 0 is unchanged
    (:mod:`vservo.experiments.sweep`)."""

    unit = "deg"
    options = ("prior_angle",)

    def check_options(self, sec: Section) -> None:
        if "prior_angle" in sec.data:
            sec.number("prior_angle")

    def apply(self, spec: ExperimentSpec, value: Any, options: dict[str, Any]) -> ExperimentSpec:
        from vservo.experiments.config import parse_camera

        cam = parse_camera(Section(spec.camera.to_dict(), "camera", spec.source))
        Rz = np.diag([1.0, -1.0, -1.0]) @ cam.rotation
        phi_base = math.degrees(math.atan2(Rz[1, 0], Rz[0, 0]))
        if "prior_angle" in options:
            phi_hat = float(options["prior_angle"])
        else:
            a = _kin_params(spec).get("a_perp0")
            if not (isinstance(a, list) and len(a) == 4):
                raise ConfigError(
                    "paper_camera_angle: needs kinematic_loop.params.a_perp0 with the paper's 4 "
                    "parameters, or the option prior_angle [deg]"
                )
            phi_hat = math.degrees(math.atan2(a[2], a[0]))
        phi = phi_hat - float(value)
        q0 = list(spec.robot.q0 or [0.0, 0.0, 0.0])
        q0[0] = float(q0[0]) - math.radians(phi - phi_base)
        return spec.set({"camera.rotation": [["x", 180.0], ["z", phi]], "robot.q0": q0})


@EFFECTS.register("prior_rotation")
class PriorRotation(SweepEffect):
    """The prior of the true camera rotated by the value [deg] about ``axis``.

    The run's ``kinematic_loop.prior`` becomes ``{rotate: {axis, angle: value, frame}}``
    (:mod:`vservo.experiments.priors`, the same sign convention: ``R̂ = Qᵀ R`` about the
    camera's own axes, ``R̂ = R Qᵀ`` with ``frame: world``), replacing the loop's raw
    ``a_perp0``/``a_z0`` (and their ``basis``) and any other prior. ``axis`` is ``x``, ``y``,
    ``z`` (default, the optical axis) or a vector ``[x, y, z]``; ``frame`` is ``camera``
    (default) or ``world``."""

    unit = "deg"
    options = ("axis", "frame")
    FRAMES: ClassVar[tuple[str, ...]] = ("camera", "world")
    AXES: ClassVar[dict[str, list[float]]] = {
        "x": [1.0, 0.0, 0.0],
        "y": [0.0, 1.0, 0.0],
        "z": [0.0, 0.0, 1.0],
    }

    def check_options(self, sec: Section) -> None:
        axis = sec.get("axis", "z")
        if isinstance(axis, str):
            if axis not in self.AXES:
                raise sec.error("axis", f"expected x, y, z or a vector [x, y, z], got {axis!r}")
        elif not np.linalg.norm(sec.vector("axis", 3)) > 0.0:
            raise sec.error("axis", "must not be zero")
        sec.choice("frame", self.FRAMES, default="camera")

    def apply(self, spec: ExperimentSpec, value: Any, options: dict[str, Any]) -> ExperimentSpec:
        from vservo.controllers.registry import resolve
        from vservo.experiments.priors import LOOP_VECTORS

        self.check_options(Section(options, "prior_rotation", spec.source))  # spec.apply too
        if spec.kinematic_loop.type is not None:
            cls = resolve("kinematic", spec.kinematic_loop.type)
            param_key, vectors = LOOP_VECTORS["kinematic"]
            if not {param_key, *vectors} <= set(cls.param_names()):
                raise ConfigError(
                    f"prior_rotation: the kinematic loop {cls.__name__} has no {param_key} with "
                    f"{', '.join(vectors)} to rotate (apply the parameter to the other variants "
                    "with variants: [...])"
                )
        axis = options.get("axis", "z")
        if isinstance(axis, str):
            axis = self.AXES[axis]
        params = {k: v for k, v in _kin_params(spec).items() if k not in ("a_perp0", "a_z0")}
        rotate = {
            "axis": [float(c) for c in axis],
            "angle": float(value),
            "frame": options.get("frame", "camera"),
        }
        return spec.set(
            {
                "kinematic_loop.params": params or None,
                "kinematic_loop.prior": {"rotate": rotate},
                "kinematic_loop.basis": None,  # the basis of the raw vectors replaced
            }
        )


class _PriorScale(SweepEffect):
    """Scales raw prior vectors by ``1 + value``."""

    unit = "relative"
    keys: ClassVar[tuple[str, ...]] = ()

    def apply(self, spec: ExperimentSpec, value: Any, options: dict[str, Any]) -> ExperimentSpec:
        if spec.kinematic_loop.prior is not None:
            raise ConfigError(
                "prior error effects scale raw kinematic_loop.params vectors; this config states "
                "its prior by meaning: vary kinematic_loop.prior.focal_scale (or beta_scale) "
                "with set: instead"
            )
        params = _kin_params(spec)
        for key in self.keys:
            if key not in params:
                raise ConfigError(f"prior error: kinematic_loop.params has no {key}")
        return spec.set(
            {
                f"kinematic_loop.params.{key}": (
                    np.asarray(params[key], float) * (1.0 + float(value))
                ).tolist()
                for key in self.keys
            }
        )


@EFFECTS.register("prior_focal_error")
class PriorFocalError(_PriorScale):
    """``a_perp0 ← (1 + value) a_perp0``: a wrong fα in the prior."""

    keys = ("a_perp0",)


@EFFECTS.register("prior_beta_error")
class PriorBetaError(_PriorScale):
    """``a_perp0, a_z0 ← (1 + value) (a_perp0, a_z0)``: a wrong β in the prior."""

    keys = ("a_perp0", "a_z0")


@EFFECTS.register("mass_scale")
class MassScale(SweepEffect):
    """The plant's link masses and rotational inertias times the value.

    The controllers' nominal model is unchanged."""

    unit = "×"

    def after_build(self, exp: Experiment, value: Any, options: dict[str, Any]) -> None:
        exp.plant = scale_masses(exp.plant, float(value))


def scale_masses(robot: Any, factor: float) -> Any:
    """A copy of ``robot`` whose link masses and rotational inertias are times ``factor``."""
    import pinocchio as pin

    if not (np.isfinite(factor) and factor > 0):
        raise ConfigError(f"mass_scale: must be > 0, got {factor}")
    scaled = copy.copy(robot)
    scaled.model = robot.model.copy()
    for i in range(1, scaled.model.njoints):
        inertia = scaled.model.inertias[i]
        scaled.model.inertias[i] = pin.Inertia(
            inertia.mass * factor, inertia.lever.copy(), inertia.inertia * factor
        )
    scaled._scratch = scaled.model.createData()
    return scaled
