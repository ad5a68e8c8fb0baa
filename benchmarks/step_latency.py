"""Per-tick cost of the cascade as a digital controller (DigitalController.step), p50 / p99.

    python benchmarks/step_latency.py [--ticks 5000]

What a robot's 1 kHz control thread would pay per tick: the paper's 3R (its shipped config)
and the Panda (camera-only IBVS + base-parameter Slotine-Li, 43 parameters), each stepped at
the same inputs and state after a warm-up; Euler controller integration (the default), and RK4 (four
evaluations per tick). Prints the machine's reference operation for scaling.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vservo import load_experiment
from vservo.bench import reference_op_us
from vservo.digital import DigitalController


def latency(name: str, integration: str, ticks: int) -> tuple[float, float]:
    exp = load_experiment(name)
    ctrl = DigitalController.from_experiment(exp, rate=1000.0, integration=integration)
    kin = exp.plant.target_kinematics(exp.q0, exp.v0, exp.plant.new_data())
    p, a_dot = exp.camera.measure(kin.p, kin.p_dot, exp.target.beta_for(exp.camera))
    x0 = ctrl.x.copy()
    for k in range(200):  # warm-up
        ctrl.step(k * 1e-3, exp.q0, exp.v0, p, a_dot)
    costs = np.empty(ticks)
    for k in range(ticks):
        ctrl.x = x0.copy()  # the same tick again: fixed inputs must not drift the estimates
        start = time.perf_counter()
        ctrl.step(0.1, exp.q0, exp.v0, p, a_dot)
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
        for integration in ("euler", "rk4"):
            p50, p99 = latency(name, integration, args.ticks)
            print(f"{name:<24} {integration:<6} p50 {p50:6.1f} µs   p99 {p99:6.1f} µs")


if __name__ == "__main__":
    main()
