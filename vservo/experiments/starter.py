"""A working starter experiment for any fixed-base arm: ``vservo init ROBOT``.

Writing a new scene by hand means choosing a configuration, a camera that sees the target, a
reference that starts at the first image, priors, and gains that suit the arm's inertia. For
an example-robot-data name or a URDF, :func:`starter_config` chooses each from the model:

* **joints**: the chain to an end effector (:func:`arm_chain`): the tool or hand frame at
  the end of the longest serial chain, never a sensor frame; a free-flyer root, gripper
  joints (names with ``finger``, ``gripper`` or ``jaw``), massless joints and every joint off
  that chain are locked; a chain of fewer than 3 joints, or with continuous joints (vservo
  needs ``nq == nv``), is refused naming every such joint and both ways out;
* **q0**: the most dexterous of 400 seeded random configurations within the joint limits
  (largest smallest singular value of the target's 3×n Jacobian, away from the limits) among
  those whose gravity torque is within :data:`HOLD_FRACTION` of the URDF effort limits;
* **camera**: 1.43 m from the target at q0, on the side away from the base and above it,
  looking at it (``look_at: target``); fα = 600 px, a 640×480 image, a 2 cm sphere — the image
  scale of the shipped UR5 scene (area ≈ 220 px²), for which the kinematic gains are tuned;
* **reference**: starts at the initial features (``offset: initial``), ±20 px and ±10 %
  area, slow (0.3-0.5 rad/s);
* **priors by meaning**: the camera turned 30° about the world axis (0.3, 1, 0.2), focal
  10 % long, β from the known radius; the inertial parameters 1.25 × the nominal model's;
* **dynamic loop**: base parameters, or the full ones when the base selection cannot decide
  on this model (the YAML says why); ``K_D,i = M_ii(q0) / 0.05 s`` scaled down to keep
  ``λ_max(M⁻¹ K_D) ≤ 150 1/s`` (:func:`damping_gains`), ``gamma_d`` scaled down to keep the
  adaptation loop ≤ 150 1/s (:func:`adaptation_gain`): a uniform gain copied from a heavy arm
  makes a light wrist stiff (so101: 452,804 evaluations for 20 s; now ≤ 30,000 on every arm
  ``vservo init`` accepts).

The result is YAML text with comments; a test runs it for every arm the test suite knows.
"""

from __future__ import annotations

import math
import re
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from vservo.model.basis import BasisError
from vservo.model.dynamic_regressors import BaseParameters, FullInertial
from vservo.model.erd_loaders import loader_problem
from vservo.model.robot import Robot, RobotError, _did_you_mean

__all__ = ["ArmChain", "arm_chain", "arm_status", "first_run_problem", "starter_config"]

CAMERA_DISTANCE = 1.43  # m: with fα = 600 px and r = 2 cm, a ≈ 220 px² (the UR5 scene)
GRIPPER_WORDS = ("finger", "gripper", "jaw")
DIGIT_WORDS = ("thumb", "index", "middle", "ring", "pinky", "little")
"""Name tokens of a hand's finger joints, locked like gripper joints (a tiny finger is stiff)."""
SENSOR_WORDS = (
    "imu", "camera", "sonar", "range", "laser", "lidar", "sensor", "optical", "rgb", "depth",
    "kinect", "gps", "gyro", "accel",
)  # fmt: skip
"""A frame whose name contains one of these is never chosen as the end effector."""
TOOL_WORDS = ("tool", "tcp", "ee", "effector", "hand", "gripper", "grasp", "flange", "tip")
"""Name tokens (``_``-separated, prefixes) that mark a frame as a tool or hand frame."""


@dataclass(frozen=True)
class ArmChain:
    """The serial chain a starter servos, read from the model before any reduction.

    Attributes
    ----------
    frame : str
        The end effector: the target frame.
    joints : list of str
        The movable joints from the root to ``frame`` (what the starter servos).
    locked : list of str
        Every other joint: a free-flyer root, gripper joints, joints off the chain.
    candidates : list of tuple[str, int]
        End-effector frames of every chain, ``(frame, number of joints)``, longest first.
    """

    frame: str
    joints: list[str]
    locked: list[str]
    candidates: list[tuple[str, int]]


def _tokens(name: str) -> list[str]:
    return [t for t in re.split(r"[^a-z0-9]+", name.lower()) if t]


def _is_tool(name: str) -> bool:
    return any(t.startswith(w) for t in _tokens(name) for w in TOOL_WORDS)


