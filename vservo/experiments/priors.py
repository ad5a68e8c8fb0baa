"""Priors by meaning: what a config says it believes, turned into the run's own vectors.

The initial estimates of an adaptive loop (``a_perp0``/``a_z0`` of the kinematic loop,
``a_d0`` of the dynamic loop) are coordinates in a parameterization; for the base-parameter
and camera × geometry families that basis is computed from the robot. A list of numbers copied
from one run is therefore only meaningful for that parameterization. A ``prior:`` entry in the
loop's section states the belief instead, and this module computes the vectors for the run's
own parameterization, robot and basis:

Kinematic loop (any loop with a ``parameterization`` and ``a_perp0``/``a_z0``)::

    kinematic_loop:
      prior:                       # relative to the experiment's (true) camera ...
        rotate: {axis: [0.3, 1, 0.2], angle: 45, frame: world}   # degrees, about the optical
        focal_scale: 1.2                                          #   centre; frame: camera|world
        beta: radius               # β̂ from the known sphere radius and the prior focal
      # ... or absolute: prior: {camera: {focal, principal_point, position, rotation}, beta: 0.1}

``rotate`` is also ``[[axis, degrees], ...]`` (x/y/z of ``frame``, composed left to right).
With ``R`` the true base → camera rotation and ``Q`` the rotation, the prior camera has
``R̂ = Qᵀ R`` (``frame: camera``, the default: ``Q`` about the camera's own axes, z = optical
axis) or ``R̂ = R Qᵀ`` (``frame: world``; for a camera on a robot frame, that frame).
``beta`` is ``radius`` (β̂ = 1/(r √(π f̂α_x f̂α_y)) with the target's true radius), a
number, or absent with ``beta_scale`` (default 1: β̂ = β).
Then ``(a_perp0, a_z0) = regressor.true_parameters(prior camera, β̂, nominal robot)``.

Dynamic loop (any loop with a ``regressor`` and ``a_d0``)::

    dynamic_loop:
      prior: {from: nominal, scale: 1.25}   # 1.25 × the nominal model's parameters
      # from: zero | nominal | {source: other.urdf, ...robot keys}  (another model's parameters)

Raw vectors stay allowed. A loop section may name their basis, ``basis: {a_d0: [names]}``,
and a run whose parameterization has other names is refused with one line.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pinocchio as pin

from vservo.controllers.base import Controller
from vservo.experiments.config import ConfigError, Section, load_robot, parse_camera
from vservo.model.camera import Camera, CameraError, SphereTarget, rotation_from_sequence
from vservo.model.dynamic_regressors import DynamicRegressor, make_dynamic_regressor
from vservo.model.kinematic_regressors import KinematicRegressor, make_kinematic_regressor
from vservo.model.robot import Robot

__all__ = ["LOOP_VECTORS", "prior_camera", "resolve_loop_vectors"]

LOOP_VECTORS = {
    "kinematic": ("parameterization", {"a_perp0": "perp_names", "a_z0": "z_names"}),
    "dynamic": ("regressor", {"a_d0": "parameter_names"}),
}
"""Per loop: the parameter naming the parameterization, and each estimate vector's names."""


def _default(cls: type[Controller], name: str) -> Any:
    import inspect

    parameter = cls.init_parameters()[name]  # forwarded through **kwargs, too
    return None if parameter.default is inspect.Parameter.empty else parameter.default


def _rotation(sec: Section, value: Any) -> tuple[np.ndarray, str]:
    """``rotate:`` → (Q, frame): ``{axis: [x, y, z], angle: deg, frame: ...}`` or
    ``[[axis, deg], ...]`` with the prior section's ``frame`` (default ``camera``)."""
    frames = ("camera", "world")
    if isinstance(value, dict):
        rsec = Section.of(sec, value, "rotate", sec.file)
        rsec.check_keys(("axis", "angle"), ("frame",))
        if "frame" in sec.data:
            raise sec.error("frame", "give the frame inside rotate: {axis, angle, frame}")
        axis = rsec.vector("axis", 3)
        norm = float(np.linalg.norm(axis))
        if norm == 0.0:
            raise rsec.error("axis", "must not be zero")
        Q = pin.AngleAxis(math.radians(rsec.number("angle")), axis / norm).matrix()
        return Q, rsec.choice("frame", frames, default="camera")
    if isinstance(value, list) and all(
        isinstance(r, list) and len(r) == 2 and isinstance(r[0], str) for r in value
    ):
        try:
            Q = rotation_from_sequence([(a, float(d)) for a, d in value], degrees=True)
        except (TypeError, ValueError) as exc:
            raise sec.error("rotate", str(exc)) from None
        return Q, sec.choice("frame", frames, default="camera")
    raise sec.error(
        "rotate",
        f"expected {{axis: [x, y, z], angle: degrees}} or [[axis, degrees], ...], got {value!r}",
    )


