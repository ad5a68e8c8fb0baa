"""Per-tick cost of the cascade as a digital controller (DigitalController.step), p50 / p99.

    python benchmarks/step_latency.py [--ticks 5000]

What a robot's 1 kHz control thread would pay per tick: the paper's 3R (its shipped config)
and the Panda (camera-only IBVS + base-parameter Slotine-Li, 43 parameters), each stepped at
the same inputs and state after a warm-up; Euler controller integration (the default), and RK4 (four
evaluations per tick), and Euler with the options of ``paper_3r_camera_250hz.yaml`` (bounded
adaptation bandwidth, kinematic lag of one 250 Hz frame, frame prediction: the encoder history
and one more Jacobian per tick); then the shipped ``paper_3r_camera_250hz.yaml`` and
``paper_3r_camera_60hz.yaml`` as they are (all four options, the camera-angle structure
included). Prints the machine's reference operation for scaling.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.reports.bench import reference_op_us
from vservo.simulation.digital import DigitalController


def latency(name: str, integration: str, ticks: int, real_camera: bool) -> tuple[float, float]:
    data, label = load_yaml(name)
    if real_camera:  # the sampled-data options of paper_3r_camera_250hz.yaml, on any arm
        data["dynamic_loop"]["params"]["adaptation_bandwidth"] = 300.0
        data["simulation"].update(
            controller_rate=1000.0, kinematic_lag="latency", frame_prediction="model"
        )
        data["sensing"] = {"frame_rate": 250.0, "latency_frames": 1}
    exp = experiment_from_dict(data, label)
    ctrl = DigitalController.from_experiment(exp, rate=1000.0, integration=integration)
    kin = exp.plant.target_kinematics(exp.q0, exp.v0, exp.plant.new_data())
    p, a_dot = exp.camera.measure(kin.p, kin.p_dot, exp.target.beta_for(exp.camera))
    x0 = ctrl.x.copy()
    for k in range(200):  # warm-up (and a history for the lag)
        ctrl.step(k * 1e-3, exp.q0, exp.v0, p, a_dot, k * 1e-3)
    costs = np.empty(ticks)
    for k in range(ticks):
        ctrl.x = x0.copy()  # the same tick again: fixed inputs must not drift the estimates
        t = 0.2 + k * 1e-3
        start = time.perf_counter()
        ctrl.step(t, exp.q0, exp.v0, p, a_dot, t - 0.006)  # a frame 6 ms old
        costs[k] = time.perf_counter() - start
    p50, p99 = np.percentile(costs * 1e6, [50, 99])
    return float(p50), float(p99)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=5000)
    args = parser.parse_args()
    ref = reference_op_us()
    print(f"reference operation: one numpy add of two 3-vectors = {ref:.2f} µs")
    for name in ("paper_3r.yaml", "panda_camera_only.yaml"):
        for integration, real in (("euler", False), ("rk4", False), ("euler", True)):
            p50, p99 = latency(name, integration, args.ticks, real)
            what = f"{integration}{' + bw, lag, prediction' if real else ''}"
            print(f"{name:<28} {what:<28} p50 {p50:6.1f} µs   p99 {p99:6.1f} µs")
    # the shipped real-camera configs as they are (the camera-angle structure is the paper
    # 3R's only)
    for name in ("paper_3r_camera_250hz.yaml", "paper_3r_camera_60hz.yaml"):
        p50, p99 = latency(name, "euler", args.ticks, False)
        print(f"{name:<28} {'euler, its options':<28} p50 {p50:6.1f} µs   p99 {p99:6.1f} µs")


if __name__ == "__main__":
    main()
