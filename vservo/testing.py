"""Conformance checker for controllers (scikit-learn ``check_estimator`` style).

Run it on your own :class:`~vservo.controllers.base.KinematicController` or
:class:`~vservo.controllers.base.DynamicController` subclass before plugging it into a cascade::

    from vservo.testing import check_controller
    check_controller(MyController, params={"gain": 2.0})      # a class and its parameters
    check_controller(MyController(gain=2.0))                  # or an instance
    check_controller(MyController, params=..., experiment="paper_3r.yaml")  # near its start

Checks, in order (each failure raises ``AssertionError``
whose message starts with ``check_controller[<check>]``):

``loop``
    The class subclasses ``KinematicController`` or ``DynamicController`` and ``loop`` agrees.
``init_stores_params``
    ``__init__`` stores each parameter unchanged and sets no derived (trailing ``_``) attribute.
``params_roundtrip``
    ``get_params`` has exactly the constructor's parameters; ``set_params(**get_params())``
    changes nothing; ``clone()`` is a new, unconfigured object with equal parameters.
``configure``
    ``configure`` succeeds against the robot and is idempotent (configuring again gives the same
    state blocks).
``state_spec``
    ``state_blocks()`` returns :class:`StateBlock` s with unique names that do not clash with the
    runner's signals; ``initial_state()`` is finite and its size is the sum of the blocks'.
``dimensions``
    At random valid inputs, ``compute`` returns ``u``/``u̇`` (kinematic) or ``τ`` (dynamic) of
    shape (n,), a state derivative of the state's shape and a ``dict`` of diagnostics with names
    that do not clash with recorded signals.
``finite``
    Those outputs are finite.
``purity``
    ``compute`` does not modify its inputs (they are passed read-only), gives bit-identical
    outputs for the same arguments, whatever was evaluated in between, and the same outputs as a
    freshly configured clone (no hidden state carried between calls).
``u_dot`` (continuous-time kinematic loops with ``u_dot_exact``)
    The returned ``u̇`` equals the rate of ``u`` along the rates known without image velocity
    (:func:`~vservo.controllers.base.rate_along_known_rates`: t, θ̇, the controller's ẋ, ȧ_c,
    the reference derivatives) to a relative 1e-5 — a hand-derived ``u̇`` is the likeliest
    plugin bug. Every component of ``u`` that is not identically 0 must move at one sample at
    least, so a saturation active at every sample cannot hide a wrong ``u̇``. ``u_dot_exact``
    is read from the configured instance: a loop exact for some option values only may make
    it a property.
``u_dot_model`` (continuous-time kinematic loops without ``u_dot_exact``)
    Such a loop models the image velocity it is not given; where its belief is the truth the
    returned ``u̇`` equals the rate of ``u`` along the true motion (the measured features moving
    too) to a relative 1e-4. Run when the loop as given meets it (its belief is the harness's
    truth); then every option value below must meet it too.
``yaml_roundtrip``
    ``yaml.safe_load(yaml.safe_dump(get_params()))`` builds a controller that, once configured,
    has the same state and gives the same outputs (so a sweep or a config file can rebuild it).
``true_state``
    ``true_state`` names only existing blocks, with their sizes.
``options``
    Every value of an option the class documents numpy style (a docstring line ``name :
    {"a", "b"}``, :func:`documented_options`; or ``options=``) passes the checks from
    ``configure`` to ``true_state``; a failure names the value (``[with name='b']``). A value
    ``configure`` refuses with a ``ParameterError`` (not for this robot or target) is left out.

A discrete-time controller (``time_domain = "discrete"``) is configured with a 1 ms period
(``ControllerContext.period``), and its state output (``x⁺``, not ``ẋ``) is checked for shape,
finiteness and purity like a derivative; its ``u̇`` is its own claim about the held command,
not checked.

Inputs (``n_samples`` per configuration, cycling through the scales 1, 0.1 and 0.01 of the
offsets and rates below, so that a saturation is inactive at some): joint positions near a
nominal configuration (the paper's ``[0, −π/4, π/2]`` for a 3-joint arm, else a seeded random
one), random joint velocities, features measured by a camera 1 m above the target looking
down (``R = R_x(π)``, the paper's placement) and a reference a few pixels away with random
derivatives. A loop on a point target (``features = "points"``, or a plugin kind) sees the four
corners of a 10 cm square on the target frame through the same camera and a feature model of
its kind (``ImagePoints``; for a plugin kind a registered model of it, or ``features=``), and
is configured with that scene. With ``experiment=`` the inputs are about that experiment's
operating point instead, at the same scales: its initial joints and controller state, its
reference over the first ``scale`` of the run, its camera or scene under ideal sensing, its
nominal robot (the smallest scale is the operating point itself, to 1 %).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import re
import warnings
from typing import Any

import numpy as np
import yaml

from vservo.controllers.base import (
    Controller,
    ControllerContext,
    DynamicController,
    DynamicInput,
    FeatureInput,
    KinematicController,
    ParameterError,
    StateBlock,
    rate_along_known_rates,
)
from vservo.model.camera import Camera, rotation_from_sequence
from vservo.model.features import FEATURE_MODELS, FeatureModel, square_corners
from vservo.model.mounts import WORLD_FRAME, CameraMount, TargetMount
from vservo.model.robot import TARGET_FRAME, Robot
from vservo.model.scene import PointScene
from vservo.simulation.runner import RESERVED, RESERVED_POINTS

__all__ = ["check_controller", "documented_options"]

_PAPER_Q0 = (0.0, -math.pi / 4, math.pi / 2)
_BETA = 0.1


DISCRETE_PERIOD = 1e-3
"""The control period [s] a discrete-time controller is checked with."""


def _fail(check: str, message: str) -> AssertionError:
    return AssertionError(f"check_controller[{check}]: {message}")


def _equal(a: Any, b: Any) -> bool:
    """Structural equality of parameter values (arrays, nested lists/tuples/dicts)."""
    if isinstance(a, dict) or isinstance(b, dict):
        return (
            isinstance(a, dict)
            and isinstance(b, dict)
            and a.keys() == b.keys()
            and all(_equal(a[k], b[k]) for k in a)
        )
    if isinstance(a, (list, tuple, np.ndarray)) or isinstance(b, (list, tuple, np.ndarray)):
        try:
            x, y = np.asarray(a), np.asarray(b)
        except (ValueError, TypeError):
            return False
        if x.dtype == object or y.dtype == object:
            return (
                len(a) == len(b)
                and isinstance(b, (list, tuple, np.ndarray))
                and all(_equal(u, v) for u, v in zip(a, b, strict=True))
            )
        return x.shape == y.shape and bool(np.all((x == y) | ((x != x) & (y != y))))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    try:
        return bool(a == b)
    except Exception:  # an exotic __eq__ counts as unequal
        return False


def _outputs_equal(o1, o2) -> bool:
    cmd1, xd1, d1 = o1
    cmd2, xd2, d2 = o2
    if isinstance(cmd1, tuple):
        same_cmd = all(
            np.array_equal(a, b, equal_nan=True) for a, b in zip(cmd1, cmd2, strict=True)
        )
    else:
        same_cmd = np.array_equal(cmd1, cmd2, equal_nan=True)
    return (
        same_cmd
        and np.array_equal(xd1, xd2, equal_nan=True)
        and d1.keys() == d2.keys()
        and all(np.array_equal(np.asarray(d1[k]), np.asarray(d2[k]), equal_nan=True) for k in d1)
    )


def _read_only(value):
    if isinstance(value, np.ndarray):
        value = value.copy()
        value.setflags(write=False)
    return value


def _frozen(inp):
    return type(inp)(*(_read_only(v) for v in inp))


def _snapshot(inp):
    return [None if v is None else np.array(v, copy=True) for v in inp]


def _same_input(a, b) -> bool:
    """One input field unchanged (NaN where a rate is not measured equals NaN)."""
    if a is None or b is None:
        return a is b
    return np.array_equal(a, b, equal_nan=True)


class _Harness:
    """Random valid inputs for one robot (see the module docstring)."""

    def __init__(self, robot: Robot, seed: int, features: Any = None) -> None:
        self.robot = robot
        self.n = robot.n
        self.rng = np.random.default_rng(seed)
        if self.n == 3:
            self.q_nom = np.array(_PAPER_Q0)
        else:
            lower = robot.model.lowerPositionLimit
            upper = robot.model.upperPositionLimit
            q = robot.neutral() + self.rng.uniform(-0.6, 0.6, self.n)
            finite = np.isfinite(lower) & np.isfinite(upper) & (upper > lower)
            self.q_nom = np.where(finite, np.clip(q, lower, upper), q)
        p0 = robot.target_position(self.q_nom)
        self.camera = Camera(
            focal=np.array([581.816, 581.816]),
            principal_point=np.zeros(2),
            rotation=rotation_from_sequence([("x", 180.0)]),
            position=p0 + np.array([0.0, 0.0, 1.0]),
        )
        self.data = robot.new_data()
        self.initial_features = self.features(self.q_nom, np.zeros(self.n))[0]
        self.feature_model = features
        self._scenes: dict[str, PointScene] = {}

    def scene(self, kind: str, name: str) -> PointScene:
        """Four points of a 10 cm square on the target frame, seen by the same camera through
        a feature model of ``kind`` (``ImagePoints`` for ``"points"``)."""
        if kind not in self._scenes:
            model = self._feature_model(kind, name)
            mount = CameraMount(WORLD_FRAME, self.camera.rotation, self.camera.position)
            self._scenes[kind] = PointScene(self.robot, mount, TargetMount(TARGET_FRAME), model)
        return self._scenes[kind]

    def _feature_model(self, kind: str, name: str) -> FeatureModel:
        model = self.feature_model
        if model is None:
            found = [c for c in FEATURE_MODELS.available().values() if kind in (c.kind, "any")]
            if not found:
                raise _fail(
                    "configure",
                    f"{name} consumes {kind!r} features, which no registered feature model "
                    "gives: pass features= (a FeatureModel of that kind, or its class) or "
                    "experiment=",
                )
            model = found[0]
        if inspect.isclass(model):
            model = model(square_corners(0.1), self.camera.focal, self.camera.principal_point)
        if kind not in (model.kind, "any"):  # KinematicController.consumes
            raise _fail(
                "configure", f"{name} consumes {kind!r} features; features= gives {model.kind!r}"
            )
        return model

    def context(self, ctrl: Controller) -> ControllerContext:
        """What ``ctrl`` is configured with (a loop on a point target also gets the scene and
        ``q0``; a discrete-time one its ``period`` [s])."""
        period = DISCRETE_PERIOD if ctrl.time_domain == "discrete" else None
        kind = _kind(ctrl)
        if kind in (None, "sphere"):
            return ControllerContext(
                self.robot, initial_features=self.initial_features.copy(), period=period
            )
        scene = self.scene(kind, type(ctrl).__name__)
        s0 = scene.measure(self.q_nom, np.zeros(self.n), self.data).s
        return ControllerContext(
            self.robot, initial_features=s0, scene=scene, q0=self.q_nom.copy(), period=period
        )

    def measure(self, ctrl: Controller, q: np.ndarray, v: np.ndarray) -> tuple:
        """The true features at ``(q, v)`` in ``ctrl``'s kind: ``(s,)`` for a point target,
        ``(p_xy, a, ȧ)`` for the sphere."""
        kind = _kind(ctrl)
        if kind != "sphere":
            return (self.scene(kind, type(ctrl).__name__).measure(q, v, self.data).s,)
        p_v, a_dot = self.features(q, v)
        return p_v[:2], float(p_v[2]), float(a_dot)

    def features(self, q, v):
        kin = self.robot.target_kinematics(q, v, self.data)
        return self.camera.measure(kin.p, kin.p_dot, _BETA)

    def inputs(self, ctrl: Controller, scale: float) -> tuple[float, Any]:
        """A random valid input of ``ctrl``'s loop; ``scale`` (1, 0.1, 0.01) shrinks the
        joints' offset from the nominal configuration, their rates and the reference's offset
        from the measured features and its rates, so a saturation is inactive at some."""
        rng = self.rng
        t = float(rng.uniform(0.0, 10.0))
        q = self.q_nom + 0.05 * scale * rng.standard_normal(self.n)
        v = 0.3 * scale * rng.standard_normal(self.n)
        if _kind(ctrl) is None:
            u = v + 0.1 * scale * rng.standard_normal(self.n)
            return t, DynamicInput(q, v, u, 0.5 * scale * rng.standard_normal(self.n))
        measured = self.measure(ctrl, q, v)
        if len(measured) == 1:
            s = measured[0]
            m = s.size
            s_d = s + 5.0 * scale * rng.standard_normal(m)
            rates = 10.0 * scale * rng.standard_normal((2, m))
            return t, FeatureInput(q, v, s, s_d, rates[0], rates[1])
        p_xy, a, a_dot = measured
        p_v = np.array([*p_xy, a])
        p_d = p_v + scale * np.array([5.0, 5.0, 1.0]) * rng.standard_normal(3)
        p_d_dot = scale * np.array([10.0, 10.0, 0.5]) * rng.standard_normal(3)
        p_d_ddot = scale * np.array([10.0, 10.0, 0.5]) * rng.standard_normal(3)
        return t, FeatureInput.sphere(q, v, p_xy, a, a_dot, p_d, p_d_dot, p_d_ddot)

    def state(self, ctrl: Controller, scale: float) -> np.ndarray:
        x0 = ctrl.initial_state()
        return x0 + 0.01 * scale * np.maximum(np.abs(x0), 1e-3) * self.rng.standard_normal(x0.size)

    def true_state(self, ctrl: Controller) -> dict[str, np.ndarray]:
        kind = _kind(ctrl)
        if kind not in (None, "sphere"):
            return ctrl.true_state(self.robot, self.scene(kind, type(ctrl).__name__), None)
        return ctrl.true_state(self.robot, self.camera, _BETA)


class _OperatingPoint:
    """Inputs about an experiment's operating point: its initial state and reference, its
    features as its ideal sensor measures them (module docs)."""

    def __init__(self, experiment: Any, seed: int) -> None:
        from vservo.experiments.experiment import Experiment, load_experiment
        from vservo.experiments.spec import ExperimentSpec

        if isinstance(experiment, ExperimentSpec):
            experiment = experiment.build()
        elif not isinstance(experiment, Experiment):
            experiment = load_experiment(experiment)
        self.exp = dataclasses.replace(experiment, sensing=None, actuation=None, clock=None)
        self.runner = self.exp.runner()  # ideal sensing: the features are the true ones
        self.robot = self.exp.nominal
        self.n = self.robot.n
        self.rng = np.random.default_rng(seed)
        self.kind = "sphere" if self.exp.scene is None else self.exp.scene.features.kind

    def context(self, ctrl: Controller) -> ControllerContext:
        kind = _kind(ctrl)
        if kind is not None and kind != self.kind:
            raise _fail(
                "configure",
                f"{type(ctrl).__name__} consumes {kind!r} features; the experiment "
                f"{self.exp.name!r} gives {self.kind!r}",
            )
        ctx = self.runner.sensor.context(self.exp.nominal, self.exp.q0, self.exp.v0)
        if ctrl.time_domain == "discrete":
            ctx = dataclasses.replace(ctx, period=DISCRETE_PERIOD)
        return ctx

    def measure(self, ctrl: Controller, q: np.ndarray, v: np.ndarray) -> tuple:
        s, a_dot, _ = self.runner.sensor.measure(q, v)
        return (s,) if self.kind != "sphere" else (s[:2], float(s[2]), float(a_dot))

    def inputs(self, ctrl: Controller, scale: float) -> tuple[float, Any]:
        """As :meth:`_Harness.inputs`, about the initial state: the joints ``q0 + 0.05 scale
        N(0, 1)``, ``v0 + 0.3 scale N(0, 1)``, the reference at ``t ∈ [0, scale T]``."""
        rng, exp = self.rng, self.exp
        t = float(rng.uniform(0.0, scale * exp.duration))
        q = exp.q0 + 0.05 * scale * rng.standard_normal(self.n)
        v = exp.v0 + 0.3 * scale * rng.standard_normal(self.n)
        s, a_dot, _ = self.runner.sensor.measure(q, v)
        kin_in = self.runner.sensor.kinematic_input(q, v, s, a_dot, exp.reference(t))
        if _kind(ctrl) is not None:
            return t, kin_in
        xk = self.runner.kinematic.initial_state()
        ref = self.runner.kinematic.compute(t, xk, kin_in)[0]
        return t, DynamicInput(q, v, ref.u, ref.u_dot)

    def state(self, ctrl: Controller, scale: float) -> np.ndarray:
        x0 = ctrl.initial_state()
        return x0 + 0.01 * scale * np.maximum(np.abs(x0), 1e-3) * self.rng.standard_normal(x0.size)

    def true_state(self, ctrl: Controller) -> dict[str, np.ndarray]:
        view = self.exp.camera if self.exp.scene is None else self.exp.scene
        return ctrl.true_state(self.exp.plant, view, self.runner.beta)


def _kind(ctrl: Controller) -> str | None:
    """The features a kinematic loop consumes; None for a dynamic loop."""
    return getattr(ctrl, "features", "sphere") if isinstance(ctrl, KinematicController) else None


def _instantiate(controller_or_class, params) -> Controller:
    if inspect.isclass(controller_or_class):
        cls = controller_or_class
        if not issubclass(cls, Controller):
            raise _fail("loop", f"{cls!r} is not a vservo Controller subclass")
        params = dict(params or {})
        missing = [
            name
            for name, p in cls.init_parameters().items()
            if p.default is inspect.Parameter.empty and name not in params
        ]
        if missing:
            raise _fail(
                "init_stores_params",
                f"{cls.__name__} needs parameters {missing}; pass them as params={{...}}",
            )
        ctrl = cls(**params)
        _check_init(ctrl, params)
        return ctrl
    ctrl = controller_or_class
    if not isinstance(ctrl, Controller):
        raise _fail("loop", f"{ctrl!r} is not a vservo Controller")
    if params:
        ctrl = ctrl.clone().set_params(**params)
    return ctrl


def _check_init(ctrl: Controller, params: dict[str, Any]) -> None:
    name = type(ctrl).__name__
    derived = sorted(k for k in vars(ctrl) if k.endswith("_") and not k.startswith("_"))
    if derived:
        raise _fail(
            "init_stores_params",
            f"{name}.__init__ sets derived attributes {derived}; set them in configure()",
        )
    for key, value in params.items():
        if not hasattr(ctrl, key) or getattr(ctrl, key) is not value:
            raise _fail(
                "init_stores_params",
                f"{name}.__init__ must store parameter {key!r} unchanged as self.{key} "
                "(validate and convert in configure())",
            )


def _check_params(ctrl: Controller) -> None:
    name = type(ctrl).__name__
    params = ctrl.get_params()
    expected = ctrl.param_names()
    if list(params) != expected:
        raise _fail(
            "params_roundtrip",
            f"{name}.get_params() keys {list(params)} != constructor parameters {expected}",
        )
    before = {k: v for k, v in params.items()}
    ctrl.set_params(**params)
    after = ctrl.get_params()
    for key in expected:
        if not _equal(before[key], after[key]):
            raise _fail("params_roundtrip", f"{name}.set_params(**get_params()) changed {key!r}")
    twin = ctrl.clone()
    if twin is ctrl or type(twin) is not type(ctrl):
        raise _fail("params_roundtrip", f"{name}.clone() must return a new {name}")
    for key, value in twin.get_params().items():
        if not _equal(value, params[key]):
            raise _fail(
                "params_roundtrip",
                f"{name}.clone() has {key}={value!r}, the original {params[key]!r}",
            )
    derived = sorted(k for k in vars(twin) if k.endswith("_") and not k.startswith("_"))
    if derived:
        raise _fail("params_roundtrip", f"{name}.clone() is configured already: has {derived}")


def _configure(ctrl: Controller, source: _Harness | _OperatingPoint) -> ControllerContext:
    ctx = source.context(ctrl)
    try:
        ctrl.configure(ctx)
    except Exception as exc:
        raise _fail(
            "configure",
            f"{type(ctrl).__name__}.configure() raised {type(exc).__name__}: {exc} "
            f"(robot {source.robot.name!r}, n = {source.n})",
        ) from exc
    return ctx


def _check_state_spec(ctrl: Controller, reference_blocks: list[StateBlock] | None) -> None:
    name = type(ctrl).__name__
    blocks = ctrl.state_blocks()
    if not isinstance(blocks, list) or not all(isinstance(b, StateBlock) for b in blocks):
        raise _fail("state_spec", f"{name}.state_blocks() must return a list of StateBlock")
    names = [b.name for b in blocks]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise _fail("state_spec", f"{name}: duplicate state block names {dup}")
    clash = sorted(set(names) & (set(RESERVED) | set(RESERVED_POINTS)))
    if clash:
        raise _fail("state_spec", f"{name}: state block names {clash} are reserved by the runner")
    x0 = ctrl.initial_state()
    total = sum(b.size for b in blocks)
    if x0.shape != (total,) or ctrl.state_size() != total:
        raise _fail(
            "state_spec",
            f"{name}: initial_state() has shape {x0.shape} and state_size() = "
            f"{ctrl.state_size()}, the blocks sum to {total}",
        )
    if not np.all(np.isfinite(x0)):
        raise _fail("state_spec", f"{name}: initial_state() is not finite: {x0}")
    again = ctrl.state_blocks()
    if [b.name for b in again] != names or not all(
        np.array_equal(a.initial, b.initial) for a, b in zip(again, blocks, strict=True)
    ):
        raise _fail("state_spec", f"{name}.state_blocks() differs between two calls")
    if reference_blocks is not None and (
        [b.name for b in reference_blocks] != names
        or not all(
            np.array_equal(a.initial, b.initial)
            for a, b in zip(reference_blocks, blocks, strict=True)
        )
    ):
        raise _fail("configure", f"configuring {name} a second time changed its state blocks")


def _compute(ctrl: Controller, check: str, t: float, x: np.ndarray, inp):
    try:
        return ctrl.compute(t, x, inp)
    except ValueError as exc:
        if "read-only" in str(exc):
            raise _fail(
                "purity", f"{type(ctrl).__name__}.compute() writes into its inputs: {exc}"
            ) from exc
        raise _fail(
            check, f"{type(ctrl).__name__}.compute() raised {type(exc).__name__}: {exc}"
        ) from exc
    except Exception as exc:
        raise _fail(
            check,
            f"{type(ctrl).__name__}.compute() raised {type(exc).__name__}: {exc} "
            f"at a random valid input (t = {t:.3f})",
        ) from exc


def _check_outputs(ctrl: Controller, out, x: np.ndarray, n: int) -> None:
    name = type(ctrl).__name__
    if not (isinstance(out, tuple) and len(out) == 3):
        raise _fail("dimensions", f"{name}.compute() must return (command, x_dot, diagnostics)")
    cmd, x_dot, diag = out
    if isinstance(ctrl, KinematicController):
        if not (isinstance(cmd, tuple) and len(cmd) == 2):
            raise _fail("dimensions", f"{name}: command must be a VelocityReference(u, u_dot)")
        arrays = {"u": cmd[0], "u_dot": cmd[1]}
    else:
        arrays = {"tau": cmd}
    arrays["x_dot"] = x_dot
    for key, value in arrays.items():
        shape = x.shape if key == "x_dot" else (n,)
        if not isinstance(value, np.ndarray) or value.shape != shape:
            got = value.shape if isinstance(value, np.ndarray) else type(value).__name__
            raise _fail(
                "dimensions", f"{name}: {key} must be an ndarray of shape {shape}, got {got}"
            )
    if not isinstance(diag, dict) or not all(isinstance(k, str) for k in diag):
        raise _fail("dimensions", f"{name}: diagnostics must be a dict with str keys")
    used = set(RESERVED) | set(RESERVED_POINTS) | {b.name for b in ctrl.state_blocks()}
    clash = sorted(set(diag) & used)
    if clash:
        raise _fail("dimensions", f"{name}: diagnostics {clash} clash with recorded signals")
    for key, value in arrays.items():
        if not np.all(np.isfinite(value)):
            raise _fail("finite", f"{name}: {key} is not finite: {value}")
    for key, value in diag.items():
        try:
            arr = np.asarray(value, float)
        except (TypeError, ValueError) as exc:
            raise _fail("dimensions", f"{name}: diagnostic {key!r} is not numeric") from exc
        if not np.all(np.isfinite(arr)):
            raise _fail("finite", f"{name}: diagnostic {key!r} is not finite: {arr}")


U_DOT_RTOL = 1e-5
"""Agreement required between a kinematic loop's ``u̇`` and the directional difference."""

