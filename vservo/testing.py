"""Conformance checker for controllers (scikit-learn ``check_estimator`` style).

Run it on your own :class:`~vservo.controllers.base.KinematicController` or
:class:`~vservo.controllers.base.DynamicController` subclass before plugging it into a cascade::

    from vservo.testing import check_controller
    check_controller(MyController, params={"gain": 2.0})      # a class and its parameters
    check_controller(MyController(gain=2.0))                  # or an instance

Every built-in controller passes it. Checks, in order (each failure raises ``AssertionError``
whose message starts with ``check_controller[<check>]``):

``loop``
    The class subclasses ``KinematicController`` or ``DynamicController`` and ``loop`` agrees.
``init_stores_params``
    ``__init__`` stores each parameter unchanged and sets no derived (trailing ``_``) attribute.
``params_roundtrip``
    ``get_params`` has exactly the constructor's parameters; ``set_params(**get_params())``
    changes nothing; ``clone()`` is a new, unconfigured object with equal parameters.
``yaml_roundtrip``
    ``yaml.safe_load(yaml.safe_dump(get_params()))`` builds a controller that, once configured,
    has the same state and gives the same outputs (so a sweep or a config file can rebuild it).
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
``u_dot`` (continuous-time kinematic loops with ``u_dot_exact``)
    The returned ``u̇`` equals the rate of ``u`` along the rates known without image velocity
    (:func:`~vservo.controllers.base.rate_along_known_rates`: t, θ̇, the controller's ẋ, ȧ_c,
    the reference derivatives) to a relative 1e-5 — a hand-derived ``u̇`` is the likeliest
    plugin bug.
``purity``
    ``compute`` does not modify its inputs (they are passed read-only), gives bit-identical
    outputs for the same arguments, whatever was evaluated in between, and the same outputs as a
    freshly configured clone (no hidden state carried between calls).
``true_state``
    ``true_state`` names only existing blocks, with their sizes.

A discrete-time controller (``time_domain = "discrete"``) is configured with a 1 ms period
(``ControllerContext.period``), and its state output (``x⁺``, not ``ẋ``) is checked for shape,
finiteness and purity like a derivative; its ``u̇`` is its own claim about the held command,
not checked.

Random valid inputs: joint positions near a nominal configuration (the paper's
``[0, −π/4, π/2]`` for a 3-joint arm, else a seeded random one), random joint velocities,
features measured by a camera 1 m above the target looking down (``R = R_x(π)``, the paper's
placement) and a reference a few pixels away with random derivatives. An image-point loop
(``features = "points"``) sees the four corners of a 10 cm square on the target frame through
the same camera, and is configured with that scene.
"""

from __future__ import annotations

import inspect
import math
import warnings
from typing import Any

import numpy as np
import yaml

from vservo.controllers.base import (
    Controller,
    ControllerContext,
    DynamicController,
    DynamicInput,
    KinematicController,
    KinematicInput,
    PointInput,
    StateBlock,
    rate_along_known_rates,
)
from vservo.model.camera import Camera, rotation_from_sequence
from vservo.model.features import ImagePoints
from vservo.model.mounts import WORLD_FRAME, CameraMount, TargetMount
from vservo.model.robot import TARGET_FRAME, Robot
from vservo.model.scene import PointScene
from vservo.simulation.runner import RESERVED, RESERVED_POINTS

__all__ = ["check_controller"]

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
    return [np.array(v, copy=True) for v in inp]


