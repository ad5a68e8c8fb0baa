"""The realistic cascade runner: sampled-data (dual-rate) control, camera timing, actuation.

:class:`SampledCascadeRunner` extends the ideal :class:`~vservo.runner.CascadeRunner`: both
use the runner's one evaluation of the cascade (``CascadeRunner._loops``), and this runner
supplies the measurement (law 7 or the exact projection), the actuation (saturation) and the
plant (friction) through the runner's hooks. The experiment builds it only when a
``sensing:``, ``actuation:`` or ``simulation.controller_rate`` option is on
(:mod:`vservo.sensing` documents the options). It runs in one of two modes.

**Continuous** (no option needs sampling: only ``projection: exact``, torque saturation,
friction, limit reporting). The closed loop stays one smooth-enough ODE ``ẋ = f(t, x)``
integrated exactly as by the ideal runner; the options enter the right-hand side as pure
functions of the state (``τ_applied = clip(τ)``, friction in the plant's ABA, the exact
ellipse instead of law (7)).

**Sampled** (``controller_rate``, a camera ``frame_rate``, latency, noise, quantization,
outliers, the image pipeline, the filtered area rate or ``on_target_lost: hold``). The
controllers are a **digital controller** at ``controller_rate`` [Hz] (default 4000 Hz: the
paper scenario's first second, with its 120°-rotated camera prior and fast adaptation, diverges
at 0.41 s with a 1 kHz controller and converges at 2 kHz and above; measured):

* events are the controller samples ``t_k = k T_c`` and the camera frames ``t_j = j T_f``
  (``T_f = 1/frame_rate``, default ``T_c``); at a frame the camera captures the plant's true
  state through :class:`~vservo.sensing.FeatureSensor` (noise drawn once per frame from the
  run's seeded generator) and the frame becomes available ``delay`` seconds later
  (``latency_frames / frame_rate`` or ``latency``); the scene before t = 0 is taken as the one
  at t = 0, so frame 0 is used until the first frame arrives;
* at a sample the controller reads the **latest available frame** (zero-order hold) and the
  joint encoders ``q(t_k), θ̇(t_k)``, evaluates the kinematic then the dynamic loop, and holds
  ``τ`` (saturated) until ``t_{k+1}``; its own states (observer, estimates, filters) are
  integrated **by the controller** over the sample period with its inputs held:
  forward Euler ``x_{k+1} = x_k + T_c ẋ_k`` (``controller_integration: euler``, default, what
  a real digital controller runs) or classical RK4 with the measurements and encoders held and
  the reference evaluated at the stage times (``controller_integration: rk4``; the τ applied
  is the one of the first stage); ``kinematic_lag`` and ``frame_prediction`` make the loop
  consistent with old frames (:mod:`vservo.digital`);
* between events the **plant** ``[q, θ̇]`` with ``τ`` held is integrated continuously by the
  configured integrator (RK4 substeps of at most ``dt``, or the adaptive integrator restarted
  on each interval); friction acts inside the plant's right-hand side.

If both happen at the same instant the frame is captured first (a zero-latency frame taken at
``t_k`` is used at ``t_k``). Recorded signals are sampled at ``record_dt`` and are
right-continuous: at an event time they show the values after that event. Signals:

``p_v``, ``e_xy``, ``e_a``   the **true** features (noise-free projection model) and errors
                            against the reference at the record time (NaN while the target is
                            not imaged with ``on_target_lost: hold``): metrics use them;
``p_m``, ``a_dot_m``        the measurement the controller is using (held, delayed, noisy);
``u``, ``u_dot``, ``tau``   held controller outputs (``tau`` = applied, after saturation),
                            ``tau_cmd`` the controller's command; controller state blocks and
                            diagnostics are those of the latest sample;
flags                       ``tau_saturated``, ``velocity_limit_active``,
                            ``position_limit_active`` (per joint, 0/1; when the option is on),
                            ``target_visible`` (0/1, sampled mode).

Stops (reason kept, data kept): non-finite state or command, target behind the camera or
outside the image (``on_target_lost: stop``), a controller's
:class:`~vservo.controllers.base.StopSimulation`, Ctrl-C (``"interrupted"``).
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np

from vservo.camera import Camera, CameraError, SphereTarget
from vservo.controllers.base import (
    DynamicController,
    KinematicController,
    StopSimulation,
)
from vservo.digital import DigitalController
from vservo.integrators import IntegrationStats, Integrator
from vservo.metrics import DEFAULT_WINDOW
from vservo.reference import SumOfSines
from vservo.results import Result
from vservo.robot import Robot
from vservo.runner import CascadeRunner, Progress, Recorder, RunStop, record_times
from vservo.sensing import ActuationOptions, FeatureSensor, SensingOptions

__all__ = [
    "CONTROLLER_INTEGRATIONS",
    "DEFAULT_CONTROLLER_RATE",
    "FRAME_PREDICTIONS",
    "SampledCascadeRunner",
]

DEFAULT_CONTROLLER_RATE = 4000.0
CONTROLLER_INTEGRATIONS = ("euler", "rk4")
FRAME_PREDICTIONS = ("none", "model")
_TOL = 1e-9  # [s] two event times closer than this are the same instant


class SampledCascadeRunner(CascadeRunner):
    """A cascade with realistic sensing and actuation (module docstring).

    Parameters
    ----------
    plant, camera, target, reference, kinematic, dynamic, q0, v0, nominal
        As for :class:`~vservo.runner.CascadeRunner`.
    sensing : SensingOptions, optional
    actuation : ActuationOptions, optional
    controller_rate : float, optional
        Digital controller rate [Hz]; None = continuous control unless a sensing option
        needs sampling (then :data:`DEFAULT_CONTROLLER_RATE`).
    controller_integration : {"euler", "rk4"}
        How the controller integrates its own states between samples.
    frame_prediction : {"none", "model"}
        Carry each frame to the kinematic loop's time with its Jacobian (:mod:`vservo.digital`).
    kinematic_lag : float or "latency"
        Run the kinematic loop that many seconds in the past (``"latency"``: the camera's).

    Raises
    ------
    ValueError
        Invalid options (a :class:`~vservo.sensing.SensingError` names the option).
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
        *,
        sensing: SensingOptions | None = None,
        actuation: ActuationOptions | None = None,
        controller_rate: float | None = None,
        controller_integration: str = "euler",
        frame_prediction: str = "none",
        kinematic_lag: float | str = 0.0,
    ) -> None:
        super().__init__(plant, camera, target, reference, kinematic, dynamic, q0, v0, nominal)
        self.sensing = sensing or SensingOptions()
        self.actuation = actuation or ActuationOptions()
        if controller_rate is not None and not (
            np.isfinite(controller_rate) and controller_rate > 0
        ):
            raise ValueError(f"controller_rate must be > 0 Hz, got {controller_rate}")
        if controller_integration not in CONTROLLER_INTEGRATIONS:
            raise ValueError(
                f"controller_integration {controller_integration!r} is not one of: "
                f"{', '.join(CONTROLLER_INTEGRATIONS)}"
            )
        self.sampled = controller_rate is not None or self.sensing.sampled
        self.controller_rate = (
            float(controller_rate or DEFAULT_CONTROLLER_RATE) if self.sampled else None
        )
        self.frame_rate = (
            (self.sensing.frame_rate or self.controller_rate) if self.sampled else None
        )
        self.controller_integration = controller_integration
        if frame_prediction not in FRAME_PREDICTIONS:
            raise ValueError(
                f"frame_prediction {frame_prediction!r} is not one of: "
                f"{', '.join(FRAME_PREDICTIONS)}"
            )
        self.frame_prediction = frame_prediction if self.sampled else "none"
        if (
            self.frame_prediction == "model"
            and type(kinematic).feature_jacobian is KinematicController.feature_jacobian
        ):
            raise ValueError(
                f"frame_prediction: model needs a kinematic loop with a model of its feature "
                f"Jacobian; {type(kinematic).__name__} has none (no feature_jacobian)"
            )
        if kinematic_lag == "latency":
            kinematic_lag = self.sensing.delay
        if not (isinstance(kinematic_lag, (int, float)) and kinematic_lag >= 0):
            raise ValueError(f"kinematic_lag must be >= 0 s or 'latency', got {kinematic_lag!r}")
        self.kinematic_lag = float(kinematic_lag) if self.sampled else 0.0
        if self.sensing.area_rate == "filtered" and self.sampled:
            if 1.0 / self.controller_rate >= 2.0 * self.sensing.area_rate_filter:
                from vservo.sensing import SensingError

                raise SensingError(
                    f"the filter time constant {self.sensing.area_rate_filter:g} s must exceed "
                    f"half the controller period ({0.5 / self.controller_rate:g} s)",
                    "area_rate_filter",
                )
        self.radius = target.radius_for(camera)
        self.sensor = FeatureSensor(camera, self.beta, self.radius, self.sensing)
        if self.sensing.image_pipeline and camera.image_bounds is None:
            from vservo.sensing import SensingError

            raise SensingError(
                "needs camera.image_bounds (the image size to render into)", "image_pipeline"
            )
        lim = self.actuation.resolve(plant.model)
        self._tau_max = lim["torque_limit"]
        self._v_max = lim["velocity_limit"]
        self._q_lo, self._q_hi = lim["position_lower"], lim["position_upper"]
        self._viscous, self._coulomb = lim["viscous"], lim["coulomb"]
        self._eps = float(self.actuation.coulomb_smoothing)
        self._exact = self.sensing.projection == "exact"

    # ------------------------------------------------------------------ plant side
    def _saturate(self, tau: np.ndarray) -> np.ndarray:
        if self._tau_max is None:
            return tau
        return np.clip(tau, -self._tau_max, self._tau_max)

    def _plant_accel(self, q, v, tau) -> np.ndarray:
        if self._viscous is not None or self._coulomb is not None:
            tau = tau.copy()
            if self._viscous is not None:
                tau -= self._viscous * v
            if self._coulomb is not None:
                tau -= self._coulomb * np.tanh(v / self._eps)
        return self.plant.forward_dynamics(q, v, tau, self._data)

    def _true_features(self, p, p_dot):
        if self._exact:
            return self.sensor.true_features(p, p_dot)
        return self.camera.measure(p, p_dot, self.beta)

    def _flags(self, q, v, tau_cmd) -> dict[str, np.ndarray]:
        out = {}
        if self._tau_max is not None:
            out["tau_saturated"] = (np.abs(tau_cmd) > self._tau_max).astype(float)
        if self._v_max is not None:
            out["velocity_limit_active"] = (np.abs(v) > self._v_max).astype(float)
        if self._q_lo is not None:
            out["position_limit_active"] = ((q < self._q_lo) | (q > self._q_hi)).astype(float)
        return out

    # ------------------------------------------------------------------ continuous mode
    # The runner's one evaluation (CascadeRunner._evaluate_full) with this runner's
    # features (law 7 or the exact projection), saturation and friction.
    _actuate = _saturate

    def _features(self, p, p_dot):
        return self._true_features(p, p_dot)

    def signals(self, t: float, x: np.ndarray) -> dict[str, Any]:
        out = super().signals(t, x)
        if self._tau_max is not None or self._v_max is not None or self._q_lo is not None:
            tau_cmd = self._evaluate_full(t, x)[2]
            if self._tau_max is not None:
                out["tau_cmd"] = tau_cmd
            out.update(self._flags(x[self._sq], x[self._sv], tau_cmd))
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
        """As :meth:`CascadeRunner.run`; sampled-data when an option needs it."""
        if not self.sampled:
            result = super().run(duration, integrator, record_dt, progress, window)
        else:
            result = self._run_sampled(duration, integrator, record_dt, progress, window)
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
        return result

    def _run_sampled(self, duration, integrator, record_dt, progress, window) -> Result:
        run = _SampledRun(self, duration, integrator, record_times(duration, record_dt), progress)
        start = time.perf_counter()
        with RunStop() as stop, np.errstate(all="ignore"):  # non-finite values are reported
            run.run()
        return self._finish(
            run.recorder,
            stop.reason,
            time.perf_counter() - start,
            run.stats,
            window,
            integrator=f"{integrator.describe()} (plant, between controller samples)",
            controller_samples=run.samples,
            camera_frames=run.frames,
            frames_lost=run.lost,
            duration=duration,
            record_dt=record_dt,
        )


