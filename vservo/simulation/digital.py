"""The cascade as a digital controller: one call per control tick, the same code in simulation
and on a robot, for the sphere and for image points.

A :class:`DigitalController` holds the controllers' discrete state (observer, estimates,
filters) and, at each tick ``t_k = k T_c``, takes what a real controller has — the time, the
joint encoders ``(q, θ̇)`` and the latest camera measurement ``[x, y, a]`` (with its area rate,
or none) — evaluates the kinematic then the dynamic loop (the runner's one evaluation,
``CascadeRunner._loops``) and returns the command to hold until the next tick. Its own state
advances over the period with the inputs held: forward Euler (``"euler"``, what a real digital
controller runs) or classical RK4 with the reference at the stage times (``"rk4"``). A
discrete-time loop (``time_domain = "discrete"``) gives its next state itself, ``x⁺``: that is
taken as is, and its state is held through the RK4 stages of a continuous loop beside it.

The runner's sampled-data clock (:mod:`vservo.simulation.sampled`) drives the plant simulation with
this object, so what is simulated is what a robot would run::

    ctrl = DigitalController.from_experiment(load_experiment("my.yaml"), rate=1000.0)
    while running:
        cmd = ctrl.step(t, q, v, features)   # sphere [x px, y px, a px²], or image points
        send_torque(cmd.tau)

With ``area_rate_filter`` set the area rate is a dirty derivative of the measured area (a
first-order filter of time constant ``T_f`` [s]): ``ȧ ≈ (a − w) / T_f``, ``ẇ = (a − w) / T_f``,
for a camera that gives no area rate.

Two options make the loop consistent with a camera whose frames are old when they are used
(both off by default; with both off the tick is the runner's one evaluation, unchanged):

**Kinematic lag** ``L`` [s] (``kinematic_lag`` in a config; set it to the camera latency).
A frame captured at ``t_j`` arrives ``L`` later. The kinematic loop then runs at the
lagged time ``s = t − L`` on the encoders recorded at ``s`` (the controller keeps their
history), so its observer and adaptation compare a frame with the joint motion of the same
instant; its command is extrapolated to now with its own closed-form rate,
``u(t) = u(s) + L u̇(s)``, and the dynamic loop tracks that at ``t`` on the current
encoders. Without it, the observer error ``e_o`` of the indirect scheme carries a bias
``≈ ṗ L`` during the fast first-second transient, which the adaptation reads as a model
error (measured: the estimated Jacobian turns by more than 90° and the run diverges at
0.4 s with 3 ms of latency).

**Frame prediction** (``frame_prediction: model``). Between frames the kinematic loop's
time moves on while the frame does not; the frame is carried from its capture time
``t_j`` to the loop's time ``s`` along the measured joint motion with the loop's own
estimate of the feature Jacobian (:meth:`~vservo.controllers.base.KinematicController.
feature_jacobian`):

    p̂(s) = p(t_j) + Ĵ*(θ(s), p(t_j)) (θ(s) − θ(t_j))

(the area rate stays the frame's, or the filter's). A frame captured at the loop's time is
used unchanged.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vservo.controllers.base import VelocityReference
from vservo.errors import StopSimulation
from vservo.kernels import all_finite

__all__ = ["INTEGRATIONS", "Command", "DigitalController", "TickError"]


INTEGRATIONS = ("euler", "rk4")


def _finite(value: Any) -> bool:
    """Whether ``value`` is a finite real number."""
    try:
        return math.isfinite(value)
    except (TypeError, OverflowError):  # not a number, or an int beyond ±1.8e308
        return False


class TickError(StopSimulation, ValueError):
    """:meth:`DigitalController.step` refused its inputs; ``argument`` names the one at fault
    (``t``, ``q``, ``v``, ``p``, ``a_dot`` or ``p_time``).

    Raised before anything changes (state, area filter, encoder history, tick count), so the
    next good tick runs as if this one had not been called. A ``ValueError`` (a bad argument)
    and a :class:`~vservo.controllers.base.StopSimulation` (in the simulator the run ends,
    its data kept, with this message as the stop reason).
    """

    def __init__(self, argument: str, message: str) -> None:
        super().__init__(message)
        self.argument = argument


@dataclass(frozen=True)
class Command:
    """What one tick returns (held until the next tick).

    ``u``, ``u_dot`` the joint-velocity reference [rad/s, rad/s²]; ``tau_cmd`` the dynamic
    loop's torque and ``tau`` the one to apply (after saturation) [N·m]; ``x`` the controller
    state the tick used; ``p`` and ``a_dot`` the features [px, px, px²] and area rate [px²/s]
    the kinematic loop used (after prediction or filtering); diagnostics per loop.
    """

    u: np.ndarray
    u_dot: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    p: np.ndarray
    a_dot: float | None
    kinematic_diagnostics: dict[str, Any]
    dynamic_diagnostics: dict[str, Any]


class DigitalController:
    """The kinematic + dynamic loops run at a fixed rate with held inputs (module docs).

    Parameters
    ----------
    cascade : CascadeRunner
        Evaluates the loops: its ``kinematic_step``, ``dynamic_step`` and (for prediction)
        ``feature_jacobian``.
    x0 : ndarray
        Initial controller state (kinematic blocks, then dynamic ones).
    n_kinematic : int
        Size of the kinematic loop's part of ``x0``.
    rate : float
        Control rate [Hz].
    integration : {"euler", "rk4"}
    area_rate_filter : float, optional
        Time constant [s] of the dirty-derivative area rate (None: use the measured rate).
    saturate : callable, optional
        ``tau_cmd → tau`` (torque limits); default the identity.
    lag : float
        Kinematic lag ``L`` [s] (module docs); 0 = off.
    prediction : bool
        Frame prediction (module docs); then :meth:`step` needs each frame's capture time.
    history : float
        How far back [s] the encoder history reaches (beyond ``L`` plus a frame period, the
        oldest entry stands in); with ``L``, the longest step of ``t`` between two ticks
        (:attr:`max_gap`).
    """

    def __init__(
        self,
        cascade: Any,
        x0: np.ndarray,
        n_kinematic: int,
        rate: float,
        integration: str = "euler",
        area_rate_filter: float | None = None,
        saturate: Callable[[np.ndarray], np.ndarray] | None = None,
        lag: float = 0.0,
        prediction: bool = False,
        history: float = 1.0,
    ) -> None:
        if integration not in INTEGRATIONS:
            raise ValueError(
                f"integration {integration!r} is not one of: {', '.join(INTEGRATIONS)}"
            )
        if not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"rate must be > 0 Hz, got {rate}")
        if not (np.isfinite(lag) and lag >= 0):
            raise ValueError(f"lag must be >= 0 s, got {lag}")
        self._cascade = cascade
        self.lag = float(lag)
        self.prediction = bool(prediction)
        self._nk = int(n_kinematic)
        self.period = 1.0 / float(rate)
        self.integration = integration
        self.area_rate_filter = area_rate_filter
        self._saturate = saturate or (lambda tau: tau)
        self.x = np.asarray(x0, float).copy()
        discrete = np.zeros(self.x.size, dtype=bool)
        loops = ((cascade.kinematic, slice(0, self._nk)), (cascade.dynamic, slice(self._nk, None)))
        for ctrl, part in loops:
            discrete[part] = getattr(ctrl, "time_domain", "continuous") == "discrete"
        self._discrete = discrete if discrete.any() else None
        """Which state entries belong to a discrete-time loop (None: none do)."""
        self._w: float | None = None  # the area filter's state
        self.ticks = 0
        self._t: float | None = None  # the last tick's time
        self.max_gap = max(float(history), self.lag)
        """Longest step [s] from one tick's ``t`` to the next (the encoder history's span)."""
        n = cascade.plant.n
        self._sizes = (n, n, getattr(cascade.sensor, "size", 3))
        """The lengths of ``q``, ``v`` and ``p``."""
        # encoders at past ticks (lag, prediction): (t, q, v), newest last, bounded; with the
        # current tick's, which joins them once the tick succeeds, they span the history
        self._encoders: deque[tuple[float, np.ndarray, np.ndarray]] = deque(
            maxlen=int(np.ceil(max(history, self.lag) * rate)) + 1
        )
        bound = self._bind_evaluate()
        if bound is not None:
            self._evaluate = bound

    @classmethod
    def from_experiment(
        cls, exp: Any, rate: float | None = None, integration: str | None = None
    ) -> DigitalController:
        """The controller of an experiment, configured as its run would be (its nominal robot,
        priors, gains, saturation); ``rate`` defaults to ``simulation.controller_rate``."""
        runner = exp.configured_runner()
        rate = rate or runner.clock.rate
        if rate is None:
            raise ValueError("give the control rate [Hz] (the experiment has no controller_rate)")
        n = exp.plant.n
        x0 = runner.initial_state()[2 * n :]
        sensing = runner.sensing
        filtered = sensing.area_rate == "filtered"
        return cls(
            runner,
            x0,
            runner._sk.stop - runner._sk.start,
            rate,
            integration or runner.clock.integration,
            sensing.area_rate_filter if filtered else None,
            runner.actuator.apply,
            lag=runner.clock.lag(sensing.delay),
            prediction=runner.clock.frame_prediction == "model",
        )

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        p: np.ndarray,
        a_dot: float | None = None,
        p_time: float | None = None,
    ) -> Command:
        """One control tick at time ``t`` [s] with encoders ``q, v`` and the latest features
        ``p``, captured at ``p_time`` [s] (needed with frame prediction): the sphere's
        ``[x, y, a]`` [px, px, px²] with their area rate ``a_dot`` [px²/s] (unless filtered),
        or image points ``[u_0, v_0, ...]`` [px] (no area rate).

        The inputs are checked first: ``t`` finite, not before the previous tick and at most
        :attr:`max_gap` after it; ``q``, ``v`` of the robot's size and ``p`` of the features',
        all finite; ``a_dot`` finite (or None); ``p_time`` finite and not after ``t`` (by more
        than 1 ns).

        Raises
        ------
        TickError
            An input is refused (nothing changed; the message names the argument).
        StopSimulation
            A loop stops the run (e.g. a singular Ĵ*), or the command or state is not finite.
        """
        h = self.period
        self._check(t, q, v, p, a_dot, p_time)
        s_k = t - self.lag  # the kinematic loop's time
        now = None
        if self.lag or self.prediction:
            now = (t, np.asarray(q, float), np.asarray(v, float))
            q_k, v_k = self._encoders_at(s_k, now)
        else:
            q_k, v_k = q, v
        if self.prediction:
            p = self._predicted(s_k, q_k, v_k, np.asarray(p, float), float(p_time), now)
        w_next = self._w
        if self.area_rate_filter is not None:
            T_f = self.area_rate_filter
            a_m = float(p[2])
            w = a_m if self._w is None else self._w
            a_dot = (a_m - w) / T_f
            w_next = w + h * (a_m - w) / T_f
        x_now = self.x
        a_dot = None if a_dot is None else float(a_dot)
        inputs = (q, v, q_k, v_k, p, a_dot)
        ref, tau, x_out, kdiag, ddiag = self._evaluate(t, x_now, *inputs)
        x_next = self._advance(t, x_now, x_out, inputs)
        if not all_finite(tau, x_next):
            raise StopSimulation(f"non-finite controller output at t = {t:.4f} s")
        self.x = x_next
        self._w = w_next
        self._t = float(t)
        if now is not None:
            self._encoders.append(now)
        self.ticks += 1
        return Command(
            np.asarray(ref.u, float),
            np.asarray(ref.u_dot, float),
            tau,
            self._saturate(tau),
            x_now,
            np.asarray(p, float),
            a_dot,
            kdiag,
            ddiag,
        )

    def _check(self, t, q, v, p, a_dot, p_time) -> None:
        """Refuse a tick's inputs (:meth:`step`) with a :class:`TickError`. Valid arrays cost a
        few scalar comparisons and one finiteness kernel call per two arrays (≈ 1 µs)."""
        if not _finite(t):
            raise TickError("t", f"t must be a finite time [s], got {t!r}")
        last = self._t
        if last is not None and not 0.0 <= t - last <= self.max_gap:
            when = "before" if t < last else f"more than {self.max_gap:g} s after"
            raise TickError("t", f"t = {t!r} s is {when} the previous tick's t = {last!r} s")
        n_q, n_v, n_p = self._sizes
        try:  # the simulator's and a robot loop's arrays: shapes, then one finiteness pass
            valid = (
                type(q) is type(v) is type(p) is np.ndarray
                and q.shape == (n_q,)
                and v.shape == (n_v,)
                and p.shape == (n_p,)
                and all_finite(q, v)
                and all_finite(p)
            )
        except (TypeError, ValueError):  # e.g. an array of text
            valid = False
        if not valid:  # other sequences (lists), or a fault to name
            for name, value, size in (("q", q, n_q), ("v", v, n_v), ("p", p, n_p)):
                try:
                    arr = np.asarray(value, dtype=float)
                except (TypeError, ValueError):
                    raise TickError(name, f"{name} must be {size} numbers, got {value!r}") from None
                if arr.shape != (size,):
                    raise TickError(name, f"{name} must be {size} numbers, got shape {arr.shape}")
                if not np.isfinite(arr).all():
                    raise TickError(
                        name,
                        f"{name} is not finite ({arr.tolist()}) at t = {t:.4f} s: refused, as it "
                        "would make a non-finite controller output",
                    )
        if a_dot is None:
            if self.area_rate_filter is None and self._cascade.sensor.kind == "sphere":
                raise TickError(
                    "a_dot", "a_dot is needed unless the controller filters the area rate"
                )
        elif not _finite(a_dot):
            raise TickError("a_dot", f"a_dot must be a finite area rate [px²/s], got {a_dot!r}")
        if p_time is None:
            if self.prediction:
                raise TickError(
                    "p_time", "frame prediction needs the frame's capture time p_time [s]"
                )
        elif not (_finite(p_time) and p_time <= t + 1e-9):  # the sampled clock's instant
            raise TickError(
                "p_time",
                f"p_time must be a finite capture time not after t = {t!r} s, got {p_time!r}",
            )

    def _advance(self, t: float, x_now: np.ndarray, x_out: np.ndarray, inputs: tuple) -> np.ndarray:
        """The state one period on: continuous loops integrated (Euler or RK4) from their
        ``ẋ``; a discrete-time loop's entries are its ``x⁺`` (``x_out`` holds both)."""
        h, D = self.period, self._discrete
        x_dot = x_out if D is None else np.where(D, 0.0, x_out)  # a discrete state is held
        if self.integration == "euler":
            x_next = x_now + h * x_dot
        else:
            k2 = self._rate(t + 0.5 * h, x_now + 0.5 * h * x_dot, inputs)
            k3 = self._rate(t + 0.5 * h, x_now + 0.5 * h * k2, inputs)
            k4 = self._rate(t + h, x_now + h * k3, inputs)
            x_next = x_now + (h / 6.0) * (x_dot + 2.0 * (k2 + k3) + k4)
        return x_next if D is None else np.where(D, x_out, x_next)

    def _rate(self, t: float, x: np.ndarray, inputs: tuple) -> np.ndarray:
        """The continuous loops' ``ẋ`` at an RK4 stage (zero on a discrete loop's entries)."""
        x_out = self._evaluate(t, x, *inputs)[2]
        return x_out if self._discrete is None else np.where(self._discrete, 0.0, x_out)

    def _encoders_at(
        self, s: float, now: tuple[float, np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(q, θ̇)`` at time ``s`` from the history and this tick's encoders ``now`` (not
        yet in it), linear between ticks (before the first tick: the first; older than the
        history: the oldest)."""
        if now[0] <= s + 1e-12:
            return now[1], now[2]
        newer = now
        hist = self._encoders
        for entry in reversed(hist):
            if entry[0] <= s + 1e-12:
                if s - entry[0] <= 1e-12:
                    return entry[1], entry[2]
                w = (s - entry[0]) / (newer[0] - entry[0])
                return (
                    entry[1] + w * (newer[1] - entry[1]),
                    entry[2] + w * (newer[2] - entry[2]),
                )
            newer = entry
        return newer[1], newer[2]

    def _predicted(self, s, q_s, v_s, p, p_time, now) -> np.ndarray:
        """The frame carried from its capture time to ``s``: ``p + Ĵ*(θ(s), p) (θ(s) −
        θ(t_j))`` (module docs); ``now`` this tick's encoders."""
        if p_time >= s - 1e-12:
            return p
        nk = self._nk
        J = self._cascade.feature_jacobian(s, q_s, v_s, p, self.x[:nk])
        if J is None:
            raise ValueError(
                "frame prediction needs a kinematic loop with a model of its feature "
                "Jacobian (feature_jacobian returns None)"
            )
        q_j = self._encoders_at(p_time, now)[0]
        out = p + J @ (q_s - q_j)
        if not out[2] > 0.0:
            raise StopSimulation(
                f"predicted area {out[2]:.3g} px² is not positive at t = {s + self.lag:.4f} s"
            )
        return out

    def _bind_evaluate(self) -> Callable | None:
        """:meth:`_evaluate` composed of the loops' compiled twins, bound once (the 1 kHz
        tick's hot path: no ``FeatureInput``, no ``compute`` dispatch, buffers allocated
        once), or None when a loop offers none (:meth:`KinematicController.kernel_step`,
        :meth:`DynamicController.kernel_step`) or a discrete-time loop is in the cascade (then
        the loops' ``compute`` runs). Each twin is its loop's ``compute`` to the bit
        (tests/test_digital.py)."""
        cascade = self._cascade
        kin, dyn = cascade.kinematic, cascade.dynamic
        if self._discrete is not None:
            return None
        kinematic = kin.kernel_step(cascade.reference)
        if kinematic is None:
            return None
        n, nk, lag = cascade.plant.n, self._nk, self.lag
        u, u_dot = kinematic.u, kinematic.u_dot  # the views the kinematic twin writes
        u_dyn = np.empty(n) if lag else u  # u + L u̇, what the dynamic loop tracks
        sigma, half_sum, half_difference, tau = np.empty((4, n))
        dynamic = dyn.kernel_step(u_dyn, u_dot, sigma, half_sum, half_difference, tau)
        if dynamic is None:
            return None
        f64, multiply, add = np.ascontiguousarray, np.multiply, np.add

        def evaluate(t, x, q, v, q_k, v_k, p, a_dot):
            x = f64(x, dtype=float)
            _, _, xk_dot, kdiag = kinematic(t - lag, x[:nk], q_k, v_k, p, a_dot)
            if lag:
                multiply(u_dot, lag, out=u_dyn)
                add(u_dyn, u, out=u_dyn)
            x_dot = np.empty(x.size)
            x_dot[:nk] = xk_dot
            dynamic(f64(q, dtype=float), f64(v, dtype=float), x[nk:], x_dot[nk:])
            ref = VelocityReference(u_dyn.copy(), u_dot.copy())
            return ref, tau.copy(), x_dot, kdiag, {"sigma": sigma.copy()}

        return evaluate

    def _evaluate(self, t, x, q, v, q_k, v_k, p, a_dot):
        """Both loops on held inputs: the kinematic one at ``t − L`` on ``(q_k, v_k)``, its
        command extrapolated by ``L u̇``; the dynamic one at ``t`` on ``(q, v)``."""
        nk = self._nk
        cascade, lag = self._cascade, self.lag
        ref, xk_dot, _, kdiag = cascade.kinematic_step(t - lag, q_k, v_k, p, a_dot, x[:nk])
        if lag:
            ref = VelocityReference(ref.u + lag * ref.u_dot, ref.u_dot)
        tau, xd_dot, ddiag = cascade.dynamic_step(t, q, v, ref, x[nk:])
        x_dot = np.concatenate([np.asarray(xk_dot, float), np.asarray(xd_dot, float)])
        return ref, np.asarray(tau, float), x_dot, kdiag, ddiag
