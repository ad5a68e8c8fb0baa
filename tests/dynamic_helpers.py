"""Shared helpers of the dynamic-loop tests (importable as ``dynamic_helpers``).

``paper_cascade`` runs the paper's Section 4 scenario (configs/paper_3r.yaml: 3R arm, camera,
reference, indirect adaptive IBVS) with a given dynamic loop, on a short horizon and a milder
camera prior than the paper's 120° (φ̂ = 45°, |â⊥| 20 % low): with θ̇(0) = 0 the 120° prior
drives Ĵ* close to singular near t ≈ 0.35 s (math.md §6), and every loop that does not cancel
σ exactly (all but computed torque / the ideal velocity servo) lets det Ĵ* collapse there.
"""

from __future__ import annotations

import copy

import numpy as np

from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.model.robot import Robot

PAPER_A_D0 = [0.166, 0.302, 0.011, 0.0114, 10.36, 0.4136]
MILD_A_PERP0 = [8.56, 8.56, 8.56, 8.56]  # 0.8 · 15.127 · [cos 45°, cos 45°, sin 45°, sin 45°]


def paper_cascade(dynamic_type: str, params: dict, duration=6.0, dt=2e-3, mild=True, v0=None):
    """Run the paper scenario with the dynamic loop ``dynamic_type`` (params as in YAML)."""
    data, _ = load_yaml(None)
    data = copy.deepcopy(data)
    data["dynamic_loop"] = {"type": dynamic_type, "params": params}
    if mild:
        data["kinematic_loop"]["params"]["a_perp0"] = MILD_A_PERP0
    if v0 is not None:
        data["robot"]["v0"] = list(v0)
    data["simulation"].update(duration=float(duration), integrator="rk4", dt=dt, metrics_window=1.0)
    return experiment_from_dict(data, f"<paper + {dynamic_type}>").run()


def assert_cascade_converged(result, exy=2.0, ea=0.5, sigma=0.05, late=1.0):
    """Reached the end; RMS ‖e_xy‖ [px], |e_a| [px] and max ‖σ‖ [rad/s] over the last ``late`` s."""
    s = result.summary
    assert s["stop_reason"] is None
    assert s["window"] == late
    assert s["rms_exy_window"] <= exy, s["rms_exy_window"]
    assert s["rms_ea_window"] <= ea, s["rms_ea_window"]
    window = result.t >= result.t[-1] - late
    assert np.linalg.norm(result["sigma"][window], axis=1).max() <= sigma
    # the error decays: the late RMS is a small fraction of the transient peak
    assert s["rms_exy_window"] <= 0.2 * s["peak_exy"]


def random_states(robot: Robot, count: int, seed: int = 0):
    """``count`` random (q, v, u, u̇) tuples."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(-1.5, 1.5, robot.n)
        v, u, u_dot = rng.standard_normal((3, robot.n))
        yield q, v, u, u_dot


def mass_matrix_rate(robot: Robot, q, v, h=1e-6):
    """``Ṁ(q) = Σ_k ∂M/∂q_k v_k`` by central differences along v."""
    return (robot.mass_matrix(q + h * v) - robot.mass_matrix(q - h * v)) / (2 * h)


def storage_rate(robot: Robot, q, v, tau, u_dot):
    """``d/dt ½ σᵀ M σ`` along the true plant: ``σᵀ M σ̇ + ½ σᵀ Ṁ σ`` with σ̇ = θ̈ − u̇.

    Needs σ, which the caller gets from the controller's diagnostics; returns a function of σ.
    """
    qdd = robot.forward_dynamics(q, v, tau)
    M, M_dot = robot.mass_matrix(q), mass_matrix_rate(robot, q, v)
    return lambda sigma: sigma @ M @ (qdd - u_dot) + 0.5 * sigma @ M_dot @ sigma