class _SampledRun:
    """One sampled-data run (module docstring): the event loop over controller ticks, camera
    frames and output times, with the plant integrated continuously in between.

    State: the plant ``[q, θ̇]`` (``xp``), the digital controller (its own state), the frame
    queue (captured, not yet arrived) and the values held since the last tick.
    """

    def __init__(self, runner, duration, integrator, times, progress) -> None:
        self.r = runner
        self.n = runner.plant.n
        self.duration = duration
        self.integrator = integrator
        self.times = times
        self.recorder = Recorder(len(times), duration, progress)
        self.stats = IntegrationStats()
        opt = runner.sensing
        self.Tc = 1.0 / runner.controller_rate
        self.Tf = 1.0 / runner.frame_rate
        self.delay = opt.delay
        self.rng = np.random.Generator(np.random.PCG64(opt.seed)) if opt.noisy else None
        self.hold = opt.on_target_lost == "hold"
        n = self.n
        x0 = runner.initial_state()
        self.xp = x0[: 2 * n].copy()
        self.state_slices = {
            name: slice(sl.start - 2 * n, sl.stop - 2 * n)
            for name, sl in runner.state_slices.items()
        }
        self.held: dict[str, Any] = {}  # set at the first tick
        self.queue: deque = deque()  # (arrival time, Measurement)
        self.frames = self.lost = self.samples = 0
        filtered = opt.area_rate == "filtered"
        self.controller = DigitalController(
            runner,
            x0[2 * n :].copy(),
            runner._sk.stop - runner._sk.start,
            runner.controller_rate,
            runner.controller_integration,
            opt.area_rate_filter if filtered else None,
            runner._saturate,
            lag=runner.kinematic_lag,
            prediction=runner.frame_prediction == "model",
            history=runner.kinematic_lag + self.Tf + self.delay + 2 * self.Tc,
        )

    # ---------------------------------------------------------------- plant between events
    def plant_rhs(self, t, x):
        n = self.n
        q, v = x[:n], x[n:]
        out = np.empty(2 * n)
        out[:n] = v
        out[n:] = self.r._plant_accel(q, v, self.held["tau"])
        return out

    def check(self, t, x):
        """After each accepted plant step: finite, and (unless held) the target in view."""
        self._last = x
        if not np.all(np.isfinite(x)):
            raise StopSimulation(f"non-finite state at t = {t:.4f} s")
        if not self.hold:
            p = self.r.plant.target_kinematics(x[: self.n], x[self.n :], self.r._data).p
            reason = self.r.camera.visibility(p)
            if reason is not None:
                raise StopSimulation(f"{reason} at t = {t:.4f} s")

    # ---------------------------------------------------------------- events
    def capture(self, t, x):
        """A camera frame at ``t``: measured now, available ``delay`` later."""
        r, n = self.r, self.n
        kin = r.plant.target_kinematics(x[:n], x[n:], r._data)
        meas = r.sensor.capture(t, kin.p, kin.p_dot, self.rng)
        self.frames += 1
        if meas is None:
            self.lost += 1
            if not self.hold:
                reason = r.camera.visibility(kin.p) or "target lost (no blob in the image)"
                raise StopSimulation(f"{reason} at t = {t:.4f} s")
            return
        if "meas" not in self.held:  # frame 0 stands for the scene before t = 0
            self.held["meas"] = meas
        self.queue.append((t + self.delay, meas))

    def tick(self, t, x):
        """A controller sample: the latest arrived frame, the encoders, one step."""
        n, held, queue = self.n, self.held, self.queue
        while queue and queue[0][0] <= t + _TOL:
            held["meas"] = queue.popleft()[1]
        meas = held.get("meas")
        if meas is None:
            raise StopSimulation(f"no camera frame of the target yet at t = {t:.4f} s")
        cmd = self.controller.step(t, x[:n].copy(), x[n:].copy(), meas.p, meas.a_dot, meas.t)
        held.update(
            u=cmd.u,
            u_dot=cmd.u_dot,
            tau_cmd=cmd.tau_cmd,
            tau=cmd.tau,
            xc=cmd.x,
            kdiag=cmd.kinematic_diagnostics,
            ddiag=cmd.dynamic_diagnostics,
            p_m=meas.p,
            a_dot_m=cmd.a_dot,
        )
        self.samples += 1

    def record(self, t, x):
        """One output row: the true features at ``x``, the held controller values."""
        r, n, held = self.r, self.n, self.held
        q, v = x[:n], x[n:]
        kin = r.plant.target_kinematics(q, v, r._data)
        visible = r.camera.visibility(kin.p) is None
        try:
            p_v = r._true_features(kin.p, kin.p_dot)[0] if visible else None
        except CameraError:
            p_v = None
        if p_v is None:
            p_v = np.full(3, np.nan)
        p_d = r.reference(t)[0]
        sig: dict[str, Any] = {
            "t": t,
            "q": q,
            "v": v,
            "p": kin.p,
            "p_v": p_v,
            "p_d": p_d,
            "e_xy": p_v[:2] - p_d[:2],
            "e_a": p_v[2] - p_d[2],
            "u": held["u"],
            "u_dot": held["u_dot"],
            "tau": held["tau"],
        }
        for name, sl in self.state_slices.items():
            sig[name] = held["xc"][sl]
        for diag in (held["kdiag"], held["ddiag"]):
            for name, value in diag.items():
                if name in sig:
                    raise ValueError(f"diagnostic {name!r} clashes with a recorded signal")
                sig[name] = value
        sig["p_m"] = held["p_m"]
        sig["a_dot_m"] = held["a_dot_m"]
        sig["target_visible"] = float(visible)
        if r._tau_max is not None:
            sig["tau_cmd"] = held["tau_cmd"]
        sig.update(r._flags(q, v, held["tau_cmd"]))
        self.recorder.add(t, sig)

    # ---------------------------------------------------------------- the loop
    def run(self) -> None:
        """Events in time order (a frame before a tick at the same instant), output rows at
        their times, the plant integrated between consecutive events."""
        Tc, Tf, times, duration = self.Tc, self.Tf, self.times, self.duration
        n_times = len(times)
        kf = kc = ri = 0
        t = 0.0
        xp = self.xp
        while True:
            if abs(kf * Tf - t) <= _TOL:
                self.capture(t, xp)
                kf += 1
            if abs(kc * Tc - t) <= _TOL:
                self.tick(t, xp)
                kc += 1
            while ri < n_times and times[ri] <= t + _TOL:
                self.record(float(times[ri]), xp)
                ri += 1
            if t >= duration - _TOL:
                break
            t_next = min(kf * Tf, kc * Tc, duration)
            inside = times[ri:]
            inside = inside[inside < t_next - _TOL]
            rows: list = []
            self._last = xp
            self.integrator.integrate(
                self.plant_rhs,
                t,
                xp,
                t_next,
                inside,
                lambda tt, xx, rows=rows: rows.append((tt, xx)),
                self.check,
                self.stats,
            )
            for tt, xx in rows:
                self.record(float(tt), xx)
                ri += 1
            xp = self._last  # the integrator's last accepted step ends at t_next
            t = t_next