U_DOT_MOVES = 10 * U_DOT_RTOL
"""A component of ``u`` moves at a sample when its rate along the known rates exceeds this
times ``1 + max |rate|``: there a ``u̇`` off by a factor is seen. Every component that is not
identically 0 must move at one sample at least (a saturation active at every sample, holding
``u`` at its bound, would hide any ``u̇``)."""

U_DOT_MODEL_RTOL = 1e-4
"""Agreement required between an approximate ``u̇`` and the rate of ``u`` along the true motion
(the ``u_dot_model`` check)."""

SCALES = (1.0, 0.1, 0.01)
"""The input scales the samples cycle through (:meth:`_Harness.inputs`)."""


def _rate_along_true_motion(
    u_of: Any, t: float, x: np.ndarray, inp: Any, x_dot: np.ndarray, measure: Any, h: float = 1e-6
) -> np.ndarray:
    """``u̇`` by a central difference of ``u`` along the true motion: as
    :func:`~vservo.controllers.base.rate_along_known_rates`, with the measured features moving
    too (``measure(q, v)`` gives them at ``q ± h θ̇``: the image velocity included)."""
    us = []
    for sign in (1.0, -1.0):
        e = sign * h
        q = inp.q + e * inp.v
        measured = measure(q, inp.v)
        if len(measured) == 1:  # image points (no rate measured)
            s, s_rate = measured[0], inp.s_rate
        else:  # the sphere: its area rate moves with the motion too
            p_xy, a, a_dot = measured
            s, s_rate = np.array((*p_xy, a)), np.array((np.nan, np.nan, a_dot))
        shifted = inp._replace(
            q=q,
            s=s,
            s_d=inp.s_d + e * inp.s_d_dot + 0.5 * e * e * inp.s_d_ddot,
            s_d_dot=inp.s_d_dot + e * inp.s_d_ddot,
            s_rate=s_rate,
        )
        us.append(np.asarray(u_of(t + e, x + e * x_dot, shifted), float))
    return (us[0] - us[1]) / (2.0 * h)


