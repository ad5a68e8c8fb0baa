"""What a swept parameter does to a run: config paths and the built-in effects.

:func:`set_path` sets, scales or adds a value at a dotted config path; the built-in effects
(:data:`EFFECTS`, documented in :mod:`vservo.experiments.sweep`) rewrite a variant's config, except
``mass_scale``, which :func:`scale_masses` applies to the built plant.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from vservo.experiments.config import ConfigError

EFFECTS = (
    "paper_camera_angle",
    "prior_rotation",
    "prior_focal_error",
    "prior_beta_error",
    "mass_scale",
)
EFFECT_UNITS = {
    "paper_camera_angle": "deg",
    "prior_rotation": "deg",
    "prior_focal_error": "relative",
    "prior_beta_error": "relative",
    "mass_scale": "×",
}
"""The unit of each built-in effect's value (a ``unit:`` key names any other one)."""


def _split_path(path: str, where: str) -> list[str | int]:
    parts: list[str | int] = []
    for piece in str(path).split("."):
        name, *idx = piece.split("[")
        if name:
            parts.append(name)
        for i in idx:
            if not i.endswith("]") or not i[:-1].lstrip("-").isdigit():
                raise ConfigError(f"{where}: bad path {path!r} (use a.b[0].c)")
            parts.append(int(i[:-1]))
        if not name and not idx:
            raise ConfigError(f"{where}: bad path {path!r} (use a.b[0].c)")
    return parts


def _get_parent(cfg: dict, path: str) -> tuple[Any, str | int]:
    parts = _split_path(path, "path")
    node: Any = cfg
    for i, key in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            if isinstance(key, str) and isinstance(node, dict):
                node[key] = [] if isinstance(nxt, int) else {}
                node = node[key]
            else:
                raise ConfigError(f"{path}: no entry {key!r} in the config") from None
    return node, parts[-1]


def set_path(cfg: dict, path: str, value: Any, how: str = "set") -> None:
    """Set, scale or add ``value`` at a dotted ``path`` (``a.b[0]``) of a config, in place."""
    node, key = _get_parent(cfg, path)
    if how == "set":
        try:
            node[key] = value
        except (IndexError, TypeError):
            raise ConfigError(f"{path}: cannot set this entry") from None
        return
    try:
        old = node[key]
    except (KeyError, IndexError, TypeError):
        raise ConfigError(f"{path}: no value to {how} in the config") from None
    arr = np.asarray(old, float)
    new = arr * value if how == "scale" else arr + value
    node[key] = new.tolist() if arr.ndim else float(new)


def _kin_params(cfg: dict) -> dict:
    params = cfg.setdefault("kinematic_loop", {}).setdefault("params", {})
    if params is None:
        params = cfg["kinematic_loop"]["params"] = {}
    return params


def _rotation_deg(axis: str, deg: float) -> np.ndarray:
    from vservo.model.camera import rotation_from_sequence

    return rotation_from_sequence([(axis, float(deg))], degrees=True)


def _effect_paper_camera_angle(cfg: dict, value: float, options: dict, label: str) -> None:
    from vservo.experiments.config import Section, parse_camera

    cam = parse_camera(Section(cfg["camera"], "camera", label))
    Rz = np.diag([1.0, -1.0, -1.0]) @ cam.rotation
    phi_base = math.degrees(math.atan2(Rz[1, 0], Rz[0, 0]))
    if "prior_angle" in options:
        phi_hat = float(options["prior_angle"])
    else:
        a = _kin_params(cfg).get("a_perp0")
        if not (isinstance(a, list) and len(a) == 4):
            raise ConfigError(
                "paper_camera_angle: needs kinematic_loop.params.a_perp0 with the paper's 4 "
                "parameters, or the option prior_angle [deg]"
            )
        phi_hat = math.degrees(math.atan2(a[2], a[0]))
    phi = phi_hat - float(value)
    cfg["camera"]["rotation"] = [["x", 180.0], ["z", phi]]
    q0 = list(cfg["robot"].get("q0") or [0.0, 0.0, 0.0])
    q0[0] = float(q0[0]) - math.radians(phi - phi_base)
    cfg["robot"]["q0"] = q0


def _effect_prior_rotation(cfg: dict, value: float, options: dict, label: str) -> None:
    from vservo.experiments.experiment import experiment_from_dict

    axis = options.get("axis", "z")
    if axis not in ("x", "y", "z"):
        raise ConfigError(f"prior_rotation: axis must be x, y or z, got {axis!r}")
    exp = experiment_from_dict(copy.deepcopy(cfg), label)
    runner = exp.runner()
    reg = getattr(runner.kinematic, "regressor_", None)
    if reg is None:
        raise ConfigError(
            f"prior_rotation: the kinematic loop {type(runner.kinematic).__name__} has no "
            "kinematic regressor (a_perp0/a_z0 prior)"
        )
    cam = dataclasses.replace(exp.camera, rotation=_rotation_deg(axis, value) @ exp.camera.rotation)
    a_perp, a_z = reg.true_parameters(cam, runner.beta, exp.nominal)
    params = _kin_params(cfg)
    params["a_perp0"] = np.asarray(a_perp, float).tolist()
    params["a_z0"] = np.asarray(a_z, float).tolist()
    cfg["kinematic_loop"].pop("prior", None)  # replaced by the rotated true camera


def _effect_prior_scale(keys: tuple[str, ...]) -> Callable[..., None]:
    def effect(cfg: dict, value: float, options: dict, label: str) -> None:
        params = _kin_params(cfg)
        if "prior" in cfg.get("kinematic_loop", {}):
            raise ConfigError(
                "prior error effects scale raw kinematic_loop.params vectors; this config states "
                "its prior by meaning: vary kinematic_loop.prior.focal_scale (or beta_scale) "
                "with set: instead"
            )
        for key in keys:
            if key not in params:
                raise ConfigError(f"prior error: kinematic_loop.params has no {key}")
            params[key] = (np.asarray(params[key], float) * (1.0 + float(value))).tolist()

    return effect


_CONFIG_EFFECTS: dict[str, Callable[..., None]] = {
    "paper_camera_angle": _effect_paper_camera_angle,
    "prior_rotation": _effect_prior_rotation,
    "prior_focal_error": _effect_prior_scale(("a_perp0",)),
    "prior_beta_error": _effect_prior_scale(("a_perp0", "a_z0")),
}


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
