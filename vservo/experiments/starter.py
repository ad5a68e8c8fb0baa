"""A working starter experiment for any fixed-base arm: ``vservo init ROBOT``.

Writing a new scene by hand means choosing a configuration, a camera that sees the target, a
reference that starts at the first image, priors, and gains that suit the arm's inertia. For
an example-robot-data name or a URDF, :func:`starter_config` chooses each from the model:

* **joints**: a free-flyer root is locked (a fixed base), and so are gripper joints (names with
  ``finger``, ``gripper`` or ``jaw``); continuous joints on the arm are refused (vservo needs
  ``nq == nv``);
* **q0**: the most dexterous of 400 seeded random configurations within the joint limits
  (largest smallest singular value of the target's 3×n Jacobian, away from the limits);
* **camera**: 1.43 m from the target at q0, on the side away from the base and above it,
  looking at it (``look_at: target``); fα = 600 px, a 640×480 image, a 2 cm sphere — the image
  scale of the shipped UR5 scene (area ≈ 220 px²), for which the kinematic gains are tuned;
* **reference**: starts at the initial features (``offset: initial``), ±20 px and ±10 %
  area, slow (0.3-0.5 rad/s);
* **priors by meaning**: the camera turned 30° about the world axis (0.3, 1, 0.2), focal
  10 % long, β from the known radius; the inertial parameters 1.25 × the nominal model's;
* **dynamic gains** per joint from the nominal mass matrix at q0:
  ``K_D,i = clip(M_ii / 0.05 s, 0.5, 200)`` N·m·s/rad (a uniform gain copied from a heavy arm
  makes a light wrist's σ dynamics stiff).

The result is YAML text with comments; a test runs it for every arm the test suite knows.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from vservo.model.robot import Robot, RobotError

__all__ = ["arm_status", "starter_config"]

CAMERA_DISTANCE = 1.43  # m: with fα = 600 px and r = 2 cm, a ≈ 220 px² (the UR5 scene)
GRIPPER_WORDS = ("finger", "gripper", "jaw")


def _joints_to_lock(source: str, package_dirs: list[str]) -> list[str]:
    model, _, _ = Robot._load_model(source, package_dirs)
    locked = []
    for jid in range(1, model.njoints):
        joint, name = model.joints[jid], model.names[jid]
        if joint.shortname() == "JointModelFreeFlyer" or any(
            w in name.lower() for w in GRIPPER_WORDS
        ):
            locked.append(name)
        elif joint.nq != joint.nv:
            raise RobotError(
                f"robot {source!r}: joint {name!r} ({joint.shortname()}) is continuous; vservo "
                "needs revolute joints with limits on the arm (edit the URDF)",
            )
    return locked


def arm_status(source: str) -> tuple[bool, str]:
    """Whether ``source`` is an arm vservo can servo, and how: ``(usable, detail)``.

    Usable: after locking a free-flyer root and gripper joints (as :func:`starter_config`
    does), a model with at least 3 joints, all with ``nq == nv``, that Pinocchio can reduce.
    """
    try:
        locked = _joints_to_lock(source, [])
        robot = Robot.load(source, locked_joints=locked)
    except (RobotError, ValueError, RuntimeError) as exc:
        return False, str(exc).split(": ", 1)[-1][:120]
    if robot.n < 3:
        return False, f"{robot.n} movable joint(s): three image features need at least 3"
    detail = f"{robot.n} joints"
    if locked:
        detail += f", locking {', '.join(locked)}"
    return True, detail


def _dexterous_q0(robot: Robot, samples: int = 400, seed: int = 0) -> np.ndarray:
    model = robot.model
    lo = np.maximum(model.lowerPositionLimit, -math.pi)
    hi = np.minimum(model.upperPositionLimit, math.pi)
    lo, hi = np.where(np.isfinite(lo), lo, -math.pi), np.where(np.isfinite(hi), hi, math.pi)
    margin = 0.15 * (hi - lo)
    rng = np.random.default_rng(seed)
    data = robot.new_data()
    best, best_q = -1.0, None
    for _ in range(samples):
        q = rng.uniform(lo + margin, hi - margin)
        kin = robot.target_kinematics(q, np.zeros(robot.n), data, jacobian=True)
        score = float(np.linalg.svd(kin.J, compute_uv=False)[-1])
        if score > best:
            best, best_q = score, q
    return best_q


def _fmt(values) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in values) + "]"


def starter_config(
    source: str, target_frame: str | None = None, written_source: str | None = None
) -> str:
    """YAML text of a starter experiment for ``source`` (module docs).

    ``written_source`` is how the file names the robot (default ``source``): a URDF path
    relative to where the YAML will be saved, so that it loads from any folder.

    Raises
    ------
    RobotError
        The robot cannot be loaded, has a continuous joint on the arm, or no movable joint.
    """
    locked = _joints_to_lock(source, [])
    robot = Robot.load(source, target_frame, locked_joints=locked)
    if robot.n < 3:
        raise RobotError(
            f"robot {source!r}: {robot.n} movable joint(s) after locking {locked or 'none'}; "
            "three image features need at least 3"
        )
    q0 = _dexterous_q0(robot)
    p = robot.target_position(q0)
    away = np.array([p[0], p[1], 0.0])
    away = away / np.linalg.norm(away) if np.linalg.norm(away) > 1e-6 else np.array([1.0, 0, 0])
    direction = away + np.array([0.0, 0.0, 0.6])
    camera = p + CAMERA_DISTANCE * direction / np.linalg.norm(direction)
    M = pin.crba(robot.model, robot.new_data(), q0)
    K_D = np.clip(np.diag(M) / 0.05, 0.5, 200.0)
    name = Path(source).stem if source.endswith(".urdf") else source
    lock = f"\n  locked_joints: {locked}" if locked else ""
    frame = robot.target_frame
    return f"""\