def _is_sensor(name: str) -> bool:
    return any(w in name.lower() for w in SENSOR_WORDS)


def _tip_frame(model: pin.Model, joint: int, unique: set[str]) -> str | None:
    """The end-effector frame carried by ``joint``: the last tool/hand frame on it, else its
    last frame; never a sensor frame nor a frame whose name is not unique."""
    frames = [
        f.name
        for f in model.frames
        if f.parentJoint == joint
        and f.type != pin.FrameType.JOINT
        and f.name in unique
        and not _is_sensor(f.name)
    ]
    tools = [name for name in frames if _is_tool(name)]
    return (tools or frames or [None])[-1]


def _is_gripper(joint: str) -> bool:
    lower = joint.lower()
    return any(w in lower for w in GRIPPER_WORDS) or any(
        t.startswith(w) for t in _tokens(joint) for w in DIGIT_WORDS
    )


def _depths(model: pin.Model, fixed: set[int]) -> list[int]:
    """Number of movable joints (not in ``fixed``) from the root to each joint, itself included."""
    depth = [0] * model.njoints
    for jid in range(1, model.njoints):
        depth[jid] = depth[model.parents[jid]] + (jid not in fixed)
    return depth


def arm_chain(source: str, target_frame: str | None = None) -> ArmChain:
    """The chain to servo on ``source``: the longest serial chain and its end effector.

    A free-flyer root, gripper and finger joints (names with ``finger``, ``gripper`` or
    ``jaw``, or a token :data:`DIGIT_WORDS`) and joints that carry no mass are locked first
    (all but the last kind are kept when that leaves no chain of 3 joints: ``finger_edu``).
    The end effector is the tool or hand frame (:data:`TOOL_WORDS`) at the end of the longest
    remaining chain of movable joints (ties: the first in the model), else the last frame
    there, never a sensor frame (:data:`SENSOR_WORDS`); ``target_frame`` overrides it. Every
    joint off the chain to the end effector is locked too (at its neutral value).

    Raises
    ------
    RobotError
        The robot cannot be loaded, ``target_frame`` does not exist, the chain has fewer than
        3 joints, or a joint on it is continuous (each is named, with the two ways out).
    """
    problem = loader_problem(source)
    if problem:
        raise RobotError(problem)
    model, _, _ = Robot._load_model(source, [])
    names = list(model.names)
    counts: dict[str, int] = {}
    for f in model.frames:
        counts[f.name] = counts.get(f.name, 0) + 1
    unique = {name for name, count in counts.items() if count == 1}
    carried = [model.inertias[j].mass for j in range(model.njoints)]
    for jid in range(model.njoints - 1, 0, -1):
        carried[model.parents[jid]] += carried[jid]
    root = [
        j for j in range(1, model.njoints) if model.joints[j].shortname() == "JointModelFreeFlyer"
    ]
    massless = [j for j in range(1, model.njoints) if carried[j] <= 1e-9]  # nothing to servo
    grippers = [j for j in range(1, model.njoints) if _is_gripper(names[j])]
    fixed = set(root + massless + grippers)
    depth = _depths(model, fixed)
    if max(depth) < 3:  # a robot that is all "finger" (finger_edu): servo its fingers
        fixed = set(root + massless)
        depth = _depths(model, fixed)
    has_movable_child = [False] * model.njoints
    for jid in range(model.njoints - 1, 0, -1):
        if jid not in fixed or has_movable_child[jid]:
            has_movable_child[model.parents[jid]] = True
    leaves = [j for j in range(1, model.njoints) if j not in fixed and not has_movable_child[j]]
    candidates = []
    for leaf in sorted(leaves, key=lambda j: (-depth[j], j)):
        frame = _tip_frame(model, leaf, unique)
        if frame is not None:
            candidates.append((frame, depth[leaf]))
    key = "source" if target_frame is None else "target_frame"
    if target_frame is None:
        if not leaves:
            raise RobotError(f"robot {source!r}: no movable joint (a free-flyer root is locked)")
        if not candidates:
            twice = sorted(name for name, count in counts.items() if count > 1)
            raise RobotError(
                f"robot {source!r}: no movable joint carries a frame of a unique name to servo"
                + (f" (frames named more than once: {', '.join(twice)})" if twice else "")
            )
        target_frame = candidates[0][0]
    elif target_frame not in unique:
        frames = sorted(f.name for f in model.frames if f.name in unique and f.name != "universe")
        raise RobotError(
            f"robot {source!r} has no frame {target_frame!r} (or several of that name)."
            f"{_did_you_mean(target_frame, frames)} Frames: {', '.join(frames)}",
            key="target_frame",
        )
    tip = model.frames[model.getFrameId(target_frame)].parentJoint
    chain = [j for j in list(model.supports[tip])[1:] if j not in fixed]
    if len(chain) < 3:
        raise RobotError(
            f"robot {source!r}: the chain to {target_frame!r} has {len(chain)} movable joint(s) "
            f"({', '.join(names[j] for j in chain) or 'none'}); three image features need at "
            "least 3",
            key=key,
        )
    continuous = [j for j in chain if model.joints[j].nq != model.joints[j].nv]
    if continuous:
        listed = ", ".join(f"{names[j]!r} ({model.joints[j].shortname()})" for j in continuous)
        raise RobotError(
            f"robot {source!r}: joint(s) {listed} on the chain to {target_frame!r} are "
            "continuous (nq = 2, nv = 1), and vservo integrates q as a vector (nq == nv): in "
            'the URDF make each type="revolute" with <limit lower="-3.14159" '
            'upper="3.14159" effort=... velocity=.../>, or lock them (robot.locked_joints: '
            f"[{', '.join(names[j] for j in continuous)}], held at 0)"
        )
    on_chain = set(chain)
    locked = [names[j] for j in range(1, model.njoints) if j not in on_chain]
    return ArmChain(target_frame, [names[j] for j in chain], locked, candidates)


