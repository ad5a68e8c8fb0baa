"""An experiment: everything a run needs, built and validated from a YAML file or dict.

>>> from vservo import load_experiment
>>> exp = load_experiment()            # the shipped paper scenario
>>> result = exp.run()                 # doctest: +SKIP
>>> result.summary["rms_exy_window"]   # doctest: +SKIP
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vservo.controllers.base import Controller, ParameterError, StopSimulation
from vservo.controllers.registry import RegistryError, make_controller, resolve
from vservo.experiments.config import (
    ROBOT_KEYS,
    ConfigError,
    Section,
    camera_frame,
    load_robot,
    parse_actuation,
    parse_camera,
    parse_point_scene,
    parse_reference,
    parse_robot,
    parse_sensing,
    parse_set_point,
    parse_target,
    target_type,
)
from vservo.experiments.priors import LOOP_VECTORS, resolve_loop_vectors
from vservo.experiments.section import Range
from vservo.experiments.spec import ExperimentSpec, SimulationSpec
from vservo.model.camera import WORLD_FRAME, Camera, CameraError, SphereTarget
from vservo.model.reference import ConstantFeatures, SumOfSines
from vservo.model.robot import Robot
from vservo.model.scene import PointScene
from vservo.simulation.integrators import INTEGRATORS as INTEGRATOR_FAMILY
from vservo.simulation.integrators import Integrator, make_integrator
from vservo.simulation.metrics import DEFAULT_WINDOW
from vservo.simulation.results import Result
from vservo.simulation.runner import CascadeRunner
from vservo.simulation.sampled import CONTROLLER_INTEGRATIONS, FRAME_PREDICTIONS, ControllerClock
from vservo.simulation.sensing import ActuationOptions, SensingError, SensingOptions

__all__ = ["Experiment", "build_experiment", "experiment_from_dict", "load_experiment"]

INTEGRATORS = ("rk4", "adaptive")


@dataclass
class Experiment:
    """A validated experiment: plant, nominal model, camera, reference, loops, solver."""

    name: str
    description: str
    plant: Robot
    nominal: Robot
    camera: Camera | None
    target: SphereTarget | None
    reference: SumOfSines | ConstantFeatures
    kinematic: Controller
    dynamic: Controller
    q0: np.ndarray
    v0: np.ndarray
    duration: float
    integrator: Integrator
    record_dt: float
    window: float
    spec: ExperimentSpec
    """The typed config this experiment was built from (edit it and :meth:`~ExperimentSpec.build`
    again to change the experiment)."""
    sensing: SensingOptions | None = None
    actuation: ActuationOptions | None = None
    clock: ControllerClock | None = None
    """The controller rate and digital-controller options (None: continuous control)."""
    scene: PointScene | None = None
    """The image-point scene (then ``camera`` and ``target`` are None), or None: the sphere."""
    _ready: list[tuple[tuple, CascadeRunner]] = field(
        default_factory=list, init=False, repr=False, compare=False
    )
    """The runner :meth:`prepare` configured, with the inputs it was built from, at most one
    (:meth:`configured_runner` pops it: a shallow copy of the experiment shares the list, so
    the runner still serves one run). Not pickled."""

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_ready"] = []
        return state

    @property
    def source(self) -> str:
        """Where the config came from: a file path, or ``<dict>``."""
        return self.spec.source

    @property
    def config(self) -> dict[str, Any]:
        """The config as a plain mapping (what results save as ``config``)."""
        return self.spec.to_dict()

    def target_position(self, q: np.ndarray) -> np.ndarray:
        """The sphere's centre at ``q`` in the camera's frame [m]: the base frame, or the
        robot frame the camera rides (relative to it, in its coordinates)."""
        return _target_in(self.plant, np.asarray(q, float), self.camera.frame)

    def runner(self) -> CascadeRunner:
        """A runner with freshly cloned (unconfigured) controllers and this experiment's
        sensing, actuation and controller clock (all off: the ideal cascade, bit-identical)."""
        return CascadeRunner(
            self.plant,
            self.camera,
            self.target,
            self.reference,
            self.kinematic.clone(),
            self.dynamic.clone(),
            self.q0,
            self.v0,
            self.nominal,
            self.scene,
            sensing=self.sensing,
            actuation=self.actuation,
            clock=self.clock,
        )

    def _inputs(self) -> tuple:
        """What :meth:`runner` builds from: the objects themselves (compared by identity),
        the initial state's values and both loops' parameters (a gain edited in place)."""
        objects = (
            self.plant, self.camera, self.target, self.reference, self.kinematic, self.dynamic,
            self.q0, self.v0, self.nominal, self.scene, self.sensing, self.actuation, self.clock,
        )  # fmt: skip
        values = (
            np.asarray(self.q0).tobytes(),
            np.asarray(self.v0).tobytes(),
            _params_key(self.kinematic.get_params()),
            _params_key(self.dynamic.get_params()),
        )
        return objects, values

    def prepare(self) -> CascadeRunner:
        """Configure a runner now (parameter errors surface here, before any run) and keep
        it for the next :meth:`configured_runner`."""
        runner = self.runner()
        self._ready[:] = [(self._inputs(), runner)]
        return runner

    def configured_runner(self) -> CascadeRunner:
        """The runner :meth:`prepare` configured, if nothing it was built from changed since
        (then the loops are configured once per run), else a fresh :meth:`runner`. A runner
        serves one run, so it is handed out once."""
        if self._ready:
            (objects, values), runner = self._ready.pop()
            now_objects, now_values = self._inputs()
            same = all(a is b for a, b in zip(objects, now_objects, strict=True))
            if same and values == now_values:
                return runner
        return self.runner()

    def run(self, progress: Callable[[float, float], None] | None = None) -> Result:
        """Run the experiment; the result's summary records the name and the config."""
        result = self.configured_runner().run(
            self.duration, self.integrator, self.record_dt, progress, self.window
        )
        result.summary.update(name=self.name, config_source=self.source, config=self.config)
        return result


