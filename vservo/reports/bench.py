"""Benchmarks: the figures of docs/performance.md (1: rhs cost, 2: wall time).

Run with ``vservo bench`` (``--quick`` for fewer repetitions and no fine reference). Figures:

1. **rhs cost** — median µs of one closed-loop derivative (measurement, kinematic loop with
   u̇, dynamic loop, ABA) for the paper 3R and for Panda (camera-only parameterization,
   base-parameter Slotine-Li), beside the cost of the Pinocchio calls alone (the floor).
2. **paper scenario wall time** — 30 s simulated per integrator (RK4 1 ms, the adaptive
   integrator at its defaults, and ``scipy.integrate.solve_ivp`` RK23/RK45 on the same rhs as
   peers), with max |Δp_v| after t = 1 s against RK4 at 0.25 ms.

Times are medians over repeats on a shared machine; compare ratios measured in one run.
"""

from __future__ import annotations

import os
import time
from typing import TextIO

import numpy as np
import pinocchio as pin

from vservo.controllers import IndirectAdaptiveIBVS, SlotineLiAdaptive
from vservo.experiments.experiment import load_experiment
from vservo.kernels import compiled as kernels
from vservo.model.camera import Camera, SphereTarget, look_at_rotation
from vservo.model.dynamic_regressors import BaseParameters
from vservo.model.kinematic_regressors import CameraOnly
from vservo.model.reference import SumOfSines
from vservo.model.robot import Robot
from vservo.provenance import provenance
from vservo.simulation.integrators import make_integrator
from vservo.simulation.runner import CascadeRunner

__all__ = ["panda_runner", "reference_op_us", "rhs_cost_us", "run_benchmarks"]

PANDA_Q0 = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8])


