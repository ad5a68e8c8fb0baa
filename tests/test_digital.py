"""vservo.digital: the cascade as a digital controller, the code the realistic runner runs.

The decisive check: a plain loop written as a robot's control program would be — read the
encoders and the camera, ``step``, hold the torque, let the plant move one period — gives the
same trajectory as the simulator's sampled run, to rounding.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from vservo.config import load_yaml
from vservo.controllers.base import StopSimulation
from vservo.digital import DigitalController
from vservo.experiment import experiment_from_dict

CALIBRATED = {"a_perp0": [15.127216, 15.127216, 0.0, 0.0], "a_z0": [0.026, 0.026]}


def paper(rate: float = 1000.0, duration: float = 0.3, **sensing):
    data, _ = load_yaml("paper_3r.yaml")
    data = copy.deepcopy(data)
    data["simulation"] = {
        "duration": duration,
        "integrator": "rk4",
        "dt": 1.0 / rate,  # one plant RK4 step per control period
        "record_dt": 1.0 / rate,
        "controller_rate": rate,
    }
    if sensing:
        data["sensing"] = sensing
    return experiment_from_dict(data, "<digital>")


@pytest.mark.parametrize("integration", ["euler", "rk4"])
def test_a_plain_control_loop_reproduces_the_simulator(integration):
    exp = paper()
    exp.controller_integration = integration
    simulated = exp.run()

    ctrl = DigitalController.from_experiment(exp)
    plant, camera, n = exp.plant, exp.camera, exp.plant.n
    data = plant.new_data()
    beta = exp.target.beta_for(camera)
    h = ctrl.period
    x = np.concatenate([exp.q0, exp.v0])
    qs = []
    for k in range(round(exp.duration / h) + 1):
        t = k * h
        q, v = x[:n].copy(), x[n:].copy()
        qs.append(q)
        kin = plant.target_kinematics(q, v, data)
        features, a_dot = camera.measure(kin.p, kin.p_dot, beta)  # an ideal camera
        tau = ctrl.step(t, q, v, features, a_dot).tau

        def f(s, x, tau=tau):
            return np.concatenate([x[n:], plant.forward_dynamics(x[:n], x[n:], tau, data)])

        k1 = f(t, x)
        k2 = f(t + 0.5 * h, x + 0.5 * h * k1)
        k3 = f(t + 0.5 * h, x + 0.5 * h * k2)
        k4 = f(t + h, x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    np.testing.assert_allclose(np.array(qs), simulated["q"], rtol=0, atol=1e-12)
    assert ctrl.ticks == len(simulated.t)


def test_the_first_tick_is_the_loops_at_t0_and_the_state_moves_by_euler():
    exp = paper()
    ctrl = DigitalController.from_experiment(exp)
    runner = exp.runner()
    x0 = runner.initial_state()
    q, v = exp.q0, exp.v0
    kin = exp.plant.target_kinematics(q, v, exp.plant.new_data())
    p, a_dot = exp.camera.measure(kin.p, kin.p_dot, exp.target.beta_for(exp.camera))
    cmd = ctrl.step(0.0, q, v, p, a_dot)
    ref, tau, xk_dot, xd_dot, *_ = runner._loops(0.0, q, v, p, a_dot, x0[6:14], x0[14:])
    np.testing.assert_array_equal(cmd.u, ref.u)
    np.testing.assert_array_equal(cmd.tau, tau)
    np.testing.assert_array_equal(cmd.x, x0[6:])
    np.testing.assert_allclose(ctrl.x, x0[6:] + ctrl.period * np.concatenate([xk_dot, xd_dot]))


def test_a_filtered_area_rate_needs_no_rate_from_the_camera():
    exp = paper(frame_rate=1000.0, area_rate="filtered", area_rate_filter=0.02)
    ctrl = DigitalController.from_experiment(exp)
    assert ctrl.area_rate_filter == 0.02
    q, v = exp.q0, exp.v0
    kin = exp.plant.target_kinematics(q, v, exp.plant.new_data())
    p, _ = exp.camera.measure(kin.p, kin.p_dot, exp.target.beta_for(exp.camera))
    assert ctrl.step(0.0, q, v, p).a_dot == 0.0  # the filter starts at the first area
    moved = p + np.array([0.0, 0.0, 2.0])
    assert ctrl.step(0.001, q, v, moved).a_dot == pytest.approx(2.0 / 0.02)


def test_errors_are_clear():
    exp = paper()
    ctrl = DigitalController.from_experiment(exp)
    with pytest.raises(ValueError, match="a_dot is needed"):
        ctrl.step(0.0, exp.q0, exp.v0, np.array([214.0, 0.0, 100.0]))
    with pytest.raises(StopSimulation, match="non-finite controller output"):
        ctrl.step(0.0, exp.q0, exp.v0, np.array([np.nan, 0.0, 100.0]), 0.0)
    with pytest.raises(ValueError, match="not one of: euler, rk4"):
        DigitalController.from_experiment(exp, integration="midpoint")
    data, label = load_yaml("paper_3r.yaml")
    with pytest.raises(ValueError, match="give the control rate"):
        DigitalController.from_experiment(experiment_from_dict(data, label))