def _params_key(value: Any) -> Any:
    """A comparable snapshot of controller parameters: arrays by dtype, shape and bytes."""
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, dict):
        return tuple((k, _params_key(v)) for k, v in sorted(value.items(), key=lambda kv: kv[0]))
    if isinstance(value, (list, tuple)):
        return (type(value).__name__, *(_params_key(v) for v in value))
    return repr(value)


def _controller(
    top: Section,
    key: str,
    loop: str,
    nominal: Robot,
    camera: Camera | None,
    target: SphereTarget | None,
    kind: str,
) -> tuple[Controller, Section]:
    sec = top.section(key)
    sec.check_keys(("type",), ("params", "prior", "basis"))
    name = sec.get("type")
    if not isinstance(name, str):
        raise sec.error("type", f"expected a controller name, got {name!r}")
    params = sec.get("params", {}) or {}
    if not isinstance(params, dict):
        raise sec.error("params", "expected a mapping of parameter names to values")
    try:
        cls = resolve(loop, name)
        if loop == "kinematic":
            _check_features(sec, cls, kind)
        param_key, vectors = LOOP_VECTORS[loop]
        if "basis" in sec.data and not {param_key, *vectors} <= set(cls.param_names()):
            raise sec.error(
                "basis",
                f"{cls.__name__} has no {param_key} with {', '.join(vectors)}, so this basis "
                f"(left over from another controller?) does not apply: delete {key}.basis",
            )
        params = resolve_loop_vectors(sec, loop, cls, params, nominal, camera, target)
        return make_controller(loop, name, params), sec
    except ParameterError as exc:
        raise ConfigError(f"{sec.where('params.' + exc.param)}: {exc.detail}") from None
    except RegistryError as exc:
        raise sec.error("type", str(exc)) from None


def _initial_features(
    top: Section, plant: Robot, q0: np.ndarray, camera: Camera, target: SphereTarget
) -> np.ndarray | None:
    """Features ``[x, y, a]`` at ``q0`` under the ideal law (7), or None if not in front."""
    try:
        return camera.features(_target_in(plant, q0, camera.frame), target.beta_for(camera))
    except CameraError:
        return None


def _target_in(plant: Robot, q0: np.ndarray, frame: str) -> np.ndarray:
    """The target at ``q0`` in the camera's frame (the world, or the frame it rides) [m]."""
    if frame == WORLD_FRAME:
        return plant.target_position(q0)
    zero = np.zeros(plant.n)
    return plant.target_kinematics(q0, zero, plant.new_data(), frame_id=plant.frame_id(frame)).p


DT_RANGE = Range(1e-6, 0.1, "s")
"""``simulation.dt``, the RK4 step: 1 µs (30 s are then 3·10⁷ steps) to 0.1 s."""

MIN_STEP_RANGE = Range(1e-10, 1e-2, "s")
"""``simulation.min_step`` of the adaptive integrator: below 0.1 ns a diverging run grinds on
instead of stopping (the default is 0.1 µs; at 1e-15 s a step no longer moves t = 30 s)."""

CONTROLLER_RATE_RANGE = Range(1.0, 1e5, "Hz")
"""``simulation.controller_rate``: 1 Hz to 100 kHz (a tick costs tens of µs of wall time)."""


