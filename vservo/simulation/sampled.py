"""The sampled-data clock of the runner: controller ticks, camera frames and output times as
events, the plant integrated continuously in between.

:class:`~vservo.simulation.runner.CascadeRunner` runs this event loop (:class:`SampledRun`) instead
of
integrating one closed-loop ODE when ``controller_rate``, a camera ``frame_rate``, latency,
noise, quantization, outliers, the image pipeline, the filtered area rate or
``on_target_lost: hold`` is set (:mod:`vservo.simulation.sensing` documents the options; torque
saturation, friction and the exact projection alone keep the continuous clock: they are pure
functions of the state). The loop uses the runner's policies (its sensor, actuator, plant
and its one evaluation of the cascade through
:class:`~vservo.simulation.digital.DigitalController`),
for the sphere and for image points alike.

The controllers are a **digital controller** at ``controller_rate`` [Hz] (default 4000 Hz: the
paper scenario's first second, with its 120°-rotated camera prior and fast adaptation, diverges
at 0.41 s with a 1 kHz controller and converges at 2 kHz and above; measured):

* events are the controller samples ``t_k = k T_c`` and the camera frames ``t_j = j T_f``
  (``T_f = 1/frame_rate``, default ``T_c``); at a frame the camera captures the plant's true
  state through the runner's sensor (:mod:`vservo.simulation.sensors`; noise drawn once per frame
  from
  the run's seeded generator) and the frame becomes available ``delay`` seconds later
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
  consistent with old frames (:mod:`vservo.simulation.digital`);
* between events the **plant** ``[q, θ̇]`` with ``τ`` held is integrated continuously by the
  configured integrator (RK4 substeps of at most ``dt``, or the adaptive integrator restarted
  on each interval); friction acts inside the plant's right-hand side.

If both happen at the same instant the frame is captured first (a zero-latency frame taken at
``t_k`` is used at ``t_k``). Recorded signals are sampled at ``record_dt`` and are
right-continuous: at an event time they show the values after that event. Signals:

``p_v``, ``e_xy``, ``e_a``   the **true** features (noise-free projection model) and errors
(points: ``s``, ``e_s``)    against the reference at the record time (NaN while the target is
                            not imaged with ``on_target_lost: hold``): metrics use them;
``p_m``, ``a_dot_m``        the measurement the controller is using (held, delayed, noisy);
(points: ``s_m``)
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

import functools
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from vservo.errors import StopSimulation
from vservo.kernels import all_finite
from vservo.simulation.digital import DigitalController
from vservo.simulation.integrators import IntegrationStats
from vservo.simulation.recording import Recorder

__all__ = [
    "CONTROLLER_INTEGRATIONS",
    "DEFAULT_CONTROLLER_RATE",
    "FRAME_PREDICTIONS",
    "ControllerClock",
    "SampledRun",
]

DEFAULT_CONTROLLER_RATE = 4000.0
CONTROLLER_INTEGRATIONS = ("euler", "rk4")
FRAME_PREDICTIONS = ("none", "model")
_TOL = 1e-9  # [s] two event times closer than this are the same instant


@dataclass(frozen=True)
class ControllerClock:
    """When the controllers run (``simulation:`` keys in a config; all off by default).

    Parameters
    ----------
    rate : float, optional
        Digital controller rate [Hz] (``controller_rate``). None: continuous control, unless
        a sensing option needs camera frames (then :data:`DEFAULT_CONTROLLER_RATE`).
    integration : {"euler", "rk4"}
        How the digital controller advances its own states over a period
        (``controller_integration``).
    frame_prediction : {"none", "model"}
        Carry each frame to the kinematic loop's time with its Jacobian
        (:mod:`vservo.simulation.digital`).
    kinematic_lag : float or "latency"
        Run the kinematic loop that many seconds in the past; ``"latency"``: the camera's.

    Raises
    ------
    ValueError
        A rate that is not > 0, an unknown choice, or a negative lag (named).
    """

    rate: float | None = None
    integration: str = "euler"
    frame_prediction: str = "none"
    kinematic_lag: float | str = 0.0

    def __post_init__(self) -> None:
        if self.rate is not None and not (np.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"controller_rate must be > 0 Hz, got {self.rate}")
        if self.integration not in CONTROLLER_INTEGRATIONS:
            raise ValueError(
                f"controller_integration {self.integration!r} is not one of: "
                f"{', '.join(CONTROLLER_INTEGRATIONS)}"
            )
        if self.frame_prediction not in FRAME_PREDICTIONS:
            raise ValueError(
                f"frame_prediction {self.frame_prediction!r} is not one of: "
                f"{', '.join(FRAME_PREDICTIONS)}"
            )
        lag = self.kinematic_lag
        if lag != "latency" and not (
            isinstance(lag, (int, float)) and not isinstance(lag, bool) and lag >= 0
        ):
            raise ValueError(f"kinematic_lag must be >= 0 s or 'latency', got {lag!r}")

    def lag(self, delay: float) -> float:
        """The kinematic lag [s], with ``"latency"`` read as the camera's ``delay`` [s]."""
        return float(delay if self.kinematic_lag == "latency" else self.kinematic_lag)


