"""The cascade runner: one simulator for the cascade camera → kinematic loop → dynamic loop
→ plant, in continuous time or as a digital controller with a framed camera.

The runner owns the flat state

    x = [q (n), v (n), kinematic-loop blocks..., dynamic-loop blocks...]

and writes the cascade's evaluation **once** (:meth:`CascadeRunner._loops`): the reference
gives ``s_d, ṡ_d, s̈_d``, the kinematic loop returns ``(u, u̇)`` from the measured features,
the dynamic loop ``τ``. Controllers are configured against the **nominal** robot (what they
believe), never the plant. Around that evaluation, four policies:

* the **sensor** (:mod:`vservo.simulation.sensors`): the sphere's ``[x_c, y_c, a_c]`` (law 7 or the
  exact projection, rendered or not) or a planar target's image points, measured
  continuously or captured one frame at a time with noise;
* the **controller clock** (:class:`~vservo.simulation.sampled.ControllerClock`):
  continuous (no rate and no frame-based sensing option: the closed loop is one ODE,
  Drake-style)

      ẋ = [v,  ABA_plant(q, v, τ_applied),  ẋ_kinematic,  ẋ_dynamic]

  or sampled-data at ``controller_rate`` with camera frames, latency and a zero-order hold
  (:mod:`vservo.simulation.sampled` runs the events,
  :class:`~vservo.simulation.digital.DigitalController` the
  ticks: the same code a robot would run);
* the **actuator** (:class:`~vservo.simulation.sensing.Actuator`): saturation and friction;
* the **recorder** (:mod:`vservo.simulation.recording`): signals at the output times only.

With every option off this is the ideal cascade (and, where the compiled kernels serve it,
:mod:`vservo.simulation.compiled` evaluates it, to rounding). The run stops early, keeping
everything
recorded, when the state is non-finite, the target is behind the camera or outside the image,
or a controller raises :class:`~vservo.controllers.base.StopSimulation` (e.g. a singular Ĵ*).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from vservo.controllers.base import (
    DynamicController,
    DynamicInput,
    KinematicController,
    ParameterError,
    StopSimulation,
)
from vservo.kernels import all_finite
from vservo.model.camera import WORLD_FRAME, Camera, CameraError, SphereTarget
from vservo.model.reference import SumOfSines
from vservo.model.robot import Robot
from vservo.model.scene import PointScene
from vservo.provenance import provenance
from vservo.simulation.compiled import CompiledRHS
from vservo.simulation.integrators import IntegrationStats, Integrator
from vservo.simulation.metrics import DEFAULT_WINDOW, summarize
from vservo.simulation.recording import Progress, Recorder, RunStop, record_times
from vservo.simulation.results import Result
from vservo.simulation.sampled import DEFAULT_CONTROLLER_RATE, ControllerClock, SampledRun
from vservo.simulation.sensing import ActuationOptions, Actuator, SensingError, SensingOptions
from vservo.simulation.sensors import RESERVED, RESERVED_POINTS, PointSensor, SphereSensor

__all__ = ["RESERVED", "RESERVED_POINTS", "CascadeRunner"]

_EVALUATION = ("rhs", "signals", "_evaluate", "_evaluate_full", "_loops", "kinematic_step",
               "dynamic_step", "_plant_accel", "_check")
"""The methods the compiled right-hand side stands in for (:attr:`CascadeRunner.own_evaluation`)."""


class CascadeRunner:
    """Wire and run a kinematic loop and a dynamic loop around a plant (module docstring).

    Parameters
    ----------
    plant : Robot
        The true robot (its ABA integrates the motion, its FK places the target).
    camera : Camera or None
        The true camera (None with ``scene``).
    target : SphereTarget or None
        The true sphere (gives β; None with ``scene``).
    reference : callable
        ``t ↦ (s_d, ṡ_d, s̈_d)``, e.g. :class:`~vservo.model.reference.SumOfSines`.
    kinematic, dynamic : KinematicController, DynamicController
        Unconfigured controllers; the runner configures them against ``nominal``.
    q0, v0 : array_like
        Initial joint positions [rad] and velocities [rad/s] (default zero).
    nominal : Robot, optional
        The model the controllers believe; default the plant (kinematics known).
    scene : PointScene, optional
        An image-point target seen by a mounted camera, instead of the sphere.
    sensing : SensingOptions, optional
        Projection, camera timing and the tracker's errors (:mod:`vservo.simulation.sensing`).
    actuation : ActuationOptions, optional
        Torque saturation, friction, limit reporting.
    clock : ControllerClock, optional
        The controller rate and the digital controller's options
        (:class:`~vservo.simulation.sampled.ControllerClock`); default continuous control
        unless a sensing option needs camera frames.

    Raises
    ------
    ValueError
        Mismatched loops and target, an invalid option (a
        :class:`~vservo.simulation.sensing.SensingError` names it), or a target not imaged at
        ``q0``.
    """

    def __init__(
        self,
        plant: Robot,
        camera: Camera | None,
        target: SphereTarget | None,
        reference: SumOfSines,
        kinematic: KinematicController,
        dynamic: DynamicController,
        q0,
        v0=None,
        nominal: Robot | None = None,
        scene: PointScene | None = None,
        *,
        sensing: SensingOptions | None = None,
        actuation: ActuationOptions | None = None,
        clock: ControllerClock | None = None,
    ) -> None:
        self.plant = plant
        self.nominal = nominal or plant
        if self.nominal.n != plant.n:
            raise ValueError(
                f"nominal robot has {self.nominal.n} joints, the plant {plant.n}: they must match"
            )
        self.scene = scene
        wanted = "sphere" if scene is None else scene.features.kind
        if not kinematic.consumes(wanted):
            raise ValueError(
                f"kinematic loop {type(kinematic).__name__} consumes {kinematic.features} "
                f"features but the target gives {wanted}"
            )
        self.camera = camera
        if camera is not None and camera.frame != WORLD_FRAME and not type(kinematic).camera_mounts:
            raise ValueError(
                f"kinematic loop {type(kinematic).__name__} assumes a camera fixed in the "
                f"world; the camera rides the robot frame {camera.frame!r} (use "
                "indirect_adaptive_ibvs with the camera_only parameterization)"
            )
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
        self.sensing = sensing or SensingOptions()
        self.actuation = actuation or ActuationOptions()
        if scene is None:
            self.sensor = SphereSensor(plant, camera, target, self.sensing, self._data)
        else:
            self.sensor = PointSensor(scene, self.sensing, self._data)
        self.beta = getattr(self.sensor, "beta", None)
        self.actuator = Actuator(self.actuation, plant.model)
        self.clock = clock or ControllerClock()
        self._clock(kinematic)
        reason = self.sensor.visibility(self.q0, self.v0)
        if reason is not None:
            raise ValueError(f"initial configuration: {reason}")
        ctx = self.sensor.context(self.nominal, self.q0, self.v0)
        if self.sampled:
            ctx = dataclasses.replace(ctx, period=1.0 / self.controller_rate)
        for ctrl in (kinematic, dynamic):
            _check_time_domain(ctrl, self.sampled)
            try:
                ctrl.configure(ctx)
            except ParameterError as exc:
                exc.loop = ctrl.loop
                raise
        self._layout(n)
        self._check_diagnostic_names()
        self._compiled = CompiledRHS.for_runner(self)

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without the compiled right-hand side (closures over kernels and views of
        Pinocchio's data): :meth:`__setstate__` binds it again."""
        state = self.__dict__.copy()
        state["_compiled"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._compiled = CompiledRHS.for_runner(self)

    def _clock(self, kinematic: KinematicController) -> None:
        """Resolve the controller clock: continuous, or sampled at a rate [Hz]."""
        clock = self.clock
        self.sampled = clock.rate is not None or self.sensing.sampled
        rate = clock.rate or DEFAULT_CONTROLLER_RATE
        self.controller_rate = float(rate) if self.sampled else None
        self.frame_rate = self.sensing.frame_rate or self.controller_rate if self.sampled else None
        self.controller_integration = clock.integration
        self.frame_prediction = clock.frame_prediction if self.sampled else "none"
        if (
            self.frame_prediction == "model"
            and type(kinematic).feature_jacobian is KinematicController.feature_jacobian
        ):
            raise ValueError(
                f"frame_prediction: model needs a kinematic loop with a model of its feature "
                f"Jacobian; {type(kinematic).__name__} has none (no feature_jacobian)"
            )
        self.kinematic_lag = clock.lag(self.sensing.delay) if self.sampled else 0.0
        if self.sensing.area_rate == "filtered" and self.sampled:
            if 1.0 / self.controller_rate >= 2.0 * self.sensing.area_rate_filter:
                raise SensingError(
                    f"the filter time constant {self.sensing.area_rate_filter:g} s must exceed "
                    f"half the controller period ({0.5 / self.controller_rate:g} s)",
                    "area_rate_filter",
                )

    @property
    def realistic(self) -> bool:
        """Whether any sensing, actuation or sampled-data option is on (the summary then
        reports them under ``realism``)."""
        return self.sampled or self.sensing.active or self.actuation.active

    @property
    def own_evaluation(self) -> bool:
        """Whether the cascade is evaluated by :class:`CascadeRunner`'s own methods: a subclass
        that overrides one of them keeps the Python evaluation (the compiled right-hand side
        would bypass it)."""
        cls = type(self)
        return all(getattr(cls, name) is getattr(CascadeRunner, name) for name in _EVALUATION)

    def _check_diagnostic_names(self) -> None:
        """Record which loop owns each of its signals (:attr:`signal_sources`: its state
        blocks and diagnostics), and refuse a diagnostic name clashing with the runner's
        signals or the other loop's, naming both owners: an error now, not mid-run."""
        sources: dict[str, list[str]] = {"kinematic": [], "dynamic": []}
        for loop, ctrl in (("kinematic", self.kinematic), ("dynamic", self.dynamic)):
            sources[loop] = [b.name for b in ctrl.state_blocks()]
        self.signal_sources = sources
        x0 = self.initial_state()
        q, v = x0[self._sq], x0[self._sv]
        try:  # the loops alone, at t = 0
            with np.errstate(all="ignore"):
                s, a_dot, _ = self.sensor.measure(q, v)
                *_, kdiag, ddiag = self._loops(0.0, q, v, s, a_dot, x0[self._sk], x0[self._sd])
        except (StopSimulation, CameraError):
            return  # e.g. a singular initial estimate: run() reports it at t = 0
        owner = dict.fromkeys(self._reserved(), "the runner")
        for loop, names in sources.items():
            owner.update(dict.fromkeys(names, f"the {loop} loop"))
        for loop, ctrl, diag in (
            ("kinematic", self.kinematic, kdiag),
            ("dynamic", self.dynamic, ddiag),
        ):
            for name in diag:
                if name in owner:
                    raise ValueError(
                        f"diagnostic {name!r} of the {loop} loop ({type(ctrl).__name__}) clashes "
                        f"with a signal of {owner[name]}: rename it"
                    )
                owner[name] = f"the {loop} loop"
                sources[loop].append(name)

    def _reserved(self) -> tuple[str, ...]:
        """The names of the runner's own signals (sphere or image points)."""
        return self.sensor.reserved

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
    def _plant_accel(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``q̈`` of the plant under the applied torque ``tau`` (ABA, with the actuator's
        friction)."""
        return self.plant.forward_dynamics(q, v, self.actuator.plant_torque(v, tau), self._data)

    def _loops(self, t, q, v, s, a_dot, xk, xd):
        """The cascade's one evaluation, shared by every clock: the reference, the kinematic
        loop on the features, the dynamic loop on its reference.

        Returns ``(ref, tau_cmd, xk_dot, xd_dot, s_d, kdiag, ddiag)``.
        """
        ref, xk_dot, s_d, kdiag = self.kinematic_step(t, q, v, s, a_dot, xk)
        tau, xd_dot, ddiag = self.dynamic_step(t, q, v, ref, xd)
        return ref, tau, xk_dot, xd_dot, s_d, kdiag, ddiag

    def kinematic_step(self, t, q, v, s, a_dot, xk):
        """The kinematic loop at time ``t`` [s] on joints ``q, v`` and features ``s``
        (sphere: ``[x, y, a]`` and the area rate ``a_dot``; points: None), state ``xk``:
        ``(ref, ẋ_k, s_d, diagnostics)``."""
        reference = self.reference(t)
        kin_in = self.sensor.kinematic_input(q, v, s, a_dot, reference)
        ref, xk_dot, kdiag = self.kinematic.compute(t, xk, kin_in)
        return ref, xk_dot, reference[0], kdiag

    def dynamic_step(self, t, q, v, ref, xd):
        """The dynamic loop at ``t`` on ``q, v`` and the reference ``ref = (u, u̇)``, state
        ``xd``: ``(τ [N·m], ẋ_d, diagnostics)``."""
        return self.dynamic.compute(t, xd, DynamicInput(q, v, ref.u, ref.u_dot))

    def feature_jacobian(self, t, q, v, s, xk) -> np.ndarray | None:
        """The kinematic loop's estimate ``Ĵ*`` at ``(q, s)`` with state ``xk``, or None when
        the loop has no model (:meth:`KinematicController.feature_jacobian`)."""
        kin_in = self.sensor.kinematic_input(q, v, s, 0.0, self.reference(t))
        return self.kinematic.feature_jacobian(t, xk, kin_in)

    def _evaluate_full(self, t: float, x: np.ndarray):
        """``(ẋ, (kin, s, s_d, ref, τ applied, kdiag, ddiag), τ commanded)`` at ``(t, x)``."""
        q, v = x[self._sq], x[self._sv]
        try:
            s, a_dot, kin = self.sensor.measure(q, v)
        except CameraError as exc:
            if not np.all(np.isfinite(x)):
                raise StopSimulation(f"non-finite state at t = {t:.4f} s") from None
            raise StopSimulation(f"{exc} at t = {t:.4f} s") from None
        ref, tau_cmd, xk_dot, xd_dot, s_d, kdiag, ddiag = self._loops(
            t, q, v, s, a_dot, x[self._sk], x[self._sd]
        )
        tau = self.actuator.apply(tau_cmd)
        x_dot = np.empty(self.state_size)
        x_dot[self._sq] = v
        x_dot[self._sv] = self._plant_accel(q, v, tau)
        x_dot[self._sk] = xk_dot
        x_dot[self._sd] = xd_dot
        return x_dot, (kin, s, s_d, ref, tau, kdiag, ddiag), tau_cmd

    def _evaluate(self, t: float, x: np.ndarray):
        """``(ẋ, parts, τ commanded)``: through the compiled kernels when they serve this
        cascade (:mod:`vservo.simulation.compiled`; the same equations), else the Python
        evaluation."""
        if self._compiled is not None:
            x_dot, parts = self._compiled.evaluate(t, x)
            return x_dot, parts, parts[4]
        return self._evaluate_full(t, x)

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """Closed-loop derivative ``ẋ = f(t, x)`` (the integrators' hot path)."""
        if self._compiled is not None:
            return self._compiled.rhs(t, x)
        return self._evaluate_full(t, x)[0]

    def signals(self, t: float, x: np.ndarray) -> dict[str, Any]:
        """All named signals at ``(t, x)`` of the continuous cascade: what it records."""
        _, (kin, s, s_d, ref, tau, kdiag, ddiag), tau_cmd = self._evaluate(t, x)
        out: dict[str, Any] = {"t": t, "q": x[self._sq], "v": x[self._sv]}
        out.update(self.sensor.signals(kin, s, s_d))
        out.update(u=ref.u, u_dot=ref.u_dot, tau=tau)
        for name, sl in self.state_slices.items():
            out[name] = x[sl]
        for diag in (kdiag, ddiag):
            for name, value in diag.items():
                if name in out:
                    raise ValueError(f"diagnostic {name!r} clashes with a recorded signal")
                out[name] = value
        if self.actuator.limited:
            if self.actuator.tau_max is not None:
                out["tau_cmd"] = tau_cmd
            out.update(self.actuator.flags(x[self._sq], x[self._sv], tau_cmd))
        return out

    def _check(self, t: float, x: np.ndarray) -> None:
        if not all_finite(x):
            raise StopSimulation(f"non-finite state at t = {t:.4f} s")
        reason = self.sensor.visibility(x[self._sq], x[self._sv])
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
        """Run from t = 0 to ``duration`` [s] and record every ``record_dt`` [s].

        Continuous control integrates the closed loop with ``integrator``; sampled-data
        control integrates the plant with it between controller ticks and camera frames.
        Returns a :class:`~vservo.simulation.results.Result` also when the run stops early (its
        ``stop_reason`` says why) or is interrupted with Ctrl-C (``"interrupted"``).
        """
        times = record_times(duration, record_dt)
        start = time.perf_counter()
        if self.sampled:
            run = SampledRun(self, duration, integrator, times, progress)
            with RunStop() as stop, np.errstate(all="ignore"):  # non-finite values reported
                run.run()
            recorder, stats = run.recorder, run.stats
            facts = dict(
                integrator=f"{integrator.describe()} (plant, between controller samples)",
                controller_samples=run.samples,
                camera_frames=run.frames,
                frames_lost=run.lost,
            )
        else:
            compiled = self._compiled
            recorder = (
                None if compiled is None else compiled.recorder(len(times), duration, progress)
            )
            if recorder is None:
                recorder = Recorder(len(times), duration, progress)

                def on_sample(t: float, x: np.ndarray) -> None:
                    recorder.add(t, self.signals(t, x))

            else:
                on_sample = recorder.sample

            stats = IntegrationStats()
            with RunStop() as stop, np.errstate(all="ignore"):  # non-finite values reported
                integrator.integrate(
                    self.rhs if self._compiled is None else self._compiled.rhs,
                    0.0,
                    self.initial_state(),
                    duration,
                    times,
                    on_sample,
                    self._check if self._compiled is None else self._compiled.check,
                    stats,
                )
            facts = dict(integrator=integrator.describe())
        result = self._finish(
            recorder,
            stop.reason,
            time.perf_counter() - start,
            stats,
            window,
            duration=duration,
            record_dt=record_dt,
            **facts,
        )
        if self.realistic:
            self._report_realism(result)
        return result

    def _report_realism(self, result: Result) -> None:
        """The options in force under ``summary["realism"]``, and the fraction of samples
        each actuator limit was active."""
        s = result.summary
        s["realism"] = {
            "mode": "sampled" if self.sampled else "continuous",
            "controller_rate": self.controller_rate,
            "frame_rate": self.frame_rate,
            "delay": self.sensing.delay if self.sampled else 0.0,
            "controller_integration": self.controller_integration if self.sampled else None,
            "frame_prediction": self.frame_prediction,
            "kinematic_lag": self.kinematic_lag,
            "sensing": self.sensing.describe(),
            "actuation": self.actuation.describe(),
        }
        for name in ("tau_saturated", "velocity_limit_active", "position_limit_active"):
            if name in result.signals and len(result.t):
                s[f"{name}_fraction"] = np.mean(result[name], axis=0).tolist()

    def _finish(self, recorder, stop_reason, wall, stats, window, **facts) -> Result:
        """The Result of a run: the recorded rows, summary metrics and run facts."""
        signals = recorder.signals()
        summary = summarize(signals, stop_reason, window)
        summary.update(
            stop_reason=stop_reason,
            wall_time=wall,
            steps=stats.steps,
            rejected_steps=stats.rejected,
            rhs_evaluations=stats.evaluations,
            **facts,
            signal_sources=self.signal_sources,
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


def _check_time_domain(ctrl: Any, sampled: bool) -> None:
    """A discrete-time loop runs only at a controller rate; refuse it (or an unknown domain)."""
    domain = getattr(ctrl, "time_domain", "continuous")
    if domain not in ("continuous", "discrete"):
        raise ValueError(
            f"{type(ctrl).__name__}.time_domain = {domain!r}: expected 'continuous' or 'discrete'"
        )
    if domain == "discrete" and not sampled:
        raise ValueError(
            f"{type(ctrl).__name__} is a discrete-time {ctrl.loop} loop: it runs only at a "
            "controller rate (set simulation.controller_rate, e.g. 1000 Hz)"
        )