def _simulation(top: Section) -> tuple[float, Integrator, float, float]:
    sec = top.section("simulation", default={})
    sec.check_keys((), SimulationSpec.keys())
    duration = sec.number("duration", default=30.0, positive=True)
    chosen = sec.get("integrator", "rk4")
    if isinstance(chosen, dict) or (isinstance(chosen, str) and chosen not in INTEGRATORS):
        integrator = _plugin_integrator(sec, chosen)
    elif sec.choice("integrator", INTEGRATORS, default="rk4") == "rk4":
        for key in ("method", "rtol", "atol", "min_step"):
            if key in sec.data:
                raise sec.error(key, "only used with integrator: adaptive")
        integrator = make_integrator(
            "rk4", dt=sec.number("dt", default=1e-3, positive=True, within=DT_RANGE)
        )
    else:
        if "dt" in sec.data:
            raise sec.error("dt", "only used with integrator: rk4 (adaptive chooses its steps)")
        integrator = make_integrator(
            "adaptive",
            method=sec.choice("method", ("dopri5", "bs23"), default="dopri5"),
            rtol=sec.number("rtol", default=1e-5, positive=True),
            atol=sec.number("atol", default=1e-8, positive=True),
            h_min=sec.number("min_step", default=1e-7, positive=True, within=MIN_STEP_RANGE),
        )
    record_dt = sec.number("record_dt", default=0.01, positive=True)
    if record_dt > duration:
        raise sec.error(
            "record_dt",
            f"{record_dt:g} s is longer than the duration {duration:g} s: nothing "
            "would be recorded after t = 0",
        )
    window = sec.number("metrics_window", default=DEFAULT_WINDOW, positive=True)
    return duration, integrator, record_dt, window


def _plugin_integrator(sec: Section, chosen: str | dict) -> Integrator:
    """``integrator: name`` or ``{type: name, **options}``: a plugin of the integrator family
    (an entry point of ``vservo.integrators`` or ``package.module:Class``) with its options."""
    spec = {"type": chosen} if isinstance(chosen, str) else chosen
    try:
        integrator = INTEGRATOR_FAMILY.build(spec)
    except (TypeError, ValueError) as exc:  # PluginError is a ValueError
        raise sec.error("integrator", str(exc)) from None
    for key in ("dt", "method", "rtol", "atol", "min_step"):
        if key in sec.data:
            raise sec.error(
                key,
                "only used with integrator: rk4 or adaptive (give a plugin's options under "
                "integrator: {type: ..., option: value})",
            )
    return integrator


def _realism(
    top: Section, plant: Robot
) -> tuple[SensingOptions | None, ActuationOptions | None, ControllerClock | None]:
    """``sensing:``, ``actuation:``, and the clock: ``simulation.controller_rate`` /
    ``controller_integration`` / ``frame_prediction`` / ``kinematic_lag``."""
    sensing = parse_sensing(top.section("sensing")) if "sensing" in top.data else None
    actuation = None
    if "actuation" in top.data:
        actuation = parse_actuation(top.section("actuation"), plant)
    sim = top.section("simulation", default={})
    rate = None
    if sim.get("controller_rate") is not None:
        rate = sim.number("controller_rate", positive=True, within=CONTROLLER_RATE_RANGE)
    for key in ("controller_integration", "frame_prediction", "kinematic_lag"):
        if key in sim.data and rate is None and not (sensing and sensing.sampled):
            raise sim.error(key, "only used with sampled-data control (controller_rate)")
    integration = sim.choice("controller_integration", CONTROLLER_INTEGRATIONS, default="euler")
    prediction = sim.choice("frame_prediction", FRAME_PREDICTIONS, default="none")
    lag: float = 0.0
    if isinstance(sim.get("kinematic_lag"), str) and sim.get("kinematic_lag") != "latency":
        raise sim.error(
            "kinematic_lag", f"expected seconds or 'latency', got {sim.get('kinematic_lag')!r}"
        )
    if sim.get("kinematic_lag") == "latency":
        lag = sensing.delay if sensing is not None else 0.0
    elif "kinematic_lag" in sim.data:
        lag = sim.number("kinematic_lag", default=0.0)
        if lag < 0:
            raise sim.error("kinematic_lag", f"must be >= 0 s or 'latency', got {lag:g}")
    keys = ("controller_rate", "controller_integration", "frame_prediction", "kinematic_lag")
    if not any(sim.get(key) is not None for key in keys):
        return sensing, actuation, None
    return sensing, actuation, ControllerClock(rate, integration, prediction, lag)


def _check_features(sec: Section, cls: type, kind: str) -> None:
    """The kinematic loop consumes the kind of features the target gives (the sphere's,
    image points, or a plugin feature model's)."""
    if cls.consumes(kind):
        return
    if kind == "points":
        need = "an image-point target needs a point loop, e.g. point_ibvs"
    elif kind == "sphere":
        need = "a sphere target needs a sphere loop, e.g. indirect_adaptive_ibvs"
    else:
        need = f"this target's feature model gives {kind!r} features, which it does not consume"
    raise sec.error("type", f"{cls.__name__} servoes on {cls.features} features; {need}")


