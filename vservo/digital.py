"""The cascade as a digital controller: one call per control tick, the same code in simulation
and on a robot.

A :class:`DigitalController` holds the controllers' discrete state (observer, estimates,
filters) and, at each tick ``t_k = k T_c``, takes what a real controller has — the time, the
joint encoders ``(q, θ̇)`` and the latest camera measurement ``[x, y, a]`` (with its area rate,
or none) — evaluates the kinematic then the dynamic loop (the runner's one evaluation,
``CascadeRunner._loops``) and returns the command to hold until the next tick. Its own state
advances over the period with the inputs held: forward Euler (``"euler"``, what a real digital
controller runs) or classical RK4 with the reference at the stage times (``"rk4"``).

The realistic runner (:class:`~vservo.sampled.SampledCascadeRunner`) drives the plant
simulation with this object, so what is simulated is what a robot would run::

    ctrl = DigitalController.from_experiment(load_experiment("my.yaml"), rate=1000.0)
    while running:
        cmd = ctrl.step(t, q, v, features)   # features = [x px, y px, a px²] from the camera
        send_torque(cmd.tau)

With ``area_rate_filter`` set the area rate is a dirty derivative of the measured area (a
first-order filter of time constant ``T_f`` [s]): ``ȧ ≈ (a − w) / T_f``, ``ẇ = (a − w) / T_f``,
for a camera that gives no area rate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from vservo.controllers.base import StopSimulation

__all__ = ["INTEGRATIONS", "Command", "DigitalController"]

INTEGRATIONS = ("euler", "rk4")


@dataclass(frozen=True)
class Command:
    """What one tick returns (held until the next tick).

    ``u``, ``u_dot`` the joint-velocity reference [rad/s, rad/s²]; ``tau_cmd`` the dynamic
    loop's torque and ``tau`` the one to apply (after saturation) [N·m]; ``x`` the controller
    state the tick used; ``a_dot`` the area rate it used [px²/s]; diagnostics per loop.
    """

    u: np.ndarray
    u_dot: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    a_dot: float
    kinematic_diagnostics: dict[str, Any]
    dynamic_diagnostics: dict[str, Any]


class DigitalController:
    """The kinematic + dynamic loops run at a fixed rate with held inputs (module docs).

    Parameters
    ----------
    loops : callable
        ``loops(t, q, v, p_v, a_dot, x_kinematic, x_dynamic)`` → ``(ref, tau, ẋ_k, ẋ_d, p_d,
        kdiag, ddiag)``, the runner's ``_loops``.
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
    """

    def __init__(
        self,
        loops: Callable,
        x0: np.ndarray,
        n_kinematic: int,
        rate: float,
        integration: str = "euler",
        area_rate_filter: float | None = None,
        saturate: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        if integration not in INTEGRATIONS:
            raise ValueError(
                f"integration {integration!r} is not one of: {', '.join(INTEGRATIONS)}"
            )
        if not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"rate must be > 0 Hz, got {rate}")
        self._loops = loops
        self._nk = int(n_kinematic)
        self.period = 1.0 / float(rate)
        self.integration = integration
        self.area_rate_filter = area_rate_filter
        self._saturate = saturate or (lambda tau: tau)
        self.x = np.asarray(x0, float).copy()
        self._w: float | None = None  # the area filter's state
        self.ticks = 0

    @classmethod
    def from_experiment(
        cls, exp: Any, rate: float | None = None, integration: str | None = None
    ) -> DigitalController:
        """The controller of an experiment, configured as its run would be (its nominal robot,
        priors, gains, saturation); ``rate`` defaults to ``simulation.controller_rate``."""
        runner = exp.runner()
        rate = rate or exp.controller_rate
        if rate is None:
            raise ValueError("give the control rate [Hz] (the experiment has no controller_rate)")
        n = exp.plant.n
        x0 = runner.initial_state()[2 * n :]
        sensing = getattr(runner, "sensing", None)
        filtered = sensing is not None and sensing.area_rate == "filtered"
        return cls(
            runner._loops,
            x0,
            runner._sk.stop - runner._sk.start,
            rate,
            integration or exp.controller_integration,
            sensing.area_rate_filter if filtered else None,
            getattr(runner, "_saturate", None),
        )

    def step(
        self, t: float, q: np.ndarray, v: np.ndarray, p: np.ndarray, a_dot: float | None = None
    ) -> Command:
        """One control tick at time ``t`` [s] with encoders ``q, v`` and the latest features
        ``p = [x, y, a]`` [px, px, px²] (and their area rate [px²/s] unless filtered).

        Raises
        ------
        StopSimulation
            A loop stops the run (e.g. a singular Ĵ*), or the command or state is not finite.
        """
        h = self.period
        if self.area_rate_filter is not None:
            T_f = self.area_rate_filter
            a_m = float(p[2])
            w = a_m if self._w is None else self._w
            a_dot = (a_m - w) / T_f
            self._w = w + h * (a_m - w) / T_f
        elif a_dot is None:
            raise ValueError("a_dot is needed unless the controller filters the area rate")
        x_now = self.x
        ref, tau, x_dot, kdiag, ddiag = self._evaluate(t, x_now, q, v, p, a_dot)
        if self.integration == "euler":
            x_next = x_now + h * x_dot
        else:
            k2 = self._evaluate(t + 0.5 * h, x_now + 0.5 * h * x_dot, q, v, p, a_dot)[2]
            k3 = self._evaluate(t + 0.5 * h, x_now + 0.5 * h * k2, q, v, p, a_dot)[2]
            k4 = self._evaluate(t + h, x_now + h * k3, q, v, p, a_dot)[2]
            x_next = x_now + (h / 6.0) * (x_dot + 2.0 * (k2 + k3) + k4)
        if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(x_next))):
            raise StopSimulation(f"non-finite controller output at t = {t:.4f} s")
        self.x = x_next
        self.ticks += 1
        return Command(
            np.asarray(ref.u, float),
            np.asarray(ref.u_dot, float),
            tau,
            self._saturate(tau),
            x_now,
            float(a_dot),
            kdiag,
            ddiag,
        )

    def _evaluate(self, t, x, q, v, p, a_dot):
        nk = self._nk
        ref, tau, xk_dot, xd_dot, _, kdiag, ddiag = self._loops(
            t, q, v, p, float(a_dot), x[:nk], x[nk:]
        )
        x_dot = np.concatenate([np.asarray(xk_dot, float), np.asarray(xd_dot, float)])
        return ref, np.asarray(tau, float), x_dot, kdiag, ddiag