def prior_camera(sec: Section, camera: Camera, target: SphereTarget) -> tuple[Camera, float]:
    """The believed camera and β̂ of a kinematic ``prior:`` section (module docs)."""
    relative = ("rotate", "frame", "focal_scale", "translate")
    sec.check_keys((), (*relative, "camera", "beta", "beta_scale"))
    if "camera" in sec.data:
        clash = [key for key in relative if key in sec.data]
        if clash:
            raise sec.error(clash[0], "give either camera (absolute) or rotate/focal_scale")
        believed = parse_camera(sec.section("camera"))
    else:
        R = camera.rotation
        if "rotate" in sec.data:
            Q, frame = _rotation(sec, sec.get("rotate"))
            R = Q.T @ R if frame == "camera" else R @ Q.T
        elif "frame" in sec.data:
            raise sec.error("frame", "only used with rotate")
        scale = sec.get("focal_scale", 1.0)
        if isinstance(scale, list):
            factors = sec.vector("focal_scale", 2)
        else:
            factors = np.full(2, sec.number("focal_scale", default=1.0, positive=True))
        if np.any(factors <= 0):
            raise sec.error("focal_scale", f"must be > 0, got {scale!r}")
        position = camera.position + sec.vector("translate", 3, default=np.zeros(3))
        try:
            believed = dataclasses.replace(
                camera, rotation=R, focal=camera.focal * factors, position=position
            )
        except CameraError as exc:
            raise sec.error("rotate", str(exc)) from None
    beta = sec.get("beta")
    if beta == "radius":
        if "beta_scale" in sec.data:
            raise sec.error("beta_scale", "give either beta or beta_scale")
        fx, fy = believed.focal
        beta_hat = 1.0 / (target.radius_for(camera) * math.sqrt(math.pi * fx * fy))
    elif beta is not None:
        if "beta_scale" in sec.data:
            raise sec.error("beta_scale", "give either beta or beta_scale")
        if isinstance(beta, str):
            raise sec.error("beta", f"expected a number or 'radius', got {beta!r}")
        beta_hat = sec.number("beta", positive=True)
    else:
        beta_hat = target.beta_for(camera) * sec.number("beta_scale", default=1.0, positive=True)
    return believed, beta_hat


def _dynamic_prior(sec: Section, regressor: DynamicRegressor, nominal: Robot) -> np.ndarray:
    sec.check_keys((), ("from", "scale"))
    source = sec.get("from", "nominal")
    scale = sec.number("scale", default=1.0)
    if source == "zero":
        return np.zeros(regressor.n_params)
    if source == "nominal":
        robot = nominal
    elif isinstance(source, dict):
        robot = load_robot(sec.section("from"))
    else:
        raise sec.error(
            "from", f"expected zero, nominal or a robot {{source: ...}}, got {source!r}"
        )
    try:
        return scale * regressor.true_parameters(robot)
    except ValueError as exc:
        raise sec.error("from", str(exc)) from None


def _check_basis(sec: Section, params: dict, names: dict[str, list[str]]) -> None:
    basis = sec.get("basis")
    bsec = Section.of(sec, basis, "basis", sec.file)
    bsec.check_keys((), tuple(names))
    for key, given in bsec.data.items():
        if not isinstance(given, list) or not all(isinstance(n, str) for n in given):
            raise bsec.error(key, "expected the list of parameter names of the vector")
        if key not in params:
            continue  # a missing vector is reported by the controller's own check
        if list(given) != list(names[key]):
            diff = next(
                (i for i, (a, b) in enumerate(zip(given, names[key], strict=False)) if a != b),
                min(len(given), len(names[key])),
            )
            have = names[key][diff] if diff < len(names[key]) else "(end)"
            raise bsec.error(
                key,
                f"the run's parameterization has another basis ({len(names[key])} names, "
                f"{len(given)} given; first difference at entry {diff}: {have!r}): use a prior "
                "by meaning (prior:) or recompute the vector",
            )


def resolve_loop_vectors(
    sec: Section,
    loop: str,
    cls: type[Controller],
    params: dict[str, Any],
    nominal: Robot,
    camera: Camera,
    target: SphereTarget,
) -> dict[str, Any]:
    """Apply a loop section's ``prior:`` and ``basis:`` to its ``params`` (a new dict).

    Raises
    ------
    ConfigError
        Naming the file and key: a prior for a loop without these parameters, a prior given
        together with raw vectors, a bad prior, or a basis mismatch.
    """
    if "prior" not in sec.data and "basis" not in sec.data:
        return params
    param_key, vectors = LOOP_VECTORS[loop]
    valid = cls.param_names()
    if param_key not in valid or not all(v in valid for v in vectors):
        key = "prior" if "prior" in sec.data else "basis"
        raise sec.error(
            key,
            f"{cls.__name__} has no {param_key} with {', '.join(vectors)}; give its "
            "initial values in params",
        )
    spec = params.get(param_key, _default(cls, param_key))
    factory = make_kinematic_regressor if loop == "kinematic" else make_dynamic_regressor
    if isinstance(spec, KinematicRegressor | DynamicRegressor):
        regressor = spec
    else:
        try:
            regressor = factory(spec, nominal)
        except ValueError as exc:
            raise ConfigError(f"{sec.where('params.' + param_key)}: {exc}") from None
    names = {key: list(getattr(regressor, attr)) for key, attr in vectors.items()}
    params = dict(params)
    if "prior" in sec.data:
        given = [key for key in vectors if key in params]
        if given:
            raise sec.error("prior", f"give either prior or params.{given[0]}, not both")
        psec = sec.section("prior")
        if loop == "kinematic":
            believed, beta_hat = prior_camera(psec, camera, target)
            try:
                a_perp, a_z = regressor.true_parameters(believed, beta_hat, nominal)
            except ValueError as exc:
                raise psec.error(
                    "camera" if "camera" in psec.data else "rotate", str(exc)
                ) from None
            params["a_perp0"], params["a_z0"] = a_perp.tolist(), a_z.tolist()
        else:
            params["a_d0"] = _dynamic_prior(psec, regressor, nominal).tolist()
    if "basis" in sec.data:
        _check_basis(sec, params, names)
    return params