def experiment_from_dict(data: dict[str, Any], source: str = "<dict>") -> Experiment:
    """Validate a config mapping and build the experiment (see :mod:`vservo.experiments.config`):
    ``ExperimentSpec.from_dict(data, source).build()``."""
    return ExperimentSpec.from_dict(data, source).build()


def build_experiment(spec: ExperimentSpec) -> Experiment:
    """Check every value of ``spec`` and build its experiment (:meth:`ExperimentSpec.build`)."""
    data, source = spec.to_dict(), spec.source
    top = Section(data, "", source)
    plant, q0, v0 = parse_robot(top.section("robot"))
    if "nominal_robot" in data:
        nsec = top.section("nominal_robot")
        nsec.check_keys(("source",), ROBOT_KEYS)
        nominal = load_robot(nsec)
    else:
        nominal = plant
    scene = None
    if target_type(top.section("target")) == "points":
        scene = parse_point_scene(top.section("camera"), top.section("target"), plant)
        camera = target = None
        reference = parse_set_point(top.section("reference"), scene)
    else:
        frame = camera_frame(top.section("camera"), plant)
        camera = parse_camera(top.section("camera"), _target_in(plant, q0, frame))
        reason = camera.visibility(_target_in(plant, q0, frame))
        if reason is not None:  # before the reference, which may start at the first image
            where = "camera.mount" if frame != WORLD_FRAME else "camera.position, camera.rotation"
            raise ConfigError(
                f"{source}: camera: initial configuration: {reason} (check {where}, robot.q0)"
            )
        target = parse_target(top.section("target"))
        reference = parse_reference(
            top.section("reference"), _initial_features(top, plant, q0, camera, target)
        )
    kind = "sphere" if scene is None else scene.features.kind
    loops = (nominal, camera, target, kind)
    kinematic, ksec = _controller(top, "kinematic_loop", "kinematic", *loops)
    dynamic, dsec = _controller(top, "dynamic_loop", "dynamic", *loops)
    duration, integrator, record_dt, window = _simulation(top)
    realism = _realism(top, plant)
    sensing, actuation, clock = realism
    name = data.get("name") or Path(source).stem.strip("<>")
    exp = Experiment(
        name=str(name),
        description=str(data.get("description", "")),
        plant=plant,
        nominal=nominal,
        camera=camera,
        target=target,
        reference=reference,
        kinematic=kinematic,
        dynamic=dynamic,
        q0=q0,
        v0=v0,
        duration=duration,
        integrator=integrator,
        record_dt=record_dt,
        window=window,
        spec=spec,
        sensing=sensing,
        actuation=actuation,
        clock=clock,
        scene=scene,
    )
    try:  # configure once now, so parameter errors surface before any run (which reuses it)
        runner = exp.prepare()
    except ParameterError as exc:
        loop_sec = ksec if exc.loop == "kinematic" else dsec
        raise ConfigError(f"{loop_sec.where('params.' + exc.param)}: {exc.detail}") from None
    except SensingError as exc:
        raise ConfigError(f"{source}: sensing.{exc.key}: {exc}") from None
    except ValueError as exc:
        if str(exc).startswith("initial configuration: target"):
            raise ConfigError(
                f"{source}: camera: {exc} (check camera.position, camera.rotation, robot.q0)"
            ) from None
        raise ConfigError(f"{source}: {exc}") from None
    _check_recording_size(exp, runner, top)
    return exp


MAX_RECORD_BYTES = 2 << 30
"""Largest recording a run may allocate (2 GiB): ``duration / record_dt`` samples of every
signal, 8 bytes per number."""


def _check_recording_size(exp: Experiment, runner: CascadeRunner, top: Section) -> None:
    """Refuse, before anything runs, a recording larger than :data:`MAX_RECORD_BYTES`."""
    try:
        signals = runner.signals(0.0, runner.initial_state())
    except StopSimulation:
        return  # the run stops at t = 0 and records one sample
    per_sample = 8 * sum(np.size(v) for v in signals.values())
    samples = math.floor(exp.duration / exp.record_dt + 1e-9) + 1
    need = samples * per_sample
    if need > MAX_RECORD_BYTES:
        raise top.section("simulation", default={}).error(
            "record_dt",
            f"recording {samples:,} samples × {per_sample} B = {need / 2**30:,.1f} GiB exceeds "
            f"the {MAX_RECORD_BYTES >> 30} GiB bound: raise record_dt or shorten the duration",
        )


def load_experiment(path: str | Path | None = None) -> Experiment:
    """Load and validate an experiment file; ``None`` loads the shipped paper scenario."""
    return ExperimentSpec.load(path).build()
