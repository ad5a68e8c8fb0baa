"""A scene from Python with vservo's public helpers, without a YAML file.

    python examples/script_scene.py [--duration 12]

Loads an arm (``Robot.load``), places a camera that looks at the target (``look_at_rotation``),
measures the first image (``Camera.features``), states a prior camera and computes its vectors
in the run's parameterization (``CameraOnly.true_parameters``) and the inertial prior in the
run's base-parameter basis (``BaseParameters.true_parameters``), then runs the cascade
(``CascadeRunner``) and prints the result.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import vservo
from vservo import (
    BaseParameters,
    Camera,
    CameraOnly,
    CascadeRunner,
    IndirectAdaptiveIBVS,
    Robot,
    SlotineLiAdaptive,
    SphereTarget,
    SumOfSines,
    look_at_rotation,
    make_integrator,
    rotation_from_sequence,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=12.0)
    args = parser.parse_args()

    robot = Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.1])
    q0 = np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
    p0 = robot.target_position(q0)  # [m], base frame

    position = p0 + np.array([1.2, 0.6, 0.5])  # camera 1.43 m away, looking at the target
    camera = Camera(
        focal=[600.0, 600.0],
        principal_point=[0.0, 0.0],
        rotation=look_at_rotation(position, p0, [0.0, 0.0, 1.0]),
        position=position,
        image_bounds=[[-320.0, 320.0], [-240.0, 240.0]],
    )
    target = SphereTarget(radius=0.02)
    beta = target.beta_for(camera)
    s0 = camera.features(p0, beta)  # [x px, y px, a px²]

    # the reference starts at the first image: p_d(0) = s0
    amplitude, phase = np.array([[20.0, 20.0, 20.0]]), np.array([[0.0, 1.6, 0.0]])
    reference = SumOfSines(
        offset=s0 - (amplitude * np.sin(phase)).sum(axis=0),
        amplitude=amplitude,
        omega=[[0.5, 0.5, 0.3]],
        phase=phase,
    )

    # prior camera: turned 30 deg about its optical axis, focal 10 % long, beta from the radius
    turn = rotation_from_sequence([("z", 30.0)], degrees=True)
    believed = dataclasses.replace(
        camera, rotation=turn.T @ camera.rotation, focal=1.1 * camera.focal
    )
    a_perp0, a_z0 = CameraOnly(robot).true_parameters(believed, target.beta_for(believed))
    a_d0 = 1.25 * BaseParameters(robot).true_parameters(robot)  # every link 25 % heavier

    kinematic = IndirectAdaptiveIBVS(
        a_perp0, a_z0, "camera_only", K_k=5.0, K_o=8.0, gamma_perp=3.0, gamma_z=2e-5
    )
    dynamic = SlotineLiAdaptive(a_d0, "base", K_D=10.0, gamma_d=0.5)
    runner = CascadeRunner(robot, camera, target, reference, kinematic, dynamic, q0)
    result = runner.run(args.duration, make_integrator("adaptive"), 0.01, window=2.0)
    s = result.summary
    print(f"vservo {vservo.__version__}: UR5 scene from Python, {args.duration:g} s simulated")
    print(f"initial features: {np.round(s0, 2).tolist()} (x px, y px, a px²)")
    print(f"stopped early: {s['stop_reason'] or 'no'}")
    print(f"RMS |e_xy| over the last 2 s: {s['rms_exy_window']:.3f} px")
    print(f"RMS |e_a|  over the last 2 s: {s['rms_ea_window']:.3f} px²")


if __name__ == "__main__":
    main()