class _Harness:
    """Random valid inputs for one robot (see the module docstring)."""

    def __init__(self, robot: Robot, seed: int) -> None:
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
        # image points: a 10 cm square on the target frame, seen by the same camera
        self.scene = PointScene(
            robot,
            CameraMount(WORLD_FRAME, self.camera.rotation, self.camera.position),
            TargetMount(TARGET_FRAME),
            ImagePoints.square(0.1, self.camera.focal, self.camera.principal_point),
        )
        self.initial_points = self.scene.measure(self.q_nom, np.zeros(self.n), self.data).s

    def context(self, points: bool, period: float | None = None) -> ControllerContext:
        """What a controller is configured with (a points loop also gets the scene; a
        discrete-time one its ``period`` [s])."""
        if points:
            return ControllerContext(
                self.robot,
                initial_features=self.initial_points.copy(),
                scene=self.scene,
                q0=self.q_nom.copy(),
                period=period,
            )
        return ControllerContext(
            self.robot, initial_features=self.initial_features.copy(), period=period
        )

    def point_input(self) -> tuple[float, PointInput]:
        rng = self.rng
        q = self.q_nom + 0.05 * rng.standard_normal(self.n)
        v = 0.3 * rng.standard_normal(self.n)
        s = self.scene.measure(q, v, self.data).s
        m = s.size
        s_d = s + 5.0 * rng.standard_normal(m)
        s_d_dot, s_d_ddot = 10.0 * rng.standard_normal(m), 10.0 * rng.standard_normal(m)
        return float(rng.uniform(0.0, 10.0)), PointInput(q, v, s, s_d, s_d_dot, s_d_ddot)

    def features(self, q, v):
        kin = self.robot.target_kinematics(q, v, self.data)
        return self.camera.measure(kin.p, kin.p_dot, _BETA)

    def kinematic_input(self) -> tuple[float, KinematicInput]:
        rng = self.rng
        q = self.q_nom + 0.05 * rng.standard_normal(self.n)
        v = 0.3 * rng.standard_normal(self.n)
        p_v, a_dot = self.features(q, v)
        p_d = p_v + np.array([5.0, 5.0, 1.0]) * rng.standard_normal(3)
        p_d_dot = np.array([10.0, 10.0, 0.5]) * rng.standard_normal(3)
        p_d_ddot = np.array([10.0, 10.0, 0.5]) * rng.standard_normal(3)
        t = float(rng.uniform(0.0, 10.0))
        return t, KinematicInput(q, v, p_v[:2], float(p_v[2]), float(a_dot), p_d, p_d_dot, p_d_ddot)

    def dynamic_input(self) -> tuple[float, DynamicInput]:
        rng = self.rng
        q = self.q_nom + 0.05 * rng.standard_normal(self.n)
        v = 0.3 * rng.standard_normal(self.n)
        u = v + 0.1 * rng.standard_normal(self.n)
        u_dot = 0.5 * rng.standard_normal(self.n)
        return float(rng.uniform(0.0, 10.0)), DynamicInput(q, v, u, u_dot)

    def state(self, ctrl: Controller) -> np.ndarray:
        x0 = ctrl.initial_state()
        scale = 0.01 * np.maximum(np.abs(x0), 1e-3)
        return x0 + scale * self.rng.standard_normal(x0.size)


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


