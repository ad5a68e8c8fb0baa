"""The exceptions every layer raises: a bottom module that imports nothing of vservo.

:class:`StopSimulation` ends a run cleanly from anywhere inside a right-hand side or a tick (a
controller, a sensor, an integrator, a recorder); :class:`SingularJacobianError` is the stop of
a kinematic law whose Jacobian lost rank; :class:`ParameterError` names the controller parameter
a config error is about. They live here, below the model, so the simulation and the integrators
need not import the controller API to stop a run.
"""

from __future__ import annotations

__all__ = ["ParameterError", "SingularJacobianError", "StopSimulation"]


class ParameterError(ValueError):
    """A controller parameter is invalid.

    ``param`` names it and ``loop`` (set by the runner) says which loop it belongs to, so
    config errors can point at ``kinematic_loop.params.<param>``.
    """

    def __init__(self, param: str, message: str, loop: str = "") -> None:
        super().__init__(f"{param}: {message}")
        self.param = param
        self.detail = message
        self.loop = loop


class StopSimulation(Exception):
    """Raised inside a right-hand side to end a run cleanly; ``reason`` is reported."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class SingularJacobianError(StopSimulation):
    """The estimated feature Jacobian Ĵ* lost rank: the kinematic control law is undefined."""