def _u_of(ctrl: KinematicController):
    return lambda t, x, inp: ctrl.compute(t, x, inp)[0].u


def _check_u_dot(ctrl: KinematicController, samples, outputs) -> None:
    """``u̇`` returned by ``compute`` equals the rate of ``u`` along the known rates, at samples
    where each component of ``u`` moves (not held by a saturation)."""
    name = type(ctrl).__name__
    moves = np.zeros(len(outputs[0][0].u), bool)
    nonzero = moves.copy()
    for (t, x, inp), (ref, x_dot, _) in zip(samples, outputs, strict=True):
        x_dot = np.asarray(x_dot, float)
        expected = rate_along_known_rates(_u_of(ctrl), t, x, inp, x_dot)
        scale = 1.0 + np.abs(expected).max()
        moves |= np.abs(expected) > U_DOT_MOVES * scale
        nonzero |= np.abs(ref.u) > U_DOT_MOVES * (1.0 + np.abs(ref.u).max())
        if not np.allclose(ref.u_dot, expected, rtol=U_DOT_RTOL, atol=U_DOT_RTOL * scale):
            worst = float(np.abs(np.asarray(ref.u_dot) - expected).max())
            raise _fail(
                "u_dot",
                f"{name}.compute() returns u_dot = {np.round(ref.u_dot, 6)} but u changes at "
                f"{np.round(expected, 6)} along the known rates (max difference {worst:.3g}; "
                "central difference h = 1e-06 s). A hand-derived u_dot is wrong, or u depends "
                "on the measured centroid directly (then set u_dot_exact = False); "
                "vservo.controllers.rate_along_known_rates gives a u_dot by difference",
            )
    held = nonzero & ~moves  # a component identically 0 (a joint the features ignore) is not
    if held.any():
        still = np.flatnonzero(held).tolist()
        raise _fail(
            "u_dot",
            f"{name}: u{still} does not change along the known rates at any of the "
            f"{len(samples)} samples (a saturation active at every sample?), so its u_dot "
            "cannot be checked: pass experiment= (inputs near its operating point), params "
            "where the saturation is inactive, or more n_samples",
        )


