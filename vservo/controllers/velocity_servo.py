"""A velocity-controlled robot (Remark 5): joint-velocity commands through an embedded servo.

Many industrial arms accept joint-velocity commands only; their drive electronics close a
fast inner loop. This "dynamic loop" models that robot: ``u`` is the velocity command and the
robot's **embedded servo** makes ``θ̇`` follow it, either

* ideally (``time_constant = 0``): exact tracking of the reference acceleration with a fast
  σ feedback, ``θ̈ = u̇ − σ / τ_min``, i.e.

      τ = M̂ (u̇ − σ / τ_min) + Ĉ θ̇ + ĝ,     σ̇ = −σ / τ_min

  (``θ̇ = u`` exactly when ``σ(0) = 0``, which is the paper's ``θ̇ = u`` assumption); or
* through a first-order lag of time constant ``T > 0``, ``θ̈ = (u − θ̇) / T``, i.e.

      τ = M̂ (u − θ̇) / T + Ĉ θ̇ + ĝ          (u̇ is not used: the servo only sees u).

The torque is computed with the **nominal** robot model (``M̂, Ĉ, ĝ``; one Pinocchio rnea
call), standing in for the robot's own servo: it is exact only when nominal = plant, which is
the meaning of "a robot that takes velocity commands". No controller state.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vservo.controllers._dynamic import NominalDynamics
from vservo.controllers.base import (
    ControllerContext,
    DynamicController,
    DynamicInput,
    ParameterError,
    StateBlock,
)

__all__ = ["VelocityServo"]


class VelocityServo(DynamicController):
    """A robot taking joint-velocity commands: ``θ̇ → u`` ideally or through a lag (module docs).

    Parameters
    ----------
    time_constant : float
        ``T`` [s] of the first-order servo ``θ̈ = (u − θ̇)/T``; ``0`` for ideal tracking.
    tau_min : float
        Time constant [s] of the σ feedback in the ideal mode (``σ̇ = −σ/τ_min``); ignored
        when ``time_constant > 0``. Keep it a few integration steps long.
    """

    def __init__(self, time_constant: float = 0.0, tau_min: float = 0.01) -> None:
        self.time_constant = time_constant
        self.tau_min = tau_min

    def configure(self, ctx: ControllerContext) -> None:
        for name in ("time_constant", "tau_min"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError) as exc:
                raise ParameterError(name, f"expected a number [s], got {value!r}") from exc
            if not np.isfinite(value) or value < 0.0 or (name == "tau_min" and value == 0.0):
                bound = "> 0" if name == "tau_min" else ">= 0"
                raise ParameterError(name, f"must be finite and {bound} s, got {value}")
        self.lag_ = float(self.time_constant) > 0.0
        self.rate_ = 1.0 / float(self.time_constant if self.lag_ else self.tau_min)
        self.dynamics_ = NominalDynamics(ctx.robot)

    def state_blocks(self) -> list[StateBlock]:
        return []

    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        sigma = inp.v - inp.u
        if self.lag_:
            accel = -self.rate_ * sigma
        else:
            accel = inp.u_dot - self.rate_ * sigma
        tau = self.dynamics_.inverse(inp.q, inp.v, accel)
        return tau, np.zeros(0), {"sigma": sigma}