def first_run_problem(text: str, label: str) -> str | None:
    """Run a starter's YAML ``text`` as written; why it is not a working starter (it stops, or
    does not converge: window RMS errors above :mod:`vservo.simulation.metrics`' thresholds),
    or None when it converges."""
    from vservo.experiments.config import _parse_text
    from vservo.experiments.experiment import experiment_from_dict

    summary = experiment_from_dict(_parse_text(text, label), label).run().summary
    if summary["stop_reason"] is not None:
        return f"the starter stops: {summary['stop_reason']}"
    if not summary["converged"]:
        return (
            f"the starter does not converge (RMS |e_xy| {summary['rms_exy_window']:.3g} px, "
            f"|e_a| {summary['rms_ea_window']:.3g} px² over its last {summary['window']:g} s)"
        )
    return None


def arm_status(source: str) -> tuple[bool, str]:
    """Whether ``vservo init source`` gives a starter that runs: ``(usable, detail)``.

    Usable: :func:`arm_chain` finds a chain of at least 3 joints without a continuous one,
    :func:`starter_config` writes a starter, and the starter, run as written (20 s
    simulated, ≤ 30,000 evaluations: about a second), reaches its end and converges
    (:func:`first_run_problem`) — what ``vservo init NAME && vservo run`` gives. The detail
    says which step failed and why.
    """
    try:
        chain = arm_chain(source)
        problem = first_run_problem(starter_config(source), f"<starter of {source}>")
    except (RobotError, ValueError, RuntimeError) as exc:
        return False, str(exc).removeprefix(f"robot {source!r}: ")
    if problem:
        return False, problem
    detail = f"{len(chain.joints)} joints to {chain.frame}"
    if chain.locked:
        detail += f", locking {len(chain.locked)}: {', '.join(chain.locked)}"
    return True, detail


DAMPING_TIME = 0.05  # s
DAMPING_RATE_MAX = 150.0  # 1/s
K_D_MAX = 200.0  # N m s/rad
K_D_RULE = f"M_ii(q0) / {DAMPING_TIME:g} s, at most {K_D_MAX:g}"
GAMMA_RULE = "the UR5's 0.5, less on a lighter arm"


