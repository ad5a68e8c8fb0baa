"""The runner's sampled-data clock (vservo.simulation.sampled) for image points: the same event
loop,
sensor frames and digital controller as the sphere's, so a point cascade runs with a real
camera's rate, latency and noise, and the stepping API drives it tick by tick.

(The sphere's sampled runs are covered in test_sensing.py and test_digital.py.)
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.simulation.digital import DigitalController

BASE, _ = load_yaml("ur5_eye_to_hand_points.yaml")


def points(duration: float, sensing=None, **simulation):
    data = copy.deepcopy(BASE)
    data["simulation"].update(duration=duration, **simulation)
    if sensing is not None:
        data["sensing"] = sensing
    return experiment_from_dict(data, "<points>")


@pytest.fixture(scope="module")
def continuous():
    return points(2.0).run()


def test_a_fast_clock_follows_the_continuous_point_run(continuous) -> None:
    r = points(2.0, controller_rate=4000.0).run()
    assert r.stop_reason is None and r.summary["realism"]["mode"] == "sampled"
    assert r.summary["controller_samples"] == 8001
    gap = np.abs(r["s"] - continuous["s"]).max()
    assert gap < 0.05, gap  # px, against 63 px of initial error
    np.testing.assert_array_equal(r["s_m"][0], continuous["s"][0])


def test_a_60hz_camera_with_latency_and_noise_still_converges() -> None:
    sensing = {"frame_rate": 60.0, "latency_frames": 1, "pixel_noise": 0.5, "seed": 1}
    r = points(8.0, sensing, controller_rate=1000.0, record_dt=1e-3).run()
    s = r.summary
    assert s["stop_reason"] is None and s["converged"], s["stop_reason"]
    assert s["rms_es_window"] < 0.1 and s["camera_frames"] == 481
    assert np.all(r["target_visible"] == 1.0)
    # the controller holds each frame for 1/60 s: s_m changes at most at 60 Hz
    changes = np.count_nonzero(np.any(np.diff(r["s_m"], axis=0) != 0, axis=1))
    assert changes <= 480
    # and it is one frame (1/60 s) old: against the true features then, the noise alone
    k = np.searchsorted(r.t, 4.0)
    lagged = r["s"][k - 33 : k - 16]  # captured between 2/60 and 1/60 s before
    assert np.min(np.abs(lagged - r["s_m"][k]).max(axis=1)) < 2.5  # 5σ of 0.5 px


def test_the_stepping_api_runs_a_point_cascade_like_the_simulator() -> None:
    exp = points(0.05, controller_rate=1000.0, integrator="rk4", dt=1e-3, record_dt=1e-3)
    simulated = exp.run()
    ctrl = DigitalController.from_experiment(exp)
    plant, n, h = exp.plant, exp.plant.n, ctrl.period
    data = plant.new_data()
    x = np.concatenate([exp.q0, exp.v0])
    qs = []
    for k in range(round(exp.duration / h) + 1):
        q, v = x[:n].copy(), x[n:].copy()
        qs.append(q)
        s = exp.scene.measure(q, v, data).s  # an ideal camera, one frame per tick
        tau = ctrl.step(k * h, q, v, s).tau
        assert ctrl.ticks == k + 1

        def f(x, tau=tau):
            return np.concatenate([x[n:], plant.forward_dynamics(x[:n], x[n:], tau, data)])

        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    np.testing.assert_allclose(np.array(qs), simulated["q"], rtol=0, atol=1e-12)