class SampledRun:
    """One sampled-data run of a :class:`~vservo.simulation.runner.CascadeRunner` (module
    docstring):
    the event loop over controller ticks, camera frames and output times, with the plant
    integrated continuously in between.

    State: the plant ``[q, θ̇]`` (``xp``), the digital controller (its own state), the frame
    queue (captured, not yet arrived) and the values held since the last tick.
    """

    def __init__(self, runner, duration, integrator, times, progress) -> None:
        self.r = runner
        self.sensor = runner.sensor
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
        self.plant_rhs = self._bind_plant_rhs()
        self.queue: deque = deque()  # (arrival time, Frame)
        self.frames = self.lost = self.samples = 0
        filtered = opt.area_rate == "filtered"
        self.controller = DigitalController(
            runner,
            x0[2 * n :].copy(),
            runner._sk.stop - runner._sk.start,
            runner.controller_rate,
            runner.controller_integration,
            opt.area_rate_filter if filtered else None,
            runner.actuator.apply,
            lag=runner.kinematic_lag,
            prediction=runner.frame_prediction == "model",
            history=runner.kinematic_lag + self.Tf + self.delay + 2 * self.Tc,
        )

    # ---------------------------------------------------------------- plant between events
    def _bind_plant_rhs(self):
        """``plant_rhs(t, x)``: the plant ``[q̇, q̈]`` under the held torque (the runner's ABA
        with the actuator's friction, ``CascadeRunner._plant_accel``), its calls bound once:
        the integrator calls it every stage between events."""
        n, held, empty = self.n, self.held, np.empty
        r = self.r
        aba = functools.partial(pin.aba, r.plant.model, r._data)
        frictionless = r.actuator.viscous is None and r.actuator.coulomb is None
        torque = r.actuator.plant_torque

        def plant_rhs(t, x):
            q, v = x[:n], x[n:]
            out = empty(2 * n)
            out[:n] = v
            out[n:] = aba(q, v, held["tau"] if frictionless else torque(v, held["tau"]))
            return out

        return plant_rhs

    def check(self, t, x):
        """After each accepted plant step: finite, and (unless held) the target in view."""
        self._last = x
        if not all_finite(x):
            raise StopSimulation(f"non-finite state at t = {t:.4f} s")
        if not self.hold:
            reason = self.sensor.visibility(x[: self.n], x[self.n :])
            if reason is not None:
                raise StopSimulation(f"{reason} at t = {t:.4f} s")

    # ---------------------------------------------------------------- events
    def capture(self, t, x):
        """A camera frame at ``t``: measured now, available ``delay`` later."""
        n = self.n
        frame = self.sensor.capture(t, x[:n], x[n:], self.rng)
        self.frames += 1
        if frame is None:
            self.lost += 1
            if not self.hold:
                reason = self.sensor.visibility(x[:n], x[n:])
                reason = reason or "target lost (no blob in the image)"
                raise StopSimulation(f"{reason} at t = {t:.4f} s")
            return
        if "frame" not in self.held:  # frame 0 stands for the scene before t = 0
            self.held["frame"] = frame
        self.queue.append((t + self.delay, frame))

    def tick(self, t, x):
        """A controller sample: the latest arrived frame, the encoders, one step."""
        n, held, queue = self.n, self.held, self.queue
        while queue and queue[0][0] <= t + _TOL:
            held["frame"] = queue.popleft()[1]
        frame = held.get("frame")
        if frame is None:
            raise StopSimulation(f"no camera frame of the target yet at t = {t:.4f} s")
        cmd = self.controller.step(t, x[:n].copy(), x[n:].copy(), frame.s, frame.a_dot, frame.t)
        held.update(
            u=cmd.u,
            u_dot=cmd.u_dot,
            tau_cmd=cmd.tau_cmd,
            tau=cmd.tau,
            xc=cmd.x,
            kdiag=cmd.kinematic_diagnostics,
            ddiag=cmd.dynamic_diagnostics,
            measured=self.sensor.measured_signals(frame, cmd.a_dot),
        )
        self.samples += 1

    def record(self, t, x):
        """One output row: the true features at ``x``, the held controller values."""
        r, n, held = self.r, self.n, self.held
        q, v = x[:n], x[n:]
        truth, visible = self.sensor.true_signals(q, v, r.reference(t)[0])
        sig: dict[str, Any] = {"t": t, "q": q, "v": v, **truth}
        sig.update(u=held["u"], u_dot=held["u_dot"], tau=held["tau"])
        for name, sl in self.state_slices.items():
            sig[name] = held["xc"][sl]
        for diag in (held["kdiag"], held["ddiag"]):
            for name, value in diag.items():
                if name in sig:
                    raise ValueError(f"diagnostic {name!r} clashes with a recorded signal")
                sig[name] = value
        sig.update(held["measured"])
        sig["target_visible"] = float(visible)
        if r.actuator.tau_max is not None:
            sig["tau_cmd"] = held["tau_cmd"]
        sig.update(r.actuator.flags(q, v, held["tau_cmd"]))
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