def damping_gains(M: np.ndarray) -> tuple[np.ndarray, float]:
    """Slotine-Li's ``K_D`` per joint from the mass matrix at q0, and its fastest rate.

    ``K_D,i = c · min(M_ii / τ, K_D_MAX)`` [N·m·s/rad] with ``τ`` = :data:`DAMPING_TIME`: each
    joint's σ decays in about τ, whatever the arm's size (a uniform gain, or a floor, copied
    from a heavy arm makes a light wrist stiff). The σ dynamics ``M σ̇ = −K_D σ`` decay at the
    generalized eigenvalues of ``(K_D, M)``; through the off-diagonal terms of ``M`` the
    largest, ``λ_max(M⁻¹ K_D)``, can be far above ``1/τ`` (the SO-101 at 1/τ = 20 1/s: 331
    1/s), and the adaptive integrator's step follows it. So ``c ≤ 1`` scales all gains to keep
    ``λ_max ≤`` :data:`DAMPING_RATE_MAX`.

    Returns
    -------
    K_D : (n,) ndarray
        The gains [N·m·s/rad].
    rate : float
        ``λ_max(M⁻¹ K_D)`` with these gains [1/s].
    """
    K = np.minimum(np.diag(M) / DAMPING_TIME, K_D_MAX)
    L = np.linalg.cholesky(M)  # K x = λ M x  ⇔  (L⁻¹ K L⁻ᵀ) y = λ y
    rate = float(np.linalg.eigvalsh(np.linalg.solve(L, np.linalg.solve(L, np.diag(K)).T)).max())
    if rate > DAMPING_RATE_MAX:
        K, rate = K * (DAMPING_RATE_MAX / rate), DAMPING_RATE_MAX
    return K, rate


GAMMA_D = 0.5
ADAPTATION_RATE_MAX = 150.0  # 1/s


def adaptation_gain(M: np.ndarray, Y_g: np.ndarray) -> tuple[float, float]:
    """Slotine-Li's scalar ``gamma_d`` for the arm, and the adaptation loop's rate [1/s].

    Near rest the loop ``M σ̇ = Y_g ã``, ``dã/dt = −Γ Y_gᵀ σ`` (``Y_g = Y(q0, 0, 0, 0)``, the
    gravity regressor) oscillates at ``ω = sqrt(λ_max(M⁻¹ Y_g Γ Y_gᵀ))``: ``Y_g`` has the same
    size on every arm (gravity times lever arms of order one) but ``M`` scales with the arm,
    so the UR5's ``Γ = 0.5`` gives 33 1/s on the UR5 and 418 1/s on the SO-101, whose step
    size then follows it. ``Γ = min(0.5, 0.5 (ω_max / ω_0.5)²)`` keeps ``ω ≤``
    :data:`ADAPTATION_RATE_MAX`.
    """
    omega2 = float(np.linalg.eigvals(np.linalg.solve(M, GAMMA_D * Y_g @ Y_g.T)).real.max())
    if omega2 <= ADAPTATION_RATE_MAX**2:
        return GAMMA_D, math.sqrt(max(omega2, 0.0))
    return GAMMA_D * ADAPTATION_RATE_MAX**2 / omega2, ADAPTATION_RATE_MAX


HOLD_FRACTION = 0.8
"""q0 is chosen among configurations whose gravity torque is at most this fraction of every
finite URDF effort limit (when any of the samples is)."""


def _hold_ratio(robot: Robot, q: np.ndarray, data: pin.Data) -> float:
    """``max_i |g_i(q)| / τ_max,i`` over the joints with a finite, positive effort limit."""
    limits = np.asarray(robot.model.effortLimit, float)
    bounded = np.isfinite(limits) & (limits > 0)
    if not bounded.any():
        return 0.0
    g = pin.computeGeneralizedGravity(robot.model, data, q)
    return float(np.max(np.abs(g[bounded]) / limits[bounded]))


def _dexterous_q0(robot: Robot, samples: int = 400, seed: int = 0) -> tuple[np.ndarray, float]:
    """``(q0, hold ratio)``: the most dexterous sample that can be held (module docs)."""
    model = robot.model
    lo = np.maximum(model.lowerPositionLimit, -math.pi)
    hi = np.minimum(model.upperPositionLimit, math.pi)
    lo, hi = np.where(np.isfinite(lo), lo, -math.pi), np.where(np.isfinite(hi), hi, math.pi)
    margin = 0.15 * (hi - lo)
    rng = np.random.default_rng(seed)
    data = robot.new_data()
    best_key, best_q, best_hold = None, None, 0.0
    for _ in range(samples):
        q = rng.uniform(lo + margin, hi - margin)
        kin = robot.target_kinematics(q, np.zeros(robot.n), data, jacobian=True)
        score = float(np.linalg.svd(kin.J, compute_uv=False)[-1])
        hold = _hold_ratio(robot, q, data)
        # holdable samples first (most dexterous); else the one closest to holdable
        key = (1, score) if hold <= HOLD_FRACTION else (0, -hold)
        if best_key is None or key > best_key:
            best_key, best_q, best_hold = key, q, hold
    return best_q, best_hold