def _median_call_us(fn, calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean time of ``calls`` calls [µs]."""
    fn()
    means = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        means.append((time.perf_counter() - start) / calls * 1e6)
    return float(np.median(means))


def reference_op_us(calls: int = 10000, repeats: int = 5) -> float:
    """Median cost [µs] of one numpy add of two 3-vectors: the call overhead that bounds a
    Python right-hand side, printed beside every speed figure to scale it across machines."""
    vec = np.ones(3)
    return _median_call_us(lambda: vec + vec, calls, repeats)


def rhs_cost_us(runner: CascadeRunner, calls: int = 2000, repeats: int = 7) -> float:
    """Median cost of one ``runner.rhs`` evaluation at a generic state [µs]."""
    x = runner.initial_state()
    x[runner.plant.n : 2 * runner.plant.n] = 0.1
    return _median_call_us(lambda: runner.rhs(0.5, x), calls, repeats)


def pinocchio_floor_us(runner: CascadeRunner, generic: bool, calls=2000, repeats=7) -> float:
    """Cost of the Pinocchio calls one rhs makes: forward kinematics and the target's placement
    (the kernel reads the target's velocity from ``data``), ABA; generic (camera-only IBVS with
    Slotine-Li on a tree of 1-DoF joints): the placement, J and J̇ from one pass instead of
    forward kinematics (Slotine-Li makes no Pinocchio call)."""
    robot, data = runner.plant, runner.plant.new_data()
    model, fid = robot.model, robot.target_frame_id
    n = robot.n
    q, v, a = runner.q0, np.full(n, 0.1), np.zeros(n)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def calls_once() -> None:
        if generic:
            pin.computeJointJacobiansTimeVariation(model, data, q, v)
            pin.updateFramePlacement(model, data, fid)
            pin.getFrameJacobian(model, data, fid, lwa)
            pin.getFrameJacobianTimeVariation(model, data, fid, lwa)
        else:
            pin.forwardKinematics(model, data, q, v)
            pin.updateFramePlacement(model, data, fid)
        pin.aba(model, data, q, v, a)

    return _median_call_us(calls_once, calls, repeats)


def panda_runner() -> CascadeRunner:
    """Panda (fingers locked) watched from 1.5 m: camera-only IBVS + base Slotine-Li."""
    robot = Robot.load(
        "panda",
        target_frame="panda_hand",
        target_offset=[0.0, 0.0, 0.1],
        locked_joints=["panda_finger_joint1", "panda_finger_joint2"],
    )
    p0 = robot.target_position(PANDA_Q0)
    position = p0 + np.array([1.3, 0.4, 0.6])
    camera = Camera(np.array([600.0, 600.0]), np.zeros(2), look_at_rotation(position, p0), position)
    target = SphereTarget(radius=0.02)
    beta = target.beta_for(camera)
    a_perp, a_z = CameraOnly(robot).true_parameters(camera, beta)
    dyn = BaseParameters(robot)
    features = camera.features(p0, beta)
    reference = SumOfSines(
        offset=features,
        amplitude=[[20.0, 20.0, 5.0]],
        omega=[[0.5, 0.5, 0.3]],
        phase=[[0.0, 1.6, 0.0]],
    )
    kin = IndirectAdaptiveIBVS(0.8 * a_perp, 1.2 * a_z, "camera_only", gamma_perp=0.1)
    return CascadeRunner(
        robot,
        camera,
        target,
        reference,
        kin,
        SlotineLiAdaptive(1.1 * dyn.true_parameters(robot), dyn),
        PANDA_Q0,
    )


def _max_dev_after(ref, res, t_min: float = 1.0) -> float:
    n = min(len(ref.t), len(res.t))
    late = ref.t[:n] >= t_min
    return float(np.abs(ref["p_v"][:n][late] - res["p_v"][:n][late]).max())


def _solve_ivp_peer(method: str):
    from scipy.integrate import solve_ivp

    exp = load_experiment()
    runner = exp.runner()
    t_eval = np.arange(round(exp.duration / exp.record_dt) + 1) * exp.record_dt
    start = time.perf_counter()
    sol = solve_ivp(
        runner.rhs, (0.0, exp.duration), runner.initial_state(), method=method, t_eval=t_eval
    )
    wall = time.perf_counter() - start
    p_v = np.array([runner.signals(t, x)["p_v"] for t, x in zip(sol.t, sol.y.T, strict=True)])
    return wall, sol.nfev, sol.t, p_v


def run_benchmarks(quick: bool = False, stream: TextIO | None = None) -> dict[str, float]:
    """Print figures 1 and 2 and return them as a dict."""
    out: dict[str, float] = {}

    def say(text: str) -> None:
        if stream is not None:
            stream.write(text + "\n")
            stream.flush()

    cpu = provenance()["cpu"]
    say(f"machine: {os.cpu_count()} cores, {cpu}; numpy {np.__version__}, pin {pin.__version__}")
    calls, repeats = (500, 3) if quick else (2000, 7)
    out["numpy_op_us"] = reference_op_us(20 * calls, repeats)
    say(
        f"speed reference: one numpy add of two 3-vectors = {out['numpy_op_us']:.2f} µs "
        "(the rhs is bound by such call overheads; scale figures by it across machines)"
    )

    state = (
        "compiled (vservo._kernels)"
        if kernels is not None
        else "off: the Python reference (not built, or VSERVO_KERNELS=0)"
    )
    say(f"kernels: {state}")

    say("\n1. rhs cost (median µs per closed-loop derivative)")
    paper = load_experiment().runner()
    panda = panda_runner()
    for label, runner, generic in (("paper 3R", paper, False), ("Panda 7-DoF", panda, True)):
        cost = rhs_cost_us(runner, calls, repeats)
        floor = pinocchio_floor_us(runner, generic, calls, repeats)
        key = "rhs_us_paper" if runner is paper else "rhs_us_panda"
        out[key] = cost
        say(f"   {label:<12} {cost:7.1f} µs   (Pinocchio calls alone: {floor:5.1f} µs)")

    say("\n2. paper scenario, 30 s simulated (wall s, rhs evaluations, max |Δp_v| px after 1 s)")
    runs = {}
    for label, integrator in (
        ("rk4 1 ms", make_integrator("rk4", dt=1e-3)),
        ("adaptive (defaults)", make_integrator("adaptive")),
        ("adaptive bs23", make_integrator("adaptive", method="bs23")),
    ):
        exp = load_experiment()
        exp.integrator = integrator
        runs[label] = exp.run()
    if quick:
        reference, ref_label = runs["rk4 1 ms"], "rk4 1 ms"
    else:
        exp = load_experiment()
        exp.integrator = make_integrator("rk4", dt=2.5e-4)
        reference, ref_label = exp.run(), "rk4 0.25 ms"
        runs[ref_label] = reference
    for label, res in runs.items():
        s = res.summary
        dev = _max_dev_after(reference, res)
        out[f"wall_{label}"] = s["wall_time"]
        say(
            f"   {label:<22} {s['wall_time']:6.2f} s  {s['rhs_evaluations']:7d} evals  "
            f"{dev:.2e} px vs {ref_label}"
        )
    if not quick:
        for method in ("RK23", "RK45"):
            wall, nfev, t, p_v = _solve_ivp_peer(method)
            late = t >= 1.0
            dev = float(np.abs(reference["p_v"][: len(t)][late] - p_v[late]).max())
            out[f"wall_solve_ivp_{method}"] = wall
            say(
                f"   {'solve_ivp ' + method:<22} {wall:6.2f} s  {nfev:7d} evals  "
                f"{dev:.2e} px vs {ref_label}  (scipy peer, default tolerances)"
            )
    return out
