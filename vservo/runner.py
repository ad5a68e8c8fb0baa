"""The cascade runner: camera → kinematic loop → dynamic loop → plant, integrated in time.

The runner owns the flat state

    x = [q (n), v (n), kinematic-loop blocks..., dynamic-loop blocks...]

and its derivative (Drake-style: controllers declare state, the simulator owns it)

    ẋ = [v,  ABA_plant(q, v, τ),  ẋ_kinematic,  ẋ_dynamic]

where at each evaluation the **plant** robot gives the true target position and velocity,
the camera turns them into measured features ``[x_c, y_c, a_c]`` and ``ȧ_c``, the reference
gives ``p_d, ṗ_d, p̈_d``, the kinematic loop returns ``(u, u̇)``, the dynamic loop ``τ``.
Controllers are configured against the **nominal** robot (what they believe), never the plant.

Signals are recorded at output times only (after the integrator accepted a step), and the
run stops early, keeping everything recorded, when the state is non-finite, the target is
behind the camera or outside the image, or a controller raises
:class:`~vservo.controllers.base.StopSimulation` (e.g. a singular Ĵ*).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from vservo.camera import Camera, CameraError, SphereTarget
from vservo.compiled import CompiledRHS
from vservo.controllers.base import (
    ControllerContext,
    DynamicController,
    DynamicInput,
    KinematicController,
    KinematicInput,
    ParameterError,
    PointInput,
    StopSimulation,
)
from vservo.integrators import IntegrationStats, Integrator
from vservo.metrics import DEFAULT_WINDOW, summarize
from vservo.provenance import provenance
from vservo.reference import SumOfSines
from vservo.results import Result
from vservo.robot import Robot
from vservo.scene import PointScene

__all__ = ["CascadeRunner", "Recorder", "record_times"]

Progress = Callable[[float, float], None]
RESERVED = ("t", "q", "v", "p", "p_v", "p_d", "e_xy", "e_a", "u", "u_dot", "tau")
RESERVED_POINTS = ("t", "q", "v", "s", "s_d", "e_s", "u", "u_dot", "tau")


class RunStop:
    """Context manager that ends a run early and keeps why: a controller's or the runner's
    :class:`~vservo.controllers.base.StopSimulation`, Ctrl-C (``"interrupted"``), or a
    numerical failure. Anything else (a programming error) propagates."""

    def __init__(self) -> None:
        self.reason: str | None = None

    def __enter__(self) -> RunStop:
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        if kind is None:
            return False
        if issubclass(kind, StopSimulation):
            self.reason = exc.reason
        elif issubclass(kind, KeyboardInterrupt):
            self.reason = "interrupted"
        elif issubclass(kind, ArithmeticError | np.linalg.LinAlgError):
            self.reason = f"numerical failure: {kind.__name__}: {exc}"
        else:
            return False
        return True


class Recorder:
    """Signals at the output times, one row per call, into buffers allocated at the first row
    (every run records through one: the continuous run its evaluations, the sampled run its
    held controller values)."""

    def __init__(self, n_samples: int, duration: float, progress: Progress | None) -> None:
        self.n_samples = n_samples
        self.duration = duration
        self.progress = progress
        self.buffers: dict[str, np.ndarray] = {}
        self.count = 0

    def add(self, t: float, row: dict[str, Any]) -> None:
        """Record ``row`` (name → value) at time ``t`` [s]; report progress."""
        buffers = self.buffers
        if not buffers:
            for name, value in row.items():
                arr = np.asarray(value, float)
                buffers[name] = np.full((self.n_samples, *arr.shape), np.nan)
        for name, value in row.items():
            buffers[name][self.count] = value
        self.count += 1
        if self.progress is not None:
            self.progress(t, self.duration)


def record_times(duration: float, record_dt: float) -> np.ndarray:
    """The output times ``k · record_dt`` up to ``duration`` [s] (both validated > 0)."""
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 s, got {duration}")
    if not (np.isfinite(record_dt) and record_dt > 0):
        raise ValueError(f"record_dt must be > 0 s, got {record_dt}")
    return np.arange(int(np.floor(duration / record_dt + 1e-9)) + 1) * record_dt


class CascadeRunner:
    """Wire and integrate a kinematic loop and a dynamic loop around a plant.

    Parameters
    ----------
    plant : Robot
        The true robot (its ABA integrates the motion, its FK places the target).
    camera : Camera
        The true camera.
    target : SphereTarget
        The true sphere (gives β).
    reference : callable
        ``t ↦ (p_d, ṗ_d, p̈_d)``, e.g. :class:`~vservo.reference.SumOfSines`.
    kinematic, dynamic : KinematicController, DynamicController
        Unconfigured controllers; the runner configures them against ``nominal``.
    q0, v0 : array_like
        Initial joint positions [rad] and velocities [rad/s] (default zero).
    nominal : Robot, optional
        The model the controllers believe; default the plant (kinematics known).
    """

    def __init__(
        self,
        plant: Robot,
        camera: Camera,
        target: SphereTarget,
        reference: SumOfSines,
        kinematic: KinematicController,
        dynamic: DynamicController,
        q0,
        v0=None,
        nominal: Robot | None = None,
        scene: PointScene | None = None,
    ) -> None:
        self.plant = plant
        self.nominal = nominal or plant
        if self.nominal.n != plant.n:
            raise ValueError(
                f"nominal robot has {self.nominal.n} joints, the plant {plant.n}: they must match"
            )
        self.scene = scene
        wanted = "sphere" if scene is None else "points"
        if kinematic.features != wanted:
            raise ValueError(
                f"kinematic loop {type(kinematic).__name__} consumes {kinematic.features} "
                f"features but the target gives {wanted}"
            )
        self.camera = camera
        self.beta = None if scene is not None else target.beta_for(camera)
        self.reference = reference
        self.kinematic = kinematic
        self.dynamic = dynamic
        n = plant.n
        self.q0 = np.asarray(q0, float).reshape(-1)
        self.v0 = np.zeros(n) if v0 is None else np.asarray(v0, float).reshape(-1)
        if self.q0.shape != (n,) or self.v0.shape != (n,):
            raise ValueError(
                f"initial q and v need {n} entries each, got {self.q0.size} and {self.v0.size}"
            )
        self._data = plant.new_data()
        if scene is None:
            kin0 = plant.target_kinematics(self.q0, self.v0, self._data)
            reason = camera.visibility(kin0.p)
            if reason is not None:
                raise ValueError(f"initial configuration: {reason}")
            p_v0, _ = camera.measure(kin0.p, kin0.p_dot, self.beta)
            ctx = ControllerContext(self.nominal, initial_features=p_v0)
        else:
            reason = scene.visibility(self.q0, self._data)
            if reason is not None:
                raise ValueError(f"initial configuration: {reason}")
            s0 = scene.measure(self.q0, self.v0, self._data).s
            ctx = ControllerContext(
                self.nominal, initial_features=s0, scene=scene.on(self.nominal), q0=self.q0
            )
        for ctrl in (kinematic, dynamic):
            try:
                ctrl.configure(ctx)
            except ParameterError as exc:
                exc.loop = ctrl.loop
                raise
        self._layout(n)
        self._check_diagnostic_names()
        self._compiled = CompiledRHS.for_runner(self)

    def _check_diagnostic_names(self) -> None:
        """Diagnostic names clashing with signals or across loops: an error now, not mid-run."""
        x0 = self.initial_state()
        q, v = x0[self._sq], x0[self._sv]
        try:  # the loops alone, at t = 0 (a subclass's measurement may not be set up yet)
            with np.errstate(all="ignore"):
                if self.scene is None:
                    kin = self.plant.target_kinematics(q, v, self._data)
                    p_v, a_dot = self.camera.measure(kin.p, kin.p_dot, self.beta)
                else:
                    p_v, a_dot = self.scene.measure(q, v, self._data).s, None
                *_, kdiag, ddiag = self._loops(0.0, q, v, p_v, a_dot, x0[self._sk], x0[self._sd])
        except (StopSimulation, CameraError):
            return  # e.g. a singular initial estimate: run() reports it at t = 0
        used = set(self._reserved()) | set(self.state_slices)
        for diag in (kdiag, ddiag):
            for name in diag:
                if name in used:
                    raise ValueError(f"diagnostic {name!r} clashes with a recorded signal")
                used.add(name)

    def _reserved(self) -> tuple[str, ...]:
        """The names of the runner's own signals (sphere or image points)."""
        return RESERVED if self.scene is None else RESERVED_POINTS

    def _layout(self, n: int) -> None:
        names = list(self._reserved())
        slices: dict[str, slice] = {}
        offset = 2 * n
        for ctrl in (self.kinematic, self.dynamic):
            start = offset
            for block in ctrl.state_blocks():
                if block.name in names:
                    raise ValueError(
                        f"{type(ctrl).__name__}: state block name {block.name!r} is already "
                        f"used; reserved/used names: {', '.join(names)}"
                    )
                names.append(block.name)
                slices[block.name] = slice(offset, offset + block.size)
                offset += block.size
            if ctrl is self.kinematic:
                self._sk = slice(start, offset)
            else:
                self._sd = slice(start, offset)
        self._sq, self._sv = slice(0, n), slice(n, 2 * n)
        self.state_slices = slices
        self.state_size = offset

    def initial_state(self) -> np.ndarray:
        """The flat initial state ``[q0, v0, controller blocks...]``."""
        return np.concatenate(
            [self.q0, self.v0, self.kinematic.initial_state(), self.dynamic.initial_state()]
        )

    # ------------------------------------------------------------------ evaluation
    def _measure(self, q: np.ndarray, v: np.ndarray):
        """``(features, ȧ_c or None, target kinematics or None)`` of the plant at ``(q, v)``:
        the sphere's ``[x, y, a]`` and area rate, or the image points' ``s``."""
        if self.scene is not None:
            return self.scene.measure(q, v, self._data).s, None, None
        kin = self.plant.target_kinematics(q, v, self._data)
        p_v, a_dot = self._features(kin.p, kin.p_dot)
        return p_v, a_dot, kin

    def _features(self, p: np.ndarray, p_dot: np.ndarray) -> tuple[np.ndarray, float]:
        """Features ``[x, y, a]`` and area rate of the target at ``p`` (law 7 here; the
        realistic runner may use the exact projection)."""
        return self.camera.measure(p, p_dot, self.beta)

    def _actuate(self, tau: np.ndarray) -> np.ndarray:
        """The torque the plant receives for a command (here: the command itself)."""
        return tau

    def _plant_accel(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``q̈`` of the plant under ``tau`` (ABA; the realistic runner adds friction)."""
        return self.plant.forward_dynamics(q, v, tau, self._data)

    def _loops(self, t, q, v, p_v, a_dot, xk, xd):
        """The cascade's one evaluation, shared by every runner and mode: the reference, the
        kinematic loop on the features, the dynamic loop on its reference.

        Returns ``(ref, tau_cmd, xk_dot, xd_dot, p_d, kdiag, ddiag)``.
        """
        ref, xk_dot, p_d, kdiag = self.kinematic_step(t, q, v, p_v, a_dot, xk)
        tau, xd_dot, ddiag = self.dynamic_step(t, q, v, ref, xd)
        return ref, tau, xk_dot, xd_dot, p_d, kdiag, ddiag

    def kinematic_step(self, t, q, v, p_v, a_dot, xk):
        """The kinematic loop at time ``t`` [s] on joints ``q, v`` and features ``p_v``
        ``[x, y, a]`` (area rate ``a_dot``), state ``xk``: ``(ref, ẋ_k, p_d, diagnostics)``."""
        p_d, p_d_dot, p_d_ddot = self.reference(t)
        if self.scene is not None:
            kin_in = PointInput(q, v, p_v, p_d, p_d_dot, p_d_ddot)
        else:
            kin_in = KinematicInput(q, v, p_v[:2], float(p_v[2]), a_dot, p_d, p_d_dot, p_d_ddot)
        ref, xk_dot, kdiag = self.kinematic.compute(t, xk, kin_in)
        return ref, xk_dot, p_d, kdiag

    def dynamic_step(self, t, q, v, ref, xd):
        """The dynamic loop at ``t`` on ``q, v`` and the reference ``ref = (u, u̇)``, state
        ``xd``: ``(τ [N·m], ẋ_d, diagnostics)``."""
        return self.dynamic.compute(t, xd, DynamicInput(q, v, ref.u, ref.u_dot))

    def feature_jacobian(self, t, q, v, p_v, xk) -> np.ndarray | None:
        """The kinematic loop's estimate ``Ĵ*`` (3×n) at ``(q, p_v)`` with state ``xk``, or
        None when the loop has no model (:meth:`KinematicController.feature_jacobian`)."""
        p_d, p_d_dot, p_d_ddot = self.reference(t)
        kin_in = KinematicInput(q, v, p_v[:2], float(p_v[2]), 0.0, p_d, p_d_dot, p_d_ddot)
        return self.kinematic.feature_jacobian(t, xk, kin_in)

    def _evaluate_full(self, t: float, x: np.ndarray):
        """``(ẋ, (kin, p_v, p_d, ref, τ applied, kdiag, ddiag), τ commanded)`` at ``(t, x)``."""
        q, v = x[self._sq], x[self._sv]
        try:
            p_v, a_dot, kin = self._measure(q, v)
        except CameraError as exc:
            if not np.all(np.isfinite(x)):
                raise StopSimulation(f"non-finite state at t = {t:.4f} s") from None
            raise StopSimulation(f"{exc} at t = {t:.4f} s") from None
        ref, tau_cmd, xk_dot, xd_dot, p_d, kdiag, ddiag = self._loops(
            t, q, v, p_v, a_dot, x[self._sk], x[self._sd]
        )
        tau = self._actuate(tau_cmd)
        x_dot = np.empty(self.state_size)
        x_dot[self._sq] = v
        x_dot[self._sv] = self._plant_accel(q, v, tau)
        x_dot[self._sk] = xk_dot
        x_dot[self._sd] = xd_dot
        return x_dot, (kin, p_v, p_d, ref, tau, kdiag, ddiag), tau_cmd

    def _evaluate(self, t: float, x: np.ndarray):
        """``(ẋ, parts)``: through the compiled kernels when they serve this cascade
        (:mod:`vservo.compiled`; the same equations), else the Python evaluation."""
        if self._compiled is not None:
            return self._compiled.evaluate(t, x)
        x_dot, parts, _ = self._evaluate_full(t, x)
        return x_dot, parts

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """Closed-loop derivative ``ẋ = f(t, x)`` (the integrators' hot path)."""
        if self._compiled is not None:
            return self._compiled.rhs(t, x)
        return self._evaluate_full(t, x)[0]

    def signals(self, t: float, x: np.ndarray) -> dict[str, Any]:
        """All named signals at ``(t, x)``: what the runner records."""
        _, (kin, p_v, p_d, ref, tau, kdiag, ddiag) = self._evaluate(t, x)
        out: dict[str, Any] = {"t": t, "q": x[self._sq], "v": x[self._sv]}
        if self.scene is None:
            out.update(p=kin.p, p_v=p_v, p_d=p_d, e_xy=p_v[:2] - p_d[:2], e_a=p_v[2] - p_d[2])
        else:
            out.update(s=p_v, s_d=p_d, e_s=p_v - p_d)
        out.update(u=ref.u, u_dot=ref.u_dot, tau=tau)
        for name, sl in self.state_slices.items():
            out[name] = x[sl]
        for diag in (kdiag, ddiag):
            for name, value in diag.items():
                if name in out:
                    raise ValueError(f"diagnostic {name!r} clashes with a recorded signal")
                out[name] = value
        return out

    def _check(self, t: float, x: np.ndarray) -> None:
        if not np.all(np.isfinite(x)):
            raise StopSimulation(f"non-finite state at t = {t:.4f} s")
        if self.scene is not None:
            reason = self.scene.visibility(x[self._sq], self._data)
        else:
            p = self.plant.target_kinematics(x[self._sq], x[self._sv], self._data).p
            reason = self.camera.visibility(p)
        if reason is not None:
            raise StopSimulation(f"{reason} at t = {t:.4f} s")

    def true_parameters(self) -> dict[str, list[float]]:
        """True values of the controllers' estimated state blocks (for reporting only)."""
        out = {}
        for ctrl in (self.kinematic, self.dynamic):
            try:
                truth = self.camera if self.scene is None else self.scene
                values = ctrl.true_state(self.plant, truth, self.beta)
            except ValueError:  # no true value in this model (e.g. a camera outside the
                continue  # parameterization's form): report none rather than lose the run
            for name, value in values.items():
                out[name] = np.asarray(value, float).tolist()
        return out

    # ------------------------------------------------------------------ run
    def run(
        self,
        duration: float,
        integrator: Integrator,
        record_dt: float = 0.01,
        progress: Progress | None = None,
        window: float = DEFAULT_WINDOW,
    ) -> Result:
        """Integrate from t = 0 to ``duration`` [s] and record every ``record_dt`` [s].

        Returns a :class:`~vservo.results.Result` also when the run stops early (its
        ``stop_reason`` says why) or is interrupted with Ctrl-C (``"interrupted"``).
        """
        sample_times = record_times(duration, record_dt)
        recorder = Recorder(len(sample_times), duration, progress)

        def on_sample(t: float, x: np.ndarray) -> None:
            recorder.add(t, self.signals(t, x))

        stats = IntegrationStats()
        start = time.perf_counter()
        with RunStop() as stop, np.errstate(all="ignore"):  # non-finite values are reported
            integrator.integrate(
                self.rhs if self._compiled is None else self._compiled.rhs,
                0.0,
                self.initial_state(),
                duration,
                sample_times,
                on_sample,
                self._check,
                stats,
            )
        return self._finish(
            recorder,
            stop.reason,
            time.perf_counter() - start,
            stats,
            window,
            duration=duration,
            record_dt=record_dt,
            integrator=integrator.describe(),
        )

    def _finish(self, recorder, stop_reason, wall, stats, window, **facts) -> Result:
        """The Result of a run: the recorded rows, summary metrics and run facts."""
        signals = {name: buf[: recorder.count] for name, buf in recorder.buffers.items()}
        if not signals:
            signals = {"t": np.zeros(0)}
        summary = summarize(signals, stop_reason, window)
        summary.update(
            stop_reason=stop_reason,
            wall_time=wall,
            steps=stats.steps,
            rejected_steps=stats.rejected,
            rhs_evaluations=stats.evaluations,
            **facts,
            true_parameters=self.true_parameters(),
            provenance=provenance(),
        )
        summary["effort_limits"] = np.asarray(self.plant.model.effortLimit, float).tolist()
        if "peak_tau" in summary:
            summary["over_effort_limit"] = self._over_effort(summary["peak_tau"])
        return Result(signals, summary)

    def _over_effort(self, peak_tau: list[float]) -> dict[str, list[float]]:
        """Joints whose peak |τ| exceeded the plant URDF's effort limit: name → [peak, limit]
        [N·m]. Reported whether or not saturation is modelled (``actuation.torque_limit``)."""
        limits = np.asarray(self.plant.model.effortLimit, float)
        return {
            name: [float(peak), float(limit)]
            for name, peak, limit in zip(self.plant.joint_names, peak_tau, limits, strict=True)
            if limit > 0 and np.isfinite(limit) and peak > limit
        }
