"""The controller plugin API: kinematic-loop and dynamic-loop interfaces.

The cascade (paper Section 3) splits visual servoing into two loops:

* a **kinematic loop** maps image features to a joint-velocity reference ``u`` (rad/s) and
  its rate ``u̇`` (rad/s²): ``ṗ_v = J*(θ, p_v)(u + σ)`` with ``σ = θ̇ − u`` the dynamic loop's
  tracking error (eq. 26);
* a **dynamic loop** maps ``(θ, θ̇, u, u̇)`` to joint torques ``τ`` (N·m) so that ``σ → 0``
  (eq. 19-22 with ``θ̇_r = u``, ``θ̈_r = u̇``).

Every controller **declares** its continuous state as named :class:`StateBlock` s with initial
values, and **computes** ``(command, state derivative, diagnostics)`` as a pure function of
``(t, x, inputs)``, where ``x`` is its own slice of the flat state the runner owns. No hidden
mutable state: an ODE solver evaluates trial points, rejects steps and interpolates, so
``compute`` must give the same outputs for the same arguments, always.

**Discrete-time controllers.** A controller whose law is written in discrete time (a law
designed for a sampled camera, a digital filter) sets ``time_domain = "discrete"``: its
``compute`` then returns the state after one control period, ``x⁺ = x_{k+1}``, instead of the
derivative ``ẋ``; the period ``T`` [s] is :attr:`ControllerContext.period`. It runs only at a
controller rate (``simulation.controller_rate``, or the stepping API
:class:`~vservo.simulation.digital.DigitalController`), where the digital controller takes
``x⁺`` as its next state — a continuous loop in the same cascade is integrated over the period
as before. In continuous time it is refused with a message. ``compute`` stays a pure function
of ``(t, x, inputs)``: ``x`` is the state at the tick.

Lifecycle (scikit-learn / ros2_control style): ``__init__`` only stores parameters (so
:meth:`Controller.get_params` / :meth:`Controller.set_params` / :meth:`Controller.clone` work);
:meth:`Controller.configure` validates them against the robot it will drive and sets derived
attributes (trailing underscore) once, before any run.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np

from vservo.errors import ParameterError, SingularJacobianError, StopSimulation
from vservo.model.robot import Robot

__all__ = [
    "Controller",
    "ControllerContext",
    "DynamicController",
    "DynamicInput",
    "FeatureInput",
    "KinematicController",
    "ParameterError",
    "SingularJacobianError",
    "StateBlock",
    "StateLayout",
    "StopSimulation",
    "VelocityReference",
    "rate_along_known_rates",
]


@dataclass(frozen=True)
class StateBlock:
    """A named block of a controller's continuous state.

    Attributes
    ----------
    name : str
        Unique across the cascade (it names the recorded signal, e.g. ``"a_perp"``).
    initial : np.ndarray
        Initial value, 1-D.
    """

    name: str
    initial: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "initial", np.atleast_1d(np.asarray(self.initial, float)))
        if self.initial.ndim != 1:
            raise ValueError(f"state block {self.name!r}: initial value must be 1-D")

    @property
    def size(self) -> int:
        return self.initial.size


@dataclass(frozen=True)
class StateLayout:
    """Where a controller's declared state blocks sit in its flat state ``x``: named views
    instead of hand-written offsets (``p_xyo, a_perp, a_z = self.layout_.split(x)``).

    Build it at the end of ``configure`` with :meth:`of` (the block sizes are known then) and
    keep it; :meth:`split` costs one slice per block.
    """

    names: tuple[str, ...]
    slices: tuple[slice, ...]

    @classmethod
    def of(cls, blocks: list[StateBlock]) -> StateLayout:
        """The layout of ``blocks``, in order (as :meth:`Controller.initial_state` stacks them)."""
        slices, start = [], 0
        for block in blocks:
            slices.append(slice(start, start + block.size))
            start += block.size
        return cls(tuple(b.name for b in blocks), tuple(slices))

    @property
    def size(self) -> int:
        """The length of the flat state."""
        return self.slices[-1].stop if self.slices else 0

    def split(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """``x`` cut into the blocks (views of ``x``), in declaration order."""
        return tuple(x[s] for s in self.slices)

    def named(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """``x`` as ``{block name: view}``."""
        return dict(zip(self.names, self.split(x), strict=True))


@dataclass(frozen=True)
class ControllerContext:
    """What a controller may know when it is configured.

    Attributes
    ----------
    robot : Robot
        The **nominal** robot model (what the controller believes), never the plant.
    initial_features : np.ndarray, optional
        The measured features at t = 0 (e.g. to start an observer there): ``[x_c, y_c, a_c]``
        for the sphere, ``[u_0, v_0, ...]`` for image points.
    scene : PointScene, optional
        For image-point loops: the camera mounts, intrinsics and target points as the
        controller believes them, on the nominal robot (:class:`~vservo.model.scene.PointScene`).
    q0 : np.ndarray, optional
        The measured joint positions at t = 0 [rad].
    camera_frame : str
        For sphere loops: the frame the camera is fixed in (``"universe"``, the world, unless
        it rides the arm: then the target's kinematics relative to that frame replace the
        world ones, :meth:`~vservo.model.robot.Robot.target_kinematics` with ``frame_id``).
    period : float, optional
        The control period ``T`` [s] when the cascade runs at a controller rate (sampled-data
        control, the stepping API); None in continuous time. A discrete-time controller
        (``time_domain = "discrete"``) always gets one.
    """

    robot: Robot
    initial_features: np.ndarray | None = None
    scene: Any = None
    q0: np.ndarray | None = None
    camera_frame: str = "universe"
    period: float | None = None

    @property
    def n(self) -> int:
        return self.robot.n


class FeatureInput(NamedTuple):
    """Inputs of a kinematic loop at time ``t``, whatever its features.

    ``s`` (m,) are the measured features in their model's units (the sphere's ``[x_c, y_c,
    a_c]`` [px, px, px²], image points' ``[u_0, v_0, u_1, ...]`` [px], a plugin model's);
    ``s_d``, ``s_d_dot``, ``s_d_ddot`` the reference features and their first two
    derivatives; ``q`` [rad] and ``v`` [rad/s] the measured joints; ``s_rate`` (m,) the rates
    of the features the sensor measures, NaN for the others, or None when it measures none
    (the sphere's area rate ``ȧ_c``, Remark 4; nothing for image points). No image velocity
    ``ṡ`` is ever given.

    A sphere loop may read its features by their names: :attr:`p_xy` ``= s[:2]``, :attr:`a`
    ``= s[2]``, :attr:`a_dot` ``= s_rate[2]`` and :attr:`p_d`, :attr:`p_d_dot`,
    :attr:`p_d_ddot` for the reference; :meth:`sphere` builds its input from them.
    """

    q: np.ndarray
    v: np.ndarray
    s: np.ndarray
    s_d: np.ndarray
    s_d_dot: np.ndarray
    s_d_ddot: np.ndarray
    s_rate: np.ndarray | None = None

    @classmethod
    def sphere(cls, q, v, p_xy, a, a_dot, p_d, p_d_dot, p_d_ddot) -> FeatureInput:
        """The input of a sphere loop from the centroid ``p_xy`` [px], area ``a`` [px²], area
        rate ``a_dot`` [px²/s] and the reference ``p_d``, ``ṗ_d``, ``p̈_d``."""
        s = np.array((p_xy[0], p_xy[1], a), dtype=float)
        return cls(q, v, s, p_d, p_d_dot, p_d_ddot, np.array((np.nan, np.nan, a_dot), float))

    @property
    def p_xy(self) -> np.ndarray:
        """The sphere's measured centroid ``[x_c, y_c]`` [px] (a view of ``s``)."""
        return self.s[:2]

    @property
    def a(self) -> float:
        """The sphere's measured area ``a_c`` [px²]."""
        return float(self.s[2])

    @property
    def a_dot(self) -> float:
        """The sphere's measured area rate ``ȧ_c`` [px²/s]."""
        return float(self.s_rate[2])

    @property
    def p_d(self) -> np.ndarray:
        """The sphere's reference features ``[x_d, y_d, a_d]`` (``s_d``)."""
        return self.s_d

    @property
    def p_d_dot(self) -> np.ndarray:
        """``ṗ_d`` (``ṡ_d``)."""
        return self.s_d_dot

    @property
    def p_d_ddot(self) -> np.ndarray:
        """``p̈_d`` (``s̈_d``)."""
        return self.s_d_ddot

    def known_rates(self) -> np.ndarray | None:
        """``s_rate`` with 0 where no rate is measured (the measured features held there), or
        None when none is."""
        if self.s_rate is None:
            return None
        return np.where(np.isnan(self.s_rate), 0.0, self.s_rate)


class VelocityReference(NamedTuple):
    """Kinematic-loop command: joint-velocity reference ``u`` [rad/s] and its rate [rad/s²]."""

    u: np.ndarray
    u_dot: np.ndarray


class DynamicInput(NamedTuple):
    """Inputs of a dynamic loop: measured joints and the kinematic loop's reference."""

    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    u_dot: np.ndarray


class Controller(ABC):
    """Common base of both loops: parameters, configuration and state declaration."""

    loop: ClassVar[str] = ""
    """``"kinematic"`` or ``"dynamic"``."""
    time_domain: ClassVar[str] = "continuous"
    """``"continuous"`` (``compute`` returns ``ẋ``) or ``"discrete"`` (it returns the state after
    one period, ``x⁺``; module docstring)."""

    # ----------------------------------------------------------- parameters
    @classmethod
    def init_parameters(cls) -> dict[str, inspect.Parameter]:
        """The constructor's named parameters, with those it forwards through ``**kwargs``.

        A subclass that adds parameters and passes the rest on,
        ``def __init__(self, a_perp0, a_z0, u_max=1.0, **kwargs)`` calling
        ``super().__init__(a_perp0, a_z0, **kwargs)``, has its own parameters followed by
        those of the next ``__init__`` up the MRO (and so on while each takes ``**kwargs``).
        """
        found: dict[str, inspect.Parameter] = {}
        for klass in cls.__mro__:
            init = klass.__dict__.get("__init__")
            if init is None or klass is object:
                continue
            forwards = False
            for name, p in list(inspect.signature(init).parameters.items())[1:]:  # no self
                if p.kind is p.VAR_KEYWORD:
                    forwards = True
                elif p.kind is not p.VAR_POSITIONAL:
                    found.setdefault(name, p)
            if not forwards:
                break
        return found

    @classmethod
    def param_names(cls) -> list[str]:
        """Constructor parameter names (the keys accepted under ``params:`` in YAML), those
        forwarded through ``**kwargs`` included (:meth:`init_parameters`)."""
        return list(cls.init_parameters())

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters as stored (``__init__`` stores each one unchanged; a
        parameter forwarded through ``**kwargs`` is stored by the class that takes it)."""
        return {name: getattr(self, name) for name in self.param_names()}

    def set_params(self, **params: Any) -> Controller:
        """Set constructor parameters; call :meth:`configure` again before the next run."""
        valid = self.param_names()
        for name, value in params.items():
            if name not in valid:
                raise ParameterError(name, f"unknown parameter; valid: {', '.join(valid)}")
            setattr(self, name, value)
        return self

    def clone(self) -> Controller:
        """A new, unconfigured controller with the same parameters."""
        return type(self)(**self.get_params())

    # ----------------------------------------------------------- lifecycle
    @abstractmethod
    def configure(self, ctx: ControllerContext) -> None:
        """Validate parameters against ``ctx.robot`` and set derived attributes.

        Raise :class:`ParameterError` naming the parameter on invalid input.
        """

    @abstractmethod
    def state_blocks(self) -> list[StateBlock]:
        """The continuous state, in the order of the flat vector ``x`` given to ``compute``."""

    def true_state(self, plant: Robot, camera: Any, beta: float) -> dict[str, np.ndarray]:
        """True values of state blocks that estimate physical parameters, for reporting.

        ``camera`` is the true :class:`~vservo.model.camera.Camera`, or for an image-point loop the
        true :class:`~vservo.model.scene.PointScene` (``beta`` is then None).

        Called by the runner after configuration to record what the estimates should
        converge to; never used by the control law. Default: nothing to report.
        """
        return {}

    def state_size(self) -> int:
        return sum(block.size for block in self.state_blocks())

    def initial_state(self) -> np.ndarray:
        blocks = self.state_blocks()
        return np.concatenate([b.initial for b in blocks]) if blocks else np.zeros(0)

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({params})"


def rate_along_known_rates(
    u_of: Any, t: float, x: np.ndarray, inp: FeatureInput, x_dot: np.ndarray, h: float = 1e-6
) -> np.ndarray:
    """``u̇`` by a central difference of ``u`` along the rates known without image velocity.

    ``[u(s + h ṡ) − u(s − h ṡ)] / 2h`` with ``s = (t, q, x, s, s_d, ṡ_d)`` moving along
    ``ṡ = (1, θ̇, ẋ, ṡ_known, ṡ_d, s̈_d)``, ``ṡ_known`` the feature rates the sensor measures
    (:meth:`FeatureInput.known_rates`: the sphere's ȧ_c) and 0 for the others: the measured
    centroid or points are held (their rate is the image velocity, which a kinematic loop never
    gets). Exact to O(h²) for a ``u`` that depends on those features only through the
    controller's own state (an observer, a filter).

    Parameters
    ----------
    u_of : callable
        ``u_of(t, x, inp) -> u`` (n,), the control law without its rate (so a controller's
        ``compute`` can call this for its own ``u̇``).
    t, x, inp
        As for :meth:`KinematicController.compute`.
    x_dot : (len(x),) ndarray
        The controller's state derivative at ``(t, x, inp)``.
    h : float
        Step [s] of the difference.
    """
    us = []
    known = inp.known_rates()
    for sign in (1.0, -1.0):
        e = sign * h
        shifted = inp._replace(
            q=inp.q + e * inp.v,
            s=inp.s if known is None else inp.s + e * known,
            s_d=inp.s_d + e * inp.s_d_dot + 0.5 * e * e * inp.s_d_ddot,
            s_d_dot=inp.s_d_dot + e * inp.s_d_ddot,
        )
        us.append(np.asarray(u_of(t + e, x + e * x_dot, shifted), float))
    return (us[0] - us[1]) / (2.0 * h)


class KinematicController(Controller):
    """Kinematic loop: features and joints → joint-velocity reference ``(u, u̇)``.

    Subclasses implement :meth:`compute`. ``u̇`` must be computed without image velocity:
    from the controller's own state rates, the measured ``θ̇`` and ``ȧ_c`` and the reference
    derivatives — in closed form, or with :func:`rate_along_known_rates` (a directional
    difference along those rates) for a plugin that has no closed form.
    ``vservo.testing.check_controller`` checks the ``u̇`` a controller returns against that
    difference; a loop whose ``u`` depends on the measured centroid directly (not through its
    own state) can only approximate ``u̇`` and declares ``u_dot_exact = False``.
    """

    loop = "kinematic"
    features: ClassVar[str] = "sphere"
    """What the loop consumes (its :class:`FeatureInput`'s ``s``): ``"sphere"`` (the centroid
    and area of a sphere), ``"points"`` (image points), a plugin feature model's kind,
    or ``"any"`` point-target model (:meth:`consumes`); the runner refuses a loop whose
    features the experiment's target does not give."""
    u_dot_exact: ClassVar[bool] = True
    """``u̇`` is the exact rate of ``u`` along the known rates (checked by check_controller)."""
    camera_mounts: ClassVar[bool] = False
    """A sphere loop that handles a camera on a robot frame (``ControllerContext.camera_frame``);
    the runner refuses the others with such a camera."""

    @classmethod
    def consumes(cls, kind: str) -> bool:
        """Whether the loop servoes on features of ``kind`` (a feature model's
        :attr:`~vservo.model.features.FeatureModel.kind`): its own :attr:`features`, or any
        kind for a loop that declares ``features = "any"`` (it reads the model's interaction
        matrix, :class:`~vservo.controllers.feature_ibvs.FeatureIBVS`)."""
        return cls.features in (kind, "any")

    @abstractmethod
    def compute(
        self, t: float, x: np.ndarray, inp: FeatureInput
    ) -> tuple[VelocityReference, np.ndarray, dict[str, Any]]:
        """Evaluate the loop.

        Parameters
        ----------
        t : float
            Time [s].
        x : np.ndarray
            This controller's state (blocks concatenated as declared). Do not modify.
        inp : FeatureInput
            Measurements and reference.

        Returns
        -------
        command : VelocityReference
            ``u`` and ``u̇``, each (n,).
        x_dot : np.ndarray
            State derivative, same shape as ``x`` (a discrete-time controller: the state after
            one period, ``x⁺``).
        diagnostics : dict
            Named signals worth recording (arrays or floats); recorded at output times.
        """

    def feature_jacobian(self, t: float, x: np.ndarray, inp: FeatureInput) -> np.ndarray | None:
        """The loop's estimate ``Ĵ*(θ, p)`` (3×n) of the feature Jacobian ``ṗ = J* θ̇``
        [px/rad, px/rad, px²/rad] at the measured features, or None (the default: no model).

        A digital controller with frame prediction uses it to carry a camera frame from its
        capture time to the tick along the measured joint motion, ``p̂ = p + Ĵ* Δθ``
        (:mod:`vservo.simulation.digital`); asking for prediction with a loop that returns None is
        an
        error.
        """
        return None

    def kernel_step(self, reference: Any) -> Callable | None:
        """The loop's compiled twin for a digital controller's tick, or None (the default: the
        tick calls :meth:`compute`).

        A loop that has one returns ``step(t, x, q, v, p, a_dot) -> (u, u̇, ẋ, diagnostics)``
        with its buffers and its ``reference`` bound once: the same numbers as :meth:`compute`
        on the same inputs, to the bit, with ``x`` float64 and C-contiguous. ``u`` and ``u̇``
        are views of its output, rewritten at each call, and also the step's attributes
        ``step.u``, ``step.u_dot``, so that the dynamic loop's twin can be bound to them. It
        decides itself whether it applies (its kernel is built, its options are ones the kernel
        has, its law is not overridden by a subclass), so the simulator never asks which class
        it is.
        """
        return None

    def offers_cascade_kernel(self) -> bool:
        """Whether the compiled continuous cascade (:mod:`vservo.simulation.compiled`) may run
        this loop through the sphere cascade kernel of ``vservo/_kernels.c``; False here."""
        return False


class DynamicController(Controller):
    """Dynamic loop: ``(θ, θ̇, u, u̇)`` → joint torques ``τ`` [N·m]."""

    loop = "dynamic"

    def kernel_step(
        self,
        u: np.ndarray,
        u_dot: np.ndarray,
        sigma: np.ndarray,
        half_sum: np.ndarray,
        half_difference: np.ndarray,
        tau: np.ndarray,
        fill: bool = True,
    ) -> Callable | None:
        """The loop's compiled twin, ``step(q, v, x, ẋ)`` writing ``tau`` and ``ẋ`` from the
        bound buffers ``u``, ``u̇`` (and, when ``fill`` is False, ``σ = v − u`` and
        ``(v ± u)/2``, which the caller then writes before each call), or None (the default:
        the simulator calls :meth:`compute`). The loop decides whether it applies."""
        return None

    @abstractmethod
    def compute(
        self, t: float, x: np.ndarray, inp: DynamicInput
    ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
        """Evaluate the loop: returns ``(tau (n,), x_dot, diagnostics)``; see
        :meth:`KinematicController.compute` for the conventions."""
