"""What an experiment starts from, before it runs: ``vservo inspect CONFIG``.

For a new scene the questions come before the run: is the target in view, where does the
reference start, what do the priors mean next to the truth (with the names of the run's own
basis), how healthy is the estimated Ĵ*(0), how heavy is each joint. :func:`overview` answers
them from the configured runner at t = 0, without integrating anything.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from vservo.errors import StopSimulation
from vservo.experiments.experiment import Experiment
from vservo.model.camera import WORLD_FRAME

__all__ = ["overview"]

_NAME_ATTRIBUTES = {"a_perp": "perp_names", "a_z": "z_names", "a_d": "parameter_names"}


def _names(controller: Any, block: str, size: int) -> list[str]:
    if block == "p_xyo":
        return ["x_o [px]", "y_o [px]"]
    own = getattr(controller, f"{block}_names_", None)  # a loop that names its own state
    if own is not None and len(own) == size:
        return list(own)
    regressor = getattr(controller, "regressor_", None)
    names = getattr(regressor, _NAME_ATTRIBUTES.get(block, ""), None)
    if names is not None and len(names) == size:
        return list(names)
    return [str(i) for i in range(size)]


def _vector(values: np.ndarray, unit: str = "") -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in values) + "]" + (f" {unit}" if unit else "")


def _sphere_start(exp: Experiment) -> list[str]:
    p0 = exp.target_position(exp.q0)  # in view: experiment_from_dict checked it
    beta = exp.target.beta_for(exp.camera)
    s0 = exp.camera.features(p0, beta)
    p_d = exp.reference(0.0)[0]
    frame = exp.camera.frame
    where = (
        "in the base frame"
        if frame == WORLD_FRAME
        else f"relative to {frame!r}, which the camera rides (eye-in-hand)"
    )
    return [
        f"target at q0: {_vector(p0, 'm')} {where}",
        f"initial features: x = {s0[0]:.2f} px, y = {s0[1]:.2f} px, a = {s0[2]:.2f} px² "
        f"(in view; β = {beta:.6g} 1/(m·px), depth {1.0 / (beta * np.sqrt(s0[2])):.4f} m)",
        f"reference at t = 0: {_vector(p_d)} (minus the features: {_vector(p_d - s0)})",
    ]


def _point_start(exp: Experiment) -> list[str]:
    """The image-point scene at q0: mounts, points, depths, the image and its goal."""
    scene = exp.scene
    m = scene.measure(exp.q0, np.zeros(exp.plant.n), exp.plant.new_data())
    s_d = exp.reference(0.0)[0]
    error = np.sqrt(np.sum((m.s - s_d) ** 2) / (m.s.size // 2))
    lines = [
        f"camera on frame {scene.camera.frame!r}"
        + (" (fixed: eye-to-hand)" if scene.camera.fixed else " (eye-in-hand)")
        + f", target ({len(scene.features.points)} points) on frame {scene.target.frame!r}",
        f"point depths at q0: {_vector(m.P[:, 2], 'm')} (in view)",
        f"initial image: {_vector(m.s, 'px')}",
        f"goal image:    {_vector(s_d, 'px')} (RMS point error {error:.2f} px)",
    ]
    return lines


def overview(exp: Experiment) -> str:
    """A plain-text report of ``exp`` at t = 0 (module docs)."""
    runner = exp.runner()
    x0 = runner.initial_state()
    lines = [f"{exp.name} — {exp.source}"]
    nominal = "the plant" if exp.nominal is exp.plant else exp.nominal.name
    lines.append(
        f"robot: {exp.plant.name}, {exp.plant.n} joints (nominal model: {nominal}); "
        f"{exp.duration:g} s with {exp.integrator.describe()}"
    )
    if exp.scene is not None:
        lines += _point_start(exp)
    else:
        lines += _sphere_start(exp)
    try:
        signals = runner.signals(0.0, x0)
    except StopSimulation as exc:
        lines.append(f"the cascade cannot start: {exc.reason}")
        signals = {}
    if "jacobian_ratio" in signals:
        lines.append(
            f"estimated Ĵ*(0): Hadamard ratio {float(signals['jacobian_ratio']):.4g} (1 is "
            "orthogonal rows, 0 singular)"
        )
    data = exp.nominal.new_data()
    M = pin.crba(exp.nominal.model, data, exp.q0)
    lines.append(f"nominal mass-matrix diagonal at q0: {_vector(np.diag(M), 'kg·m²')}")
    truth = runner.true_parameters()
    for loop, controller in (("kinematic", runner.kinematic), ("dynamic", runner.dynamic)):
        spec = exp.config.get(f"{loop}_loop", {})
        lines.append(f"{loop} loop: {spec.get('type')} ({type(controller).__name__})")
        for block in controller.state_blocks():
            prior = block.initial
            true = np.asarray(truth[block.name]) if block.name in truth else None
            lines.append(f"  {block.name} ({block.size}):")
            names = _names(controller, block.name, block.size)
            width = max(len(n) for n in names)
            header = f"    {'name':<{width}}  {'initial':>12}"
            lines.append(header + (f"  {'true':>12}" if true is not None else ""))
            for i, name in enumerate(names):
                row = f"    {name:<{width}}  {prior[i]:>12.6g}"
                lines.append(row + (f"  {true[i]:>12.6g}" if true is not None else ""))
    return "\n".join(lines) + "\n"