def _configure(ctrl: Controller, harness: _Harness) -> ControllerContext:
    period = DISCRETE_PERIOD if ctrl.time_domain == "discrete" else None
    ctx = harness.context(getattr(ctrl, "features", "sphere") == "points", period)
    try:
        ctrl.configure(ctx)
    except Exception as exc:
        raise _fail(
            "configure",
            f"{type(ctrl).__name__}.configure() raised {type(exc).__name__}: {exc} "
            f"(robot {harness.robot.name!r}, n = {harness.n})",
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


def _check_u_dot(ctrl: KinematicController, samples, outputs) -> None:
    """``u̇`` returned by ``compute`` equals the rate of ``u`` along the known rates."""

    def u_of(t, x, inp):
        return ctrl.compute(t, x, inp)[0].u

    for (t, x, inp), (ref, x_dot, _) in zip(samples, outputs, strict=True):
        x_dot = np.asarray(x_dot, float)
        expected = rate_along_known_rates(u_of, t, x, inp, x_dot)
        h = 1e-6
        if not np.allclose(ref.u_dot, expected, rtol=U_DOT_RTOL, atol=U_DOT_RTOL * (
            1.0 + np.abs(expected).max())):  # fmt: skip
            worst = float(np.abs(np.asarray(ref.u_dot) - expected).max())
            raise _fail(
                "u_dot",
                f"{type(ctrl).__name__}.compute() returns u_dot = {np.round(ref.u_dot, 6)} "
                f"but u changes at {np.round(expected, 6)} along the known rates (max "
                f"difference {worst:.3g}; central difference h = {h:g} s). A hand-derived "
                "u_dot is wrong, or u depends on the measured centroid directly (then set "
                "u_dot_exact = False); vservo.controllers.rate_along_known_rates gives a "
                "u_dot by difference",
            )


def check_controller(
    controller_or_class,
    robot: Robot | None = None,
    params: dict[str, Any] | None = None,
    *,
    n_samples: int = 5,
    seed: int = 0,
) -> list[str]:
    """Check that a controller honours the plugin contract (see the module docstring).

    Parameters
    ----------
    controller_or_class : Controller subclass or instance
        A class (built with ``params``) or an unconfigured instance (cloned; ``params``, if
        given, override its parameters). The instance itself is not modified.
    robot : Robot, optional
        The (nominal) robot to configure against; default ``Robot.load("paper_3r")``.
    params : dict, optional
        Constructor parameters — plain YAML types (lists, floats, str, dicts).
    n_samples : int
        Number of random valid inputs.
    seed : int
        Seed of the random inputs.

    Returns
    -------
    list of str
        Names of the checks passed (all of them; a failure raises).

    Raises
    ------
    AssertionError
        ``check_controller[<check>]: <what is wrong>`` for the first failed check.
    """
    passed = []
    ctrl = _instantiate(controller_or_class, params)
    if not inspect.isclass(controller_or_class):
        ctrl = ctrl.clone()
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
    passed += ["loop", "init_stores_params"]

    _check_params(ctrl)
    passed.append("params_roundtrip")

    if robot is None:
        robot = Robot.load("paper_3r")
    harness = _Harness(robot, seed)
    n = robot.n
    _configure(ctrl, harness)
    _check_state_spec(ctrl, None)
    blocks = ctrl.state_blocks()
    _configure(ctrl, harness)  # idempotent
    _check_state_spec(ctrl, blocks)
    passed += ["configure", "state_spec"]

    kinematic = expected == "kinematic"
    samples = []
    points = kinematic and cls.features == "points"
    for _ in range(max(1, n_samples)):
        if kinematic:
            t, inp = harness.point_input() if points else harness.kinematic_input()
        else:
            t, inp = harness.dynamic_input()
        samples.append((t, harness.state(ctrl), inp))

    # dimensions + finite, with read-only inputs (purity: no writes)
    first_outputs = []
    for t, x, inp in samples:
        xr, inpr = _read_only(x), _frozen(inp)
        x_before, inp_before = x.copy(), _snapshot(inp)
        out = _compute(ctrl, "finite", t, xr, inpr)
        _check_outputs(ctrl, out, x, n)
        if not np.array_equal(xr, x_before) or not all(
            np.array_equal(a, b) for a, b in zip(_snapshot(inpr), inp_before, strict=True)
        ):
            raise _fail("purity", f"{cls.__name__}.compute() modified its inputs")
        first_outputs.append(out)
    passed += ["dimensions", "finite"]

    # purity: same arguments → same outputs, in reverse order (other calls in between), and
    # from a fresh clone.
    fresh = ctrl.clone()
    _configure(fresh, harness)
    for (t, x, inp), out in reversed(list(zip(samples, first_outputs, strict=True))):
        again = _compute(ctrl, "purity", t, _read_only(x), _frozen(inp))
        if not _outputs_equal(out, again):
            raise _fail(
                "purity",
                f"{cls.__name__}.compute() gave different outputs for the same (t, x, inputs) "
                "after other evaluations: it keeps hidden state between calls",
            )
        other = _compute(fresh, "purity", t, _read_only(x), _frozen(inp))
        if not _outputs_equal(out, other):
            raise _fail(
                "purity",
                f"a freshly configured clone of {cls.__name__} gives different outputs for the "
                "same (t, x, inputs): compute depends on call history",
            )
    passed.append("purity")

    if kinematic and cls.u_dot_exact and cls.time_domain == "continuous":
        _check_u_dot(ctrl, samples, first_outputs)
        passed.append("u_dot")

    # YAML round trip of the parameters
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
    _configure(rebuilt, harness)
    if not np.array_equal(rebuilt.initial_state(), ctrl.initial_state()):
        raise _fail("yaml_roundtrip", "the rebuilt controller has a different initial state")
    for (t, x, inp), out in zip(samples, first_outputs, strict=True):
        if not _outputs_equal(out, _compute(rebuilt, "yaml_roundtrip", t, x, inp)):
            raise _fail("yaml_roundtrip", "the rebuilt controller gives different outputs")
    passed.append("yaml_roundtrip")

    # true_state: optional; a ValueError means "not applicable to this camera/robot".
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. "camera not of the assumed form"
            if getattr(ctrl, "features", "sphere") == "points":
                truth = ctrl.true_state(robot, harness.scene, None)
            else:
                truth = ctrl.true_state(robot, harness.camera, _BETA)
    except ValueError:
        truth = {}
    sizes = {b.name: b.size for b in ctrl.state_blocks()}
    for key, value in (truth or {}).items():
        if key not in sizes or np.asarray(value).shape != (sizes[key],):
            raise _fail(
                "true_state",
                f"{cls.__name__}.true_state() returns {key!r} with shape "
                f"{np.asarray(value).shape}; state blocks are {sizes}",
            )
    passed.append("true_state")
    return passed