# A starter experiment for {name}, written by `vservo init {source}`: edit it freely.
# The indirect adaptive IBVS cascade (camera-only parameterization, base-parameter
# Slotine-Li). q0 is the most dexterous of 400 seeded random configurations; the camera sees
# the target at q0 from {CAMERA_DISTANCE} m; the reference starts at the first image.
name: {name}_starter
description: >-
  Indirect adaptive IBVS in cascade with Slotine-Li on {name}; eye-to-hand camera, a prior
  camera turned by 30 deg with a 10 % focal error, inertial prior 1.25 x nominal.

robot:
  source: {written_source or source}
  target_frame: {frame}            # the sphere's centre (target_offset: [x, y, z] moves it){lock}
  q0: {_fmt(q0)}

camera:
  focal: [600.0, 600.0]          # px
  principal_point: [0.0, 0.0]
  image_bounds: [[-320.0, 320.0], [-240.0, 240.0]]
  position: {_fmt(camera)}   # m, {CAMERA_DISTANCE} m from the target at q0
  rotation: {{look_at: target}}

target:
  radius: 0.02                   # m

reference:                       # p_d(t) = offset + sum amplitude sin(omega t + phase)
  offset: initial                # p_d(0) = the features at t = 0
  terms:
    - amplitude: [20.0, 20.0, 22.0]     # px, px, px²
      omega: [0.5, 0.5, 0.3]            # rad/s
      phase: [0.0, 1.6, 0.0]

kinematic_loop:
  type: indirect_adaptive_ibvs
  prior:                         # what the controller believes, relative to the true camera
    rotate: {{axis: [0.3, 1.0, 0.2], angle: 30.0, frame: world}}
    focal_scale: 1.1
    beta: radius
  params:
    parameterization: camera_only
    K_k: 5.0
    K_o: 8.0
    gamma_perp: 3.0
    gamma_z: 2.0e-5              # small: the area enters the law as a^(3/2)

dynamic_loop:
  type: slotine_li
  prior: {{from: nominal, scale: 1.25}}
  params:
    regressor: base
    K_D: {_fmt(K_D)}   # N m s/rad: M_ii(q0) / 0.05 s, clipped to [0.5, 200]
    gamma_d: 0.5

simulation:
  duration: 20.0
  integrator: adaptive
  record_dt: 0.01
  metrics_window: 5.0
"""