def _u_dot_model_error(ctrl: KinematicController, source, samples, outputs) -> float:
    """The largest relative difference between the returned ``u̇`` and the rate of ``u`` along
    the true motion (:func:`_rate_along_true_motion`)."""
    worst = 0.0
    for (t, x, inp), (ref, x_dot, _) in zip(samples, outputs, strict=True):
        expected = _rate_along_true_motion(
            _u_of(ctrl), t, x, inp, np.asarray(x_dot, float),
            lambda q, v: source.measure(ctrl, q, v),
        )  # fmt: skip
        diff = np.abs(np.asarray(ref.u_dot) - expected).max() / (1.0 + np.abs(expected).max())
        worst = max(worst, float(diff))
    return worst


def _check_purity(ctrl: Controller, source, samples, outputs) -> None:
    """Same arguments → same outputs, in reverse order (other calls in between), and from a
    freshly configured clone."""
    name = type(ctrl).__name__
    fresh = ctrl.clone()
    _configure(fresh, source)
    for (t, x, inp), out in reversed(list(zip(samples, outputs, strict=True))):
        again = _compute(ctrl, "purity", t, _read_only(x), _frozen(inp))
        if not _outputs_equal(out, again):
            raise _fail(
                "purity",
                f"{name}.compute() gave different outputs for the same (t, x, inputs) "
                "after other evaluations: it keeps hidden state between calls",
            )
        other = _compute(fresh, "purity", t, _read_only(x), _frozen(inp))
        if not _outputs_equal(out, other):
            raise _fail(
                "purity",
                f"a freshly configured clone of {name} gives different outputs for the "
                "same (t, x, inputs): compute depends on call history",
            )


