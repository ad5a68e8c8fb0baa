"""Shared helpers for the kinematic-loop tests: the paper scenario with an ideal velocity servo,
and ``u̇`` by a directional central difference along known rates (math.md §4).

Importable as ``kinematic_scenarios`` (pytest puts ``tests/`` on ``sys.path``).
"""

from __future__ import annotations

import copy

import numpy as np

from vservo.controllers import ControllerContext, FeatureInput
from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.model.camera import Camera, rotation_from_sequence
from vservo.model.reference import SumOfSines

BETA = 0.1
FOCAL = 581.816
PAPER_Q0 = np.array([0.0, -np.pi / 4, np.pi / 2])


def paper_camera(phi_deg: float = 0.0) -> Camera:
    """The paper's camera: 1 m above the shoulder looking down, ``R = R_x(π) R_z(φ)``."""
    return Camera(
        focal=np.array([FOCAL, FOCAL]),
        principal_point=np.zeros(2),
        rotation=rotation_from_sequence([("x", 180.0), ("z", phi_deg)]),
        position=np.array([0.0, 0.0, 1.0]),
    )


def paper_reference() -> SumOfSines:
    return SumOfSines(
        offset=[210.0, -60.0, 95.0],
        amplitude=[[30.0, 30.0, 3.0], [30.0, 30.0, 0.0]],
        omega=[[np.pi / 5, np.pi / 5, 0.1], [1.5 * np.pi / 5, 1.5 * np.pi / 5, 0.0]],
        phase=[[0.0, 1.6, 0.0], [0.0, 1.6, 0.0]],
    )


def measure(robot, camera, q, v):
    kin = robot.target_kinematics(q, v, robot.new_data(), jacobian=True)
    p_v, a_dot = camera.measure(kin.p, kin.p_dot, BETA)
    return kin, p_v, a_dot


def inputs(robot, camera, reference, t, q, v) -> FeatureInput:
    _, p_v, a_dot = measure(robot, camera, q, v)
    return FeatureInput.sphere(q, v, p_v[:2], p_v[2], a_dot, *reference(t))


def configured(cls, robot, initial_features=None, **params):
    ctrl = cls(**params)
    ctrl.configure(ControllerContext(robot, initial_features=initial_features))
    return ctrl


def u_dot_by_directional_difference(ctrl, reference, t, x, inp, p_xy_dot=(0.0, 0.0), h=1e-6):
    """``[U(t + h, s + h ṡ) − U(t − h, s − h ṡ)] / 2h`` along the known rates.

    ``s`` = (t, q, x, p_xy, a): q moves along ``inp.v``, x along the controller's ``ẋ``, the
    area along the measured ``ȧ``, the centroid along ``p_xy_dot`` (zero for controllers whose
    ``u`` does not depend on the measured centroid), the reference along t.
    """
    _, x_dot, _ = ctrl.compute(t, x, inp)
    p_xy_dot = np.asarray(p_xy_dot, float)
    us = []
    for sign in (1.0, -1.0):
        ts = t + sign * h
        inp_s = FeatureInput.sphere(
            inp.q + sign * h * inp.v,
            inp.v,
            inp.p_xy + sign * h * p_xy_dot,
            inp.a + sign * h * inp.a_dot,
            inp.a_dot,
            *reference(ts),
        )
        us.append(ctrl.compute(ts, x + sign * h * x_dot, inp_s)[0].u)
    return (us[0] - us[1]) / (2 * h)


def paper_config(kinematic_type: str, params: dict, duration: float = 15.0) -> dict:
    """The paper scenario (configs/paper_3r.yaml) with another kinematic loop and an ideal
    velocity servo as the dynamic loop (θ̇ → u with σ̇ = −σ/τ_min): the kinematic loop alone."""
    data, _ = load_yaml(None)
    data = copy.deepcopy(data)
    data["kinematic_loop"] = {"type": kinematic_type, "params": params}
    data["dynamic_loop"] = {"type": "velocity_servo", "params": {"tau_min": 0.01}}
    data["simulation"].update(duration=duration, metrics_window=5.0)
    return data


def run_config(data: dict):
    return experiment_from_dict(data, "<test>").run()
