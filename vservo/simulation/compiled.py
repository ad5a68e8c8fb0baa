"""The ideal cascade's right-hand side through the compiled kernels (the integrators' hot path).

For a :class:`~vservo.simulation.runner.CascadeRunner` (no realism option) whose kinematic loop is
the built-in :class:`~vservo.controllers.indirect_ibvs.IndirectAdaptiveIBVS` with its standard
options, with the law (7) camera (fixed in the world, or on a robot frame with camera-only
IBVS) and a :class:`~vservo.model.reference.SumOfSines` reference, one evaluation
``ẋ = f(t, x)`` makes a few calls instead of some forty:

1. Pinocchio: the plant's forward kinematics, which leave the target's position and its parent
   joint's motion in ``data`` (for camera-only IBVS on the plant itself, with its J and J̇ in
   the same pass); for a camera on the arm, the target relative to the camera's frame with
   its kernel (``Robot._relative_kinematics``);
2. ``_kernels.cascade_kinematic``: the target's velocity (read from views of ``data``, as
   Pinocchio's ``getFrameVelocity`` computes it, to the bit; given, for a camera on the arm),
   the features and area rate, the reference, the kinematic regressor tensors (the paper 3R
   closed form in C; other parameterizations pass the tensors their ``tensors`` computes) and
   the indirect loop with its closed-form u̇, written into ẋ;
3. the dynamic loop: the built-in Slotine-Li as its kernel step
   (:meth:`~vservo.controllers.slotine_li.SlotineLiAdaptive.kernel_step`: one kernel for the
   paper 3R, two Pinocchio regressor calls and one kernel otherwise), any other its
   ``compute``;
4. Pinocchio: the plant's ABA.

The calls are bound once per runner (:meth:`CompiledRHS.__init__`), so an evaluation pays no
attribute look-ups or argument packing beyond them.

It computes the same equations as the runner's Python evaluation
(``CascadeRunner._evaluate_full``), to rounding; ``tests/test_compiled.py`` holds them to 1e-9.
Anything else (a plugin loop, an option outside the kernel, any sensing, actuation or
sampled-data option) uses the Python evaluation, unchanged. A state where the kernel reports a
singular Ĵ* or a target not in front of the camera is re-evaluated by the Python path, which
raises the stop with its usual reason.
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

import numpy as np
import pinocchio as pin

from vservo.controllers.base import DynamicInput, VelocityReference
from vservo.kernels import compiled as kernels
from vservo.model.camera import WORLD_FRAME, Camera
from vservo.model.kinematic_regressors import Paper3R
from vservo.model.reference import SumOfSines
from vservo.model.robot import TargetKinematics
from vservo.simulation.recording import Progress, Recorder

__all__ = ["CompiledRHS", "CompiledRecorder"]


def _data_views(model: pin.Model, data: pin.Data, fid: int, q0: np.ndarray):
    """Views of ``data`` that the kernel reads each evaluation (no call to fetch them): the
    translation of ``data.oMf[fid]`` and, for the frame's parent joint j, the memory of
    ``data.oMi[j].rotation`` (column-major, as a C-ordered transpose) and ``data.v[j]``; None
    if these bindings return copies (checked: after two passes each view must follow)."""
    joint = model.frames[fid].parentJoint
    views = (data.oMf[fid].translation, data.oMi[joint].rotation.T, data.v[joint].vector)

    def fresh():
        return (data.oMf[fid].translation, data.oMi[joint].rotation.T, data.v[joint].vector)

    for k, q in enumerate((q0, q0 + 0.5)):
        pin.forwardKinematics(model, data, q, np.full(model.nv, 0.3 + k))
        pin.updateFramePlacement(model, data, fid)
        if not all(np.array_equal(a, b) for a, b in zip(views, fresh(), strict=True)):
            return None
    return views


class CompiledRHS:
    """``ẋ = f(t, x)`` of an eligible runner through the kernels (module docs).

    Build it with :meth:`for_runner`, which returns None for a runner it cannot serve. Its
    :attr:`rhs` (the integrators' hot path) and :attr:`check` are bound at construction.
    """

    def __init__(
        self,
        runner: Any,
        views: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        frame_id: int | None = None,
    ) -> None:
        kin = runner.kinematic
        cam = runner.camera
        self.runner = runner
        n = self.n = runner.plant.n
        self.n_perp, self.n_z = kin.regressor_.n_perp, kin.regressor_.n_z
        self.m = self.n_perp + self.n_z
        self.cam = np.array([*cam._r, *cam._c, *cam._f])  # R, centre, fα, O (Camera.measure)
        bounds = cam.image_bounds
        self.bounds = np.zeros(0) if bounds is None else np.ascontiguousarray(bounds, float).ravel()
        self.beta = float(runner.beta)
        self.terms = np.ascontiguousarray(runner.reference._terms_array)
        self.offset = np.ascontiguousarray(runner.reference.offset, float)
        self.paper_sign = kin.regressor_._sign if type(kin.regressor_) is Paper3R else 0.0
        self.none = np.zeros(0)  # a tensor argument the kernel does not read
        # CameraOnly's J and J̇ on the plant itself: one Pinocchio pass gives them with p and ṗ
        # (the nominal robot is the plant)
        self.shared_pass = kin.camera_only_ and kin.regressor_.robot is runner.plant
        self.sk, self.sd = runner._sk, runner._sd
        self.model, self.data = runner.plant.model, runner._data
        self.fid = runner.plant.target_frame_id
        self.frame_id = frame_id  # the robot frame the camera rides, or None (the world)
        self.p_dot = np.empty(3)  # the target's velocity
        if frame_id is None:  # p a view of data, ṗ computed by the kernel from its views
            self.position, rotation, motion = views
            arm = np.array(self.model.frames[self.fid].placement.translation)
        else:  # p and ṗ relative to the camera's frame, written before each kernel call
            self.position = np.empty(3)
            rotation = motion = arm = self.none
        self.size = runner.initial_state().size
        self.out = out = np.empty(5 * n + 17 + self.m)
        # views of the kernel's outputs the dynamic side reads: u, u̇, and σ, (v + u)/2,
        # (v − u)/2 for the Slotine-Li kernels
        self.u, self.u_dot = out[:n], out[n : 2 * n]
        at = 2 * n + 17 + self.m
        self.sigma = out[at : at + n]
        self.tau = np.empty(n)
        dyn = runner.dynamic
        # the dynamic loop's compiled twin, bound to the views the kinematic kernel writes
        # (σ and (v ± u)/2 included), or None: then its compute runs
        halves = (out[at + n : at + 2 * n], out[at + 2 * n :])
        self.dynamic_step = dyn.kernel_step(
            self.u, self.u_dot, self.sigma, *halves, self.tau, fill=False
        )
        self.kernel = functools.partial(
            kernels.cascade_kinematic,
            self.cam,
            self.beta,
            self.terms,
            self.offset,
            kin.kernel_par_,
            kin.gamma_,
            out,
            n,
            self.n_perp,
            self.n_z,
            kin.kernel_flags_,
            self.paper_sign,
            rotation,
            motion,
            arm,
            self.p_dot,
        )
        self._kinematic = self._bind_kinematic()
        self.rhs = self._bind_rhs()
        """``ẋ = f(t, x)`` alone (the integrators' hot path: no diagnostics)."""

    @classmethod
    def for_runner(cls, runner: Any) -> CompiledRHS | None:
        """The compiled right-hand side of ``runner``, or None when it does not apply."""
        kin = runner.kinematic
        eligible = (
            kernels is not None
            and runner.own_evaluation
            and not runner.realistic
            and kin.offers_cascade_kernel()
            and type(runner.camera) is Camera
            and (runner.camera.frame == WORLD_FRAME or kin.camera_only_)
            and type(runner.reference) is SumOfSines
        )
        if not eligible:
            return None
        plant = runner.plant
        if runner.camera.frame != WORLD_FRAME:  # a camera on the arm: r, ṙ in its frame
            frame_id = runner.sensor.frame_id
            if plant._relative_views(runner._data, frame_id) is not None:
                return cls(runner, None, frame_id)
            views = None
        else:
            views = _data_views(plant.model, runner._data, plant.target_frame_id, runner.q0)
        if views is None:  # a Pinocchio whose bindings copy: the Python path, same results
            warnings.warn(
                f"pinocchio {pin.__version__} returns frame placements as copies: the compiled "
                "right-hand side is off (the Python evaluation runs, slower, same results)",
                RuntimeWarning,
                stacklevel=2,
            )
            return None
        return cls(runner, views)

    def _bind_kinematic(self):
        """``kinematic(t, x) → (x, ẋ, kernel result, ṗ)``: the plant's target kinematics and
        the kernel's kinematic side, for this runner's tensors. ẋ is fresh, with its joint
        position and kinematic state rates filled; the kernel's result is ``(status, ratio,
        proj_perp, proj_z, camera angle [rad])`` (status 0 ok, 1 singular Ĵ*, 2 not in front of
        the camera), its outputs in :attr:`out`, the target's position in :attr:`position` (a
        view of ``data``, given by :meth:`for_runner`) and ṗ (written by the kernel) in
        :attr:`p_dot`."""
        n, model, data, fid, none = self.n, self.model, self.data, self.fid, self.none
        kernel, position, size, sk = self.kernel, self.position, self.size, self.sk
        fk, place, p_dot = pin.forwardKinematics, pin.updateFramePlacement, self.p_dot
        contiguous, empty = np.ascontiguousarray, np.empty
        kin = self.runner.kinematic
        if self.frame_id is not None:
            return self._bind_mounted()
        if self.shared_pass:  # one pass for J and J̇ on the plant, which leaves p in data
            jacobians = self.runner.plant.target_jacobians

            def tensors(q, v):
                J, J_dot = jacobians(q, v, data)
                return J, none, J_dot

        elif self.paper_sign:  # the paper 3R's tensors are computed in the kernel

            def tensors(q, v):
                fk(model, data, q, v)
                place(model, data, fid)
                return ()

        elif kin.camera_only_:  # the nominal robot's own J and J̇
            nominal = kin.regressor_.jacobians

            def tensors(q, v):
                fk(model, data, q, v)
                place(model, data, fid)
                J, J_dot = nominal(q, v)
                return contiguous(J), none, contiguous(J_dot)

        else:  # the kernel reads raw C-ordered buffers
            regressor = kin.regressor_.tensors

            def tensors(q, v):
                fk(model, data, q, v)
                place(model, data, fid)
                return tuple(contiguous(b, dtype=float) for b in regressor(q, v))

        def kinematic(t, x):
            x = contiguous(x, dtype=float)  # the kernels read raw float64 buffers
            q, v = x[:n], x[n : 2 * n]
            B = tensors(q, v)
            x_dot = empty(size)
            return x, x_dot, kernel(t, x[sk], q, v, position, x_dot, *B), p_dot

        return kinematic

    def _bind_mounted(self):
        """:meth:`_bind_kinematic` for a camera on a robot frame (camera-only IBVS): the
        plant's target relative to that frame (``Robot._relative_kinematics``, its kernel),
        into :attr:`position` and :attr:`p_dot`, with its J and J̇ there when the nominal
        robot is the plant, else the regressor's own."""
        n, none, size, sk = self.n, self.none, self.size, self.sk
        kernel, position, p_dot, data = self.kernel, self.position, self.p_dot, self.data
        relative, cam_fid = self.runner.plant._relative_kinematics, self.frame_id
        contiguous, empty = np.ascontiguousarray, np.empty
        jacobians = self.runner.kinematic.regressor_.jacobians
        shared = self.shared_pass

        def kinematic(t, x):
            x = contiguous(x, dtype=float)  # the kernels read raw float64 buffers
            q, v = x[:n], x[n : 2 * n]
            rel = relative(q, v, data, cam_fid, shared, shared)
            position[:] = rel.p
            p_dot[:] = rel.p_dot
            J, J_dot = (rel.J, rel.J_dot) if shared else jacobians(q, v)
            x_dot = empty(size)
            result = kernel(t, x[sk], q, v, position, x_dot, contiguous(J), none, contiguous(J_dot))
            return x, x_dot, result, p_dot

        return kinematic

    def _bind_rhs(self):
        """:attr:`rhs`, bound for this runner's dynamic loop."""
        kinematic, fallback = self._kinematic, self.runner._evaluate_full
        step = self.dynamic_step
        if step is None:  # any other dynamic loop: its compute

            def rhs(t, x):
                x, x_dot, result, _ = kinematic(t, x)
                if result[0]:  # singular Ĵ* or target not in view: the Python path stops
                    return fallback(t, x)[0]
                self._dynamic(t, x, self.out.copy(), x_dot)  # compute may keep u, u̇ views
                return x_dot

            return rhs
        n, sd, model, data, tau, aba = self.n, self.sd, self.model, self.data, self.tau, pin.aba

        def rhs(t, x):
            x, x_dot, result, _ = kinematic(t, x)
            if result[0]:  # singular Ĵ* or target not in view: the Python path stops
                return fallback(t, x)[0]
            q, v = x[:n], x[n : 2 * n]
            step(q, v, x[sd], x_dot[sd])
            x_dot[n : 2 * n] = aba(model, data, q, v, tau)
            return x_dot

        return rhs

    def _dynamic(self, t: float, x: np.ndarray, out: np.ndarray, x_dot: np.ndarray):
        """The dynamic loop's ``compute`` on the kernel's ``(u, u̇)`` and the plant's ABA, their
        rates into ``x_dot``: ``(τ, ddiag)``."""
        n = self.n
        q, v = x[:n], x[n : 2 * n]
        inp = DynamicInput(q, v, out[:n], out[n : 2 * n])
        tau, xd_dot, ddiag = self.runner.dynamic.compute(t, x[self.sd], inp)
        x_dot[n : 2 * n] = pin.aba(self.model, self.data, q, v, tau)
        x_dot[self.sd] = xd_dot
        return tau, ddiag

    def recorder(
        self, n_samples: int, duration: float, progress: Progress | None
    ) -> CompiledRecorder | None:
        """The recorder of a run through this right-hand side (:class:`CompiledRecorder`), or
        None when its dynamic loop has no kernel step (the runner's ``signals`` then record)."""
        if self.dynamic_step is None:
            return None
        return CompiledRecorder(self, n_samples, duration, progress)

    def check(self, t: float, x: np.ndarray) -> None:
        """The runner's per-step check (``CascadeRunner._check``: a finite state, the target
        imaged), one kernel call after the target's placement; a state the kernel does not
        clearly pass goes to the Python check, which raises the stop with its reason."""
        x = np.ascontiguousarray(x, dtype=float)
        q = x[: self.n]
        if self.frame_id is None:
            pin.forwardKinematics(self.model, self.data, q)
            pin.updateFramePlacement(self.model, self.data, self.fid)
            position = self.position
        else:  # the target in the camera's frame
            zero = np.zeros(self.n)
            position = self.runner.plant._relative_kinematics(
                q, zero, self.data, self.frame_id, False, False
            ).p
        if not kernels.in_view(x, position, self.cam, self.bounds):
            self.runner._check(t, x)

    def evaluate(self, t: float, x: np.ndarray):
        """``(ẋ, (kin, p_v, p_d, ref, τ, kdiag, ddiag))`` at ``(t, x)``, as
        ``CascadeRunner._evaluate`` returns them (the signals are recorded from these)."""
        x, x_dot, (status, ratio, proj_perp, proj_z, angle), p_dot = self._kinematic(t, x)
        if status:  # singular Ĵ* or target not in view: the Python path raises the stop
            return self.runner._evaluate_full(t, x)[:2]
        n = self.n
        if self.dynamic_step is None:
            out = self.out.copy()
            tau, ddiag = self._dynamic(t, x, out, x_dot)
        else:  # SlotineLiAdaptive.compute's diagnostics: σ
            q, v = x[:n], x[n : 2 * n]
            self.dynamic_step(q, v, x[self.sd], x_dot[self.sd])
            x_dot[n : 2 * n] = pin.aba(self.model, self.data, q, v, self.tau)
            tau, out = self.tau.copy(), self.out.copy()
            ddiag = {"sigma": out[2 * n + 17 + self.m : 3 * n + 17 + self.m]}
        ref = VelocityReference(out[:n], out[n : 2 * n])
        p = self.position.copy()
        target = TargetKinematics(x[:n], x[n : 2 * n], p, p_dot.copy(), None, None, self.data)
        at = 2 * n + 2 + self.m  # e_o, then p_v and ȧ, then p_d
        kdiag = {
            "e_o": out[at : at + 2],
            "jacobian_ratio": ratio,
            "projection_perp": proj_perp,
            "projection_z": proj_z,
        }
        if self.runner.kinematic.structure_ is not None:
            kdiag["camera_angle"] = np.degrees(angle)
        return x_dot, (target, out[at + 2 : at + 5], out[at + 6 : at + 9], ref, tau, kdiag, ddiag)


class CompiledRecorder(Recorder):
    """The signals of a compiled run, recorded from the kernels' own buffers.

    Each output row is one kinematic kernel call and one Slotine-Li kernel step (no ABA: no
    signal reads q̈), written as five packed rows: the state x, the kernel's outputs (u, u̇, ê_o,
    the features p_v and p_d, σ), τ, the target's position p, and the scalars (t, the
    Jacobian ratio, both projection factors, the camera angle, e_xy, e_a). Each recorded signal
    is a column view of one of them, named and ordered as the runner's ``signals`` records it,
    with the same values bit for bit (``tests/test_compiled.py``). A state the kernel flags
    (singular Ĵ*, target not in front of the camera) is recorded through the runner's
    ``signals``, which raises the stop with its reason.
    """

    def __init__(
        self, rhs: CompiledRHS, n_samples: int, duration: float, progress: Progress | None
    ) -> None:
        runner, n = rhs.runner, rhs.n
        self._rhs = rhs
        self._x = x = np.full((n_samples, rhs.size), np.nan)
        self._out = out = np.full((n_samples, rhs.out.size), np.nan)
        self._tau = tau = np.full((n_samples, n), np.nan)
        self._p = p = np.full((n_samples, 3), np.nan)
        self._scalars = sc = np.full((n_samples, 8), np.nan)
        self._at = at = 2 * n + 2 + rhs.m  # e_o, then p_v and ȧ, then p_d (CompiledRHS.evaluate)
        sigma = 2 * n + 17 + rhs.m
        self._angle = runner.kinematic.structure_ is not None
        buffers = {"t": sc[:, 0], "q": x[:, :n], "v": x[:, n : 2 * n], "p": p}
        buffers.update(p_v=out[:, at + 2 : at + 5], p_d=out[:, at + 6 : at + 9])
        buffers.update(e_xy=sc[:, 5:7], e_a=sc[:, 7])
        buffers.update(u=out[:, :n], u_dot=out[:, n : 2 * n], tau=tau)
        for name, sl in runner.state_slices.items():
            buffers[name] = x[:, sl]
        buffers.update(e_o=out[:, at : at + 2], jacobian_ratio=sc[:, 1])
        buffers.update(projection_perp=sc[:, 2], projection_z=sc[:, 3])
        if self._angle:
            buffers["camera_angle"] = sc[:, 4]
        buffers["sigma"] = out[:, sigma : sigma + n]
        super().__init__(n_samples, duration, progress, buffers)

    def sample(self, t: float, x: np.ndarray) -> None:
        """Record the row at ``(t, x)`` [s, state]; report progress."""
        rhs = self._rhs
        x, x_dot, (status, ratio, proj_perp, proj_z, angle), _ = rhs._kinematic(t, x)
        if status:  # the runner's evaluation raises the stop (or records the row)
            self.add(t, rhs.runner.signals(t, x))
            return
        n, sd = rhs.n, rhs.sd
        rhs.dynamic_step(x[:n], x[n : 2 * n], x[sd], x_dot[sd])
        k, out, at = self.count, rhs.out, self._at
        self._x[k] = x
        self._out[k] = out
        self._tau[k] = rhs.tau
        self._p[k] = rhs.position
        self._scalars[k] = (
            t,
            ratio,
            proj_perp,
            proj_z,
            np.degrees(angle) if self._angle else np.nan,
            out[at + 2] - out[at + 6],
            out[at + 3] - out[at + 7],
            out[at + 4] - out[at + 8],
        )
        self.count = k + 1
        if self.progress is not None:
            self.progress(t, self.duration)