def _check_yaml(ctrl: Controller, source, samples, outputs) -> None:
    """``yaml.safe_load(yaml.safe_dump(get_params()))`` rebuilds an equal controller."""
    cls = type(ctrl)
    params_now = ctrl.get_params()
    try:
        text = yaml.safe_dump(params_now)
    except yaml.YAMLError as exc:
        raise _fail(
            "yaml_roundtrip",
            f"{cls.__name__}.get_params() is not YAML-serializable ({exc}); store plain "
            "lists/floats/str/dicts and convert in configure()",
        ) from exc
    loaded = yaml.safe_load(text)
    for key, value in params_now.items():
        if not _equal(value, loaded.get(key)):
            raise _fail(
                "yaml_roundtrip",
                f"parameter {key!r} = {value!r} comes back from YAML as {loaded.get(key)!r}",
            )
    try:
        rebuilt = cls(**loaded)
    except Exception as exc:
        raise _fail(
            "yaml_roundtrip",
            f"{cls.__name__}(**yaml.safe_load(yaml.safe_dump(get_params()))) raised "
            f"{type(exc).__name__}: {exc}",
        ) from exc
    _configure(rebuilt, source)
    if not np.array_equal(rebuilt.initial_state(), ctrl.initial_state()):
        raise _fail("yaml_roundtrip", "the rebuilt controller has a different initial state")
    for (t, x, inp), out in zip(samples, outputs, strict=True):
        if not _outputs_equal(out, _compute(rebuilt, "yaml_roundtrip", t, x, inp)):
            raise _fail("yaml_roundtrip", "the rebuilt controller gives different outputs")