def _comment(text: str) -> str:
    return "\n".join("# " + line for line in textwrap.wrap(text, 94))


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
    chain = arm_chain(source, target_frame)
    robot = Robot.load(source, chain.frame, locked_joints=chain.locked)
    q0, hold = _dexterous_q0(robot)
    p = robot.target_position(q0)
    away = np.array([p[0], p[1], 0.0])
    away = away / np.linalg.norm(away) if np.linalg.norm(away) > 1e-6 else np.array([1.0, 0, 0])
    direction = away + np.array([0.0, 0.0, 0.6])
    camera = p + CAMERA_DISTANCE * direction / np.linalg.norm(direction)
    M = pin.crba(robot.model, robot.new_data(), q0)
    M = np.triu(M) + np.triu(M, 1).T
    if np.linalg.eigvalsh(M).min() <= 1e-12 * max(1.0, float(np.abs(M).max())):
        light = [robot.joint_names[i] for i in np.flatnonzero(np.diag(M) <= 1e-9 * M.max())]
        raise RobotError(
            f"robot {source!r}: the mass matrix at q0 is singular (joints moving no inertia: "
            f"{', '.join(light) or 'a combination'}); the dynamic loop needs M(q) > 0: give "
            "the links masses or --target-frame another chain"
        )
    K_D, rate = damping_gains(M)
    rule = K_D_RULE
    if rate >= DAMPING_RATE_MAX:
        rule += f", scaled to keep λ_max(M^-1 K_D) <= {DAMPING_RATE_MAX:g} 1/s"
    else:
        rule += f"; λ_max(M^-1 K_D) = {rate:.3g} 1/s"
    try:
        model = BaseParameters(robot)
        regressor = "base"
        why = "                # the identifiable combinations of the inertial parameters"
    except BasisError as exc:
        regressor = "full"
        why = (
            "                # not base: its rank decision is ambiguous on this model\n"
            f"    # ({str(exc).split(': ', 1)[1].split(': rounding')[0]})"
        )
        model = FullInertial(robot)
    zero = np.zeros(robot.n)
    gamma_d, omega = adaptation_gain(M, model.regressor(q0, zero, zero, zero))
    adaptation = f"the adaptation loop at {omega:.3g} 1/s (at most {ADAPTATION_RATE_MAX:g})"
    name = Path(source).stem if source.endswith(".urdf") else source
    lock = "".join(f"\n    - {joint}" for joint in chain.locked)
    if lock:
        lock = f"\n  locked_joints:                 # held at 0 (or lock_configuration){lock}"
    others = [f"{frame} ({count})" for frame, count in chain.candidates if frame != chain.frame]
    chosen = "your choice" if target_frame else "the end of the longest serial chain"
    frames = f"target_frame: {chain.frame}, {chosen} ({len(chain.joints)} joints)."
    if others:
        frames += f" Other end effectors (joints): {', '.join(others[:8])}; vservo init "
        frames += "--target-frame F writes a starter for one of them."
    holding = (
        f"holding it takes at most {hold:.0%} of the URDF effort limits"
        if hold > 0
        else "the URDF gives no effort limits"
    )
    header = (
        f"The indirect adaptive IBVS cascade (camera-only parameterization, {regressor}-parameter "
        "Slotine-Li). q0 is the most dexterous of 400 seeded random configurations "
        f"({holding}); the camera sees the target at q0 from {CAMERA_DISTANCE} m; the "
        f"reference starts at the first image. {frames}"
    )
    return f"""\
# A starter experiment for {name}, written by `vservo init {source}`: edit it freely.
{_comment(header)}
name: {name}_starter
description: >-
  Indirect adaptive IBVS in cascade with Slotine-Li on {name}; eye-to-hand camera, a prior
  camera turned by 30 deg with a 10 % focal error, inertial prior 1.25 x nominal.

robot:
  source: {written_source or source}
  target_frame: {chain.frame}      # the sphere's centre (target_offset: [x, y, z] moves it){lock}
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
    regressor: {regressor}{why}
    K_D: {_fmt(K_D)}   # N m s/rad: {rule}
    gamma_d: {gamma_d:.3g}   # {GAMMA_RULE}: {adaptation}

simulation:
  duration: 20.0
  integrator: adaptive
  record_dt: 0.01
  metrics_window: 5.0
"""