def _check_true_state(ctrl: Controller, source) -> None:
    """``true_state`` names only existing blocks, with their sizes (a ValueError means "not
    applicable to this camera/robot")."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. "camera not of the assumed form"
            truth = source.true_state(ctrl)
    except ValueError:
        truth = {}
    sizes = {b.name: b.size for b in ctrl.state_blocks()}
    for key, value in (truth or {}).items():
        if key not in sizes or np.asarray(value).shape != (sizes[key],):
            raise _fail(
                "true_state",
                f"{type(ctrl).__name__}.true_state() returns {key!r} with shape "
                f"{np.asarray(value).shape}; state blocks are {sizes}",
            )


_CHOICES = re.compile(r"^\s*([A-Za-z_]\w*(?:\s*,\s*[A-Za-z_]\w*)*)\s*:\s*\{(.*)\}\s*$")


def documented_options(cls: type[Controller]) -> dict[str, list[Any]]:
    """The option values a controller class documents, numpy style: a docstring line
    ``name : {"a", "b"}`` (of the class or a base class) for a constructor parameter.

    Returns
    -------
    dict
        ``{parameter: [values, in the documented order]}``.
    """
    names = cls.param_names()
    found: dict[str, list[Any]] = {}
    for klass in cls.__mro__:
        for line in (klass.__doc__ or "").splitlines():
            match = _CHOICES.match(line)
            if not match:
                continue
            try:
                values = ast.literal_eval(f"[{match.group(2)}]")
            except (ValueError, SyntaxError):
                continue
            for key in re.split(r"\s*,\s*", match.group(1)):
                if key in names:
                    found.setdefault(key, values)
    return found


def _samples(ctrl: Controller, source, n_samples: int) -> list[tuple[float, np.ndarray, Any]]:
    out = []
    for i in range(max(1, n_samples)):
        scale = SCALES[i % len(SCALES)]
        t, inp = source.inputs(ctrl, scale)
        out.append((t, source.state(ctrl, scale), inp))
    return out


def _check_configured(
    ctrl: Controller, source, n_samples: int, model_u_dot: bool | None
) -> list[str]:
    """The checks of a configured controller (``configure`` … ``true_state``); the names
    passed. ``model_u_dot``: run ``u_dot_model`` (True), skip it (False) or run it where the
    loop meets it (None: the configuration as given)."""
    passed = []
    cls = type(ctrl)
    _configure(ctrl, source)
    _check_state_spec(ctrl, None)
    blocks = ctrl.state_blocks()
    _configure(ctrl, source)  # idempotent
    _check_state_spec(ctrl, blocks)
    passed += ["configure", "state_spec"]

    samples = _samples(ctrl, source, n_samples)
    outputs = []  # dimensions + finite, with read-only inputs (purity: no writes)
    for t, x, inp in samples:
        xr, inpr = _read_only(x), _frozen(inp)
        x_before, inp_before = x.copy(), _snapshot(inp)
        out = _compute(ctrl, "finite", t, xr, inpr)
        _check_outputs(ctrl, out, x, source.n)
        if not np.array_equal(xr, x_before) or not all(
            _same_input(a, b) for a, b in zip(_snapshot(inpr), inp_before, strict=True)
        ):
            raise _fail("purity", f"{cls.__name__}.compute() modified its inputs")
        outputs.append(out)
    passed += ["dimensions", "finite"]

    _check_purity(ctrl, source, samples, outputs)
    passed.append("purity")

    if isinstance(ctrl, KinematicController) and cls.time_domain == "continuous":
        if ctrl.u_dot_exact:  # the instance's: a loop exact for some options only may say so
            _check_u_dot(ctrl, samples, outputs)
            passed.append("u_dot")
        elif model_u_dot is not False:
            worst = _u_dot_model_error(ctrl, source, samples, outputs)
            if worst <= U_DOT_MODEL_RTOL:
                passed.append("u_dot_model")
            elif model_u_dot:
                raise _fail(
                    "u_dot_model",
                    f"{cls.__name__}.compute() returns a u_dot that differs from the rate of u "
                    f"along the true motion by {worst:.3g} (relative), where the loop as given "
                    f"agrees within {U_DOT_MODEL_RTOL:g}: its model of the image velocity is "
                    "wrong for this option value",
                )

    _check_yaml(ctrl, source, samples, outputs)
    passed.append("yaml_roundtrip")
    _check_true_state(ctrl, source)
    passed.append("true_state")
    return passed


def _check_options(
    ctrl: Controller, source, n_samples: int, model_u_dot: bool, options: dict[str, list[Any]]
) -> bool:
    """Every option value other than the one given passes the checks of a configured
    controller (a value ``configure`` refuses with a ``ParameterError`` does not apply to this
    robot or target, and is left out). True when any value was checked."""
    checked = False
    for key, values in options.items():
        for value in values:
            if _equal(value, getattr(ctrl, key)):
                continue
            variant = ctrl.clone().set_params(**{key: value})
            try:
                _configure(variant, source)
            except AssertionError as exc:
                if isinstance(exc.__cause__, ParameterError):
                    continue  # not applicable here
                raise
            try:
                _check_configured(variant, source, n_samples, model_u_dot)
            except AssertionError as exc:
                raise AssertionError(f"{exc} [with {key}={value!r}]") from exc
            checked = True
    return checked


def check_controller(
    controller_or_class,
    robot: Robot | None = None,
    params: dict[str, Any] | None = None,
    *,
    n_samples: int = 6,
    seed: int = 0,
    experiment: Any = None,
    features: Any = None,
    options: dict[str, list[Any]] | None = None,
) -> list[str]:
    """Check that a controller honours the plugin contract (see the module docstring).

    Parameters
    ----------
    controller_or_class : Controller subclass or instance
        A class (built with ``params``) or an unconfigured instance (cloned; ``params``, if
        given, override its parameters). The instance itself is not modified.
    robot : Robot, optional
        The (nominal) robot to configure against; default ``Robot.load("paper_3r")`` (or the
        experiment's nominal robot).
    params : dict, optional
        Constructor parameters — plain YAML types (lists, floats, str, dicts).
    n_samples : int
        Number of inputs per configuration (they cycle through the scales of
        :data:`SCALES`).
    seed : int
        Seed of the inputs.
    experiment : Experiment, ExperimentSpec or str/Path, optional
        Sample near this experiment's operating point instead of at random states (its
        initial state, reference and camera or scene; module docstring).
    features : FeatureModel or FeatureModel subclass, optional
        For a loop of a plugin feature kind: the model whose features it consumes (default: a
        registered model of that kind), imaging the harness's 10 cm square.
    options : dict, optional
        ``{parameter: [values]}`` each checked in turn (default: the values the class
        documents, :func:`documented_options`; ``{}`` checks the parameters as given only).

    Returns
    -------
    list of str
        Names of the checks passed (a failure raises).

    Raises
    ------
    AssertionError
        ``check_controller[<check>]: <what is wrong>`` for the first failed check.
    """
    ctrl = _instantiate(controller_or_class, params)
    if not inspect.isclass(controller_or_class):
        ctrl = ctrl.clone()
    passed = [_check_loop(ctrl), "init_stores_params"]
    _check_params(ctrl)
    passed.append("params_roundtrip")
    if experiment is not None:
        if robot is not None:
            raise TypeError("check_controller: give robot or experiment, not both")
        source: _Harness | _OperatingPoint = _OperatingPoint(experiment, seed)
    else:
        source = _Harness(robot if robot is not None else Robot.load("paper_3r"), seed, features)
    passed += _check_configured(ctrl, source, n_samples, None)
    if options is None:
        options = documented_options(type(ctrl))
    if _check_options(ctrl, source, n_samples, "u_dot_model" in passed, options):
        passed.append("options")
    return passed


def _check_loop(ctrl: Controller) -> str:
    """The class subclasses one loop's base and its ``loop`` says so."""
    cls = type(ctrl)
    if isinstance(ctrl, KinematicController):
        expected = "kinematic"
    elif isinstance(ctrl, DynamicController):
        expected = "dynamic"
    else:
        raise _fail(
            "loop", f"{cls.__name__} must subclass KinematicController or DynamicController"
        )
    if cls.loop != expected:
        raise _fail("loop", f"{cls.__name__}.loop = {cls.loop!r}, expected {expected!r}")
    return "loop"
