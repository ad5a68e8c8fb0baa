"""The typed experiment spec: the one path from a config mapping to an :class:`Experiment`.

::

    YAML / dict ──ExperimentSpec.from_dict──▶ ExperimentSpec ──build()──▶ Experiment
                                               │  ▲
                        set / scale / add / merge / apply(effect)  (each returns a new spec)

An :class:`ExperimentSpec` holds one typed section per top-level key of an experiment file
(:class:`RobotSpec`, :class:`CameraSpec`, …, :class:`LoopSpec`, :class:`SimulationSpec`,
:class:`SensingSpec`, :class:`ActuationSpec`); each section's fields are exactly the keys its
YAML mapping accepts, ``None`` meaning "not given" (the builder's default applies). Making a
spec checks the structure — every key known (with a did-you-mean listing the valid ones),
required keys present, mappings where mappings belong — without loading a robot (an edit of
the paper scenario's spec costs ≈ 0.2 ms). :meth:`ExperimentSpec.build` checks the meaning
(values, frames, visibility, controller parameters) and builds the objects.

Every change of a config goes through the spec, so the CLI's ``--set``, ``vservo compare``
variants, ``vservo sweep`` parameters and the replay of a saved result share one path and one
set of error messages::

    >>> from vservo import ExperimentSpec
    >>> spec = ExperimentSpec.load()                      # the shipped paper scenario
    >>> short = spec.set({"simulation.duration": 2.0, "kinematic_loop.params.K_k": 2.0})
    >>> short.simulation.duration, spec.simulation.duration is None
    (2.0, False)

A path is dotted with ``[i]`` list indices (``robot.q0[0]``). Specs are immutable: edits
return new ones; a section's mapping-valued fields (``params``, ``prior``, …) are copies that
belong to the spec and must not be mutated.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

import numpy as np

from vservo.experiments.section import ConfigError, Section

if TYPE_CHECKING:
    from vservo.experiments.experiment import Experiment

__all__ = [
    "ActuationSpec",
    "CameraSpec",
    "ExperimentSpec",
    "LoopSpec",
    "RobotSpec",
    "SensingSpec",
    "SimulationSpec",
    "deep_merge",
    "set_path",
]

S = TypeVar("S", bound="SectionSpec")


@dataclass(frozen=True)
class SectionSpec:
    """One mapping of an experiment file: its fields are the keys it accepts.

    Subclasses declare ``REQUIRED`` (keys that must be given) and ``NESTED`` (key → the
    section class of a mapping-valued key; ``STRICT`` lists those that must be mappings, the
    others may also be scalars, e.g. ``image_pipeline: true``).
    """

    REQUIRED: ClassVar[tuple[str, ...]] = ()
    NESTED: ClassVar[dict[str, type[SectionSpec]]] = {}
    STRICT: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """Every key this section accepts, in the order error messages list them."""
        return tuple(f.name for f in fields(cls) if not f.metadata.get("internal"))

    @classmethod
    def parse(cls: type[S], sec: Section) -> S:
        """The section of the mapping ``sec``, its structure checked (module docstring)."""
        keys = cls.keys()
        sec.check_keys(cls.REQUIRED, tuple(k for k in keys if k not in cls.REQUIRED))
        kw: dict[str, Any] = {}
        for key, value in sec.data.items():
            if value is None:
                continue  # null = not given
            nested = cls.NESTED.get(key)
            if nested is not None and (isinstance(value, dict) or key in cls.STRICT):
                kw[key] = nested.parse(Section.of(sec, value, key, sec.file))
            else:
                kw[key] = copy.deepcopy(value)
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        """The mapping this section was made from (without the keys not given)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None or f.metadata.get("internal"):
                continue
            out[f.name] = (
                value.to_dict() if isinstance(value, SectionSpec) else copy.deepcopy(value)
            )
        return out


@dataclass(frozen=True)
class RobotSpec(SectionSpec):
    """``robot:`` (and ``nominal_robot:``, which takes no ``q0``/``v0``).

    ``source``: an example-robot-data name, a shipped robot or a URDF path (relative to the
    config file); ``q0``, ``v0`` [rad, rad/s] the initial state (default the neutral
    configuration at rest); ``target_frame``/``target_offset`` [m] where the target rides;
    ``locked_joints`` with ``lock_configuration`` [rad] reduce the model; ``package_dirs``
    resolve ``package://`` meshes.
    """

    REQUIRED: ClassVar[tuple[str, ...]] = ("source",)
    MODEL_KEYS: ClassVar[tuple[str, ...]] = (
        "target_frame",
        "target_offset",
        "locked_joints",
        "lock_configuration",
        "package_dirs",
    )
    source: str | None = None
    target_frame: str | None = None
    target_offset: list[float] | None = None
    locked_joints: list[str] | None = None
    lock_configuration: dict[str, float] | None = None
    package_dirs: list[str] | None = None
    q0: list[float] | None = None
    v0: list[float] | None = None


@dataclass(frozen=True)
class PoseSpec(SectionSpec):
    """``camera.mount`` (``frame``, ``rotation`` frame → camera, ``position`` [m] the optical
    centre in the frame) or a point target's ``target.mount`` (``frame``, ``rotation`` target →
    frame, ``offset`` [m])."""

    frame: str | None = None
    rotation: Any = None
    position: list[float] | None = None
    offset: list[float] | None = None


@dataclass(frozen=True)
class CameraSpec(SectionSpec):
    """``camera:`` — ``focal`` [px] (fα_u, fα_v), ``principal_point`` [px], ``image_bounds``, and
    the pose: ``rotation`` and ``position`` [m] (fixed in the world) or ``mount`` (on a robot
    frame)."""

    NESTED: ClassVar[dict[str, type[SectionSpec]]] = {"mount": PoseSpec}
    STRICT: ClassVar[tuple[str, ...]] = ("mount",)
    focal: list[float] | None = None
    position: list[float] | None = None
    rotation: Any = None
    mount: PoseSpec | None = None
    principal_point: list[float] | None = None
    image_bounds: Any = None


@dataclass(frozen=True)
class TargetSpec(SectionSpec):
    """``target:`` — a sphere (``beta`` or ``radius`` [m]) or ``type: points`` (``square`` [m]
    or ``points`` [m], ``mount``, and the ``features`` model: a name or ``{type, **options}``,
    default ``image_points``)."""

    NESTED: ClassVar[dict[str, type[SectionSpec]]] = {"mount": PoseSpec}
    STRICT: ClassVar[tuple[str, ...]] = ("mount",)
    type: str | None = None
    beta: float | None = None
    radius: float | None = None
    square: float | None = None
    points: list[list[float]] | None = None
    mount: PoseSpec | None = None
    features: Any = None


@dataclass(frozen=True)
class ReferenceSpec(SectionSpec):
    """``reference:`` — a sum of sines (``offset`` [px, px, px²] or ``initial``, ``terms``) or
    ``type: set_point`` (``configuration`` [rad] or ``features`` [px])."""

    offset: Any = None
    type: str | None = None
    terms: list[dict[str, Any]] | None = None
    configuration: list[float] | None = None
    features: list[float] | None = None


@dataclass(frozen=True)
class LoopSpec(SectionSpec):
    """``kinematic_loop:`` / ``dynamic_loop:`` — the controller's registered ``type`` (or
    ``package.module:Class``), its ``params``, and the priors stated by meaning (``prior``,
    ``basis``)."""

    REQUIRED: ClassVar[tuple[str, ...]] = ("type",)
    type: str | None = None
    params: dict[str, Any] | None = None
    prior: dict[str, Any] | None = None
    basis: Any = None


@dataclass(frozen=True)
class SimulationSpec(SectionSpec):
    """``simulation:`` — ``duration`` [s] (30), ``integrator`` (``rk4`` with ``dt`` [s], 1 ms;
    ``adaptive`` with ``method``, ``rtol``, ``atol``, ``min_step``; or a plugin, ``{type:
    name, **options}``), ``record_dt`` [s]
    (0.01), ``metrics_window`` [s], and sampled-data control: ``controller_rate`` [Hz],
    ``controller_integration``, ``frame_prediction``, ``kinematic_lag`` [s or ``latency``]."""

    duration: float | None = None
    integrator: str | dict[str, Any] | None = None
    dt: float | None = None
    method: str | None = None
    rtol: float | None = None
    atol: float | None = None
    min_step: float | None = None
    record_dt: float | None = None
    metrics_window: float | None = None
    controller_rate: float | None = None
    controller_integration: str | None = None
    frame_prediction: str | None = None
    kinematic_lag: Any = None


@dataclass(frozen=True)
class OutliersSpec(SectionSpec):
    """``sensing.outliers`` — ``probability`` per frame and ``scale`` [px]."""

    REQUIRED: ClassVar[tuple[str, ...]] = ("probability", "scale")
    probability: float | None = None
    scale: float | None = None


@dataclass(frozen=True)
class PipelineSpec(SectionSpec):
    """``sensing.image_pipeline`` as a mapping — ``supersample`` (1-16)."""

    supersample: int | None = None


@dataclass(frozen=True)
class SensingSpec(SectionSpec):
    """``sensing:`` — the camera as a sensor (:mod:`vservo.simulation.sensing`): frame rate
    [Hz], latency [frames or s], noise [px, px²], quantization, outliers, the area rate, the
    projection model, the image pipeline, the noise seed, and what a lost target does."""

    NESTED: ClassVar[dict[str, type[SectionSpec]]] = {
        "outliers": OutliersSpec,
        "image_pipeline": PipelineSpec,
    }
    STRICT: ClassVar[tuple[str, ...]] = ("outliers",)
    frame_rate: float | None = None
    latency_frames: int | None = None
    latency: float | None = None
    pixel_noise: float | None = None
    area_noise: float | None = None
    quantize: Any = None
    outliers: OutliersSpec | None = None
    area_rate: str | None = None
    area_rate_filter: float | None = None
    projection: str | None = None
    image_pipeline: Any = None
    seed: int | None = None
    on_target_lost: str | None = None


@dataclass(frozen=True)
class FrictionSpec(SectionSpec):
    """``actuation.friction`` — ``viscous`` [N·m·s/rad], ``coulomb`` [N·m] (numbers or one per
    joint) and ``coulomb_smoothing`` [rad/s]."""

    viscous: Any = None
    coulomb: Any = None
    coulomb_smoothing: float | None = None


@dataclass(frozen=True)
class ActuationSpec(SectionSpec):
    """``actuation:`` — ``torque_limit`` [N·m], ``velocity_limit`` [rad/s], ``position_limit``
    [rad] (each ``urdf``, a number or one per joint) and ``friction``."""

    NESTED: ClassVar[dict[str, type[SectionSpec]]] = {"friction": FrictionSpec}
    STRICT: ClassVar[tuple[str, ...]] = ("friction",)
    torque_limit: Any = None
    velocity_limit: Any = None
    position_limit: Any = None
    friction: FrictionSpec | None = None


LOOPS = ("kinematic_loop", "dynamic_loop")
REPLACE = "__replace__"
_MISSING = object()


@dataclass(frozen=True)
class ExperimentSpec(SectionSpec):
    """A whole experiment file, typed (module docstring); ``source`` names where it came from
    (a file path — relative robot paths resolve against it — or ``<dict>``)."""

    REQUIRED: ClassVar[tuple[str, ...]] = (
        "robot",
        "camera",
        "target",
        "reference",
        "kinematic_loop",
        "dynamic_loop",
    )
    NESTED: ClassVar[dict[str, type[SectionSpec]]] = {
        "robot": RobotSpec,
        "nominal_robot": RobotSpec,
        "camera": CameraSpec,
        "target": TargetSpec,
        "reference": ReferenceSpec,
        "kinematic_loop": LoopSpec,
        "dynamic_loop": LoopSpec,
        "simulation": SimulationSpec,
        "sensing": SensingSpec,
        "actuation": ActuationSpec,
    }
    STRICT: ClassVar[tuple[str, ...]] = tuple(NESTED)
    robot: RobotSpec = field(default_factory=RobotSpec)
    camera: CameraSpec = field(default_factory=CameraSpec)
    target: TargetSpec = field(default_factory=TargetSpec)
    reference: ReferenceSpec = field(default_factory=ReferenceSpec)
    kinematic_loop: LoopSpec = field(default_factory=LoopSpec)
    dynamic_loop: LoopSpec = field(default_factory=LoopSpec)
    name: str | None = None
    description: str | None = None
    nominal_robot: RobotSpec | None = None
    simulation: SimulationSpec = field(default_factory=SimulationSpec)
    sensing: SensingSpec | None = None
    actuation: ActuationSpec | None = None
    source: str = field(default="<dict>", compare=False, metadata={"internal": True})

    def to_dict(self) -> dict[str, Any]:
        out = super().to_dict()
        if not out.get("simulation"):
            out.pop("simulation", None)  # an empty section is the same as none
        return out

    # ------------------------------------------------------------------ making a spec
    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> ExperimentSpec:
        """The spec of an experiment mapping (its structure checked; ``ConfigError`` names the
        key and the valid ones). The mapping is copied, never kept or modified."""
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: the top level must be a mapping")
        if "base" in data and "variants" in data:
            kind, command = (
                ("a sweep", "sweep") if "parameters" in data else ("a comparison", "compare")
            )
            raise ConfigError(
                f"{source}: this is {kind} file (base + variants), not an experiment: use "
                f"`vservo {command} {Path(source.strip('<>').split()[-1]).name}`"
            )
        spec = cls.parse(Section(data, "", source))
        return dataclasses.replace(spec, source=source)

    @classmethod
    def load(cls, path: str | Path | None = None) -> ExperimentSpec:
        """The spec of an experiment file; ``None`` is the shipped paper scenario."""
        from vservo.experiments.config import load_yaml

        data, label = load_yaml(path)
        return cls.from_dict(data, label)

    # ------------------------------------------------------------------ changing it
    def set(self, path: str | dict[str, Any], value: Any = _MISSING) -> ExperimentSpec:
        """A copy with ``value`` at ``path`` (or every ``{path: value}`` of a mapping); a
        missing mapping on the way is created, ``None`` as the value removes the key."""
        changes = path if isinstance(path, dict) else {path: value}
        if value is _MISSING and not isinstance(path, dict):
            raise TypeError("set(path, value) or set({path: value, ...})")
        data = self.to_dict()
        for p, v in changes.items():
            set_path(data, p, v, "set")
        return ExperimentSpec.from_dict(data, self.source)

    def scale(self, path: str, factor: Any) -> ExperimentSpec:
        """A copy with the number or list at ``path`` multiplied by ``factor``."""
        data = self.to_dict()
        set_path(data, path, factor, "scale")
        return ExperimentSpec.from_dict(data, self.source)

    def add(self, path: str, delta: Any) -> ExperimentSpec:
        """A copy with ``delta`` added to the number or list at ``path``."""
        data = self.to_dict()
        set_path(data, path, delta, "add")
        return ExperimentSpec.from_dict(data, self.source)

    def merge(self, overrides: Any, where: str = "") -> ExperimentSpec:
        """A copy with ``overrides`` deep-merged in (:func:`deep_merge`), plus the loop rule: an
        override changing a loop's ``type`` drops that loop's ``params``, ``prior`` and
        ``basis`` (they belong to the other controller). ``where`` prefixes error paths."""
        if not isinstance(overrides, dict):
            raise ConfigError(
                f"{where or '<top>'}: expected a mapping of overrides, got {overrides!r}"
            )
        base = self.to_dict()
        for loop in LOOPS:
            new, old = overrides.get(loop), base.get(loop)
            changed = isinstance(new, dict) and "type" in new and new["type"] != old.get("type")
            if changed and isinstance(old, dict):
                for key in ("params", "prior", "basis"):
                    old.pop(key, None)
        return ExperimentSpec.from_dict(deep_merge(base, overrides, where), self.source)

    def apply(self, effect: str, value: Any, **options: Any) -> ExperimentSpec:
        """A copy changed by the sweep effect ``effect`` (a name of
        :data:`vservo.experiments.sweep.effects.EFFECTS`, or ``module:Class``) at ``value``."""
        from vservo.experiments.sweep.effects import EFFECTS

        return EFFECTS.resolve(effect)().apply(self, value, options)

    # ------------------------------------------------------------------ building it
    def build(self) -> Experiment:
        """Check every value and build the :class:`~vservo.experiments.experiment.Experiment`
        (``ConfigError`` names the key, the value and what is valid)."""
        from vservo.experiments.experiment import build_experiment

        return build_experiment(self)


def _split_path(path: str, where: str) -> list[str | int]:
    parts: list[str | int] = []
    for piece in str(path).split("."):
        name, *idx = piece.split("[")
        if name:
            parts.append(name)
        for i in idx:
            if not i.endswith("]") or not i[:-1].lstrip("-").isdigit():
                raise ConfigError(f"{where}: bad path {path!r} (use a.b[0].c)")
            parts.append(int(i[:-1]))
        if not name and not idx:
            raise ConfigError(f"{where}: bad path {path!r} (use a.b[0].c)")
    return parts


def check_path(path: str, where: str) -> None:
    """Raise ``ConfigError`` (prefixed ``where``) unless ``path`` is a dotted path."""
    _split_path(path, where)


def _get_parent(cfg: dict, path: str) -> tuple[Any, str | int]:
    parts = _split_path(path, "path")
    node: Any = cfg
    for i, key in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            if isinstance(key, str) and isinstance(node, dict):
                node[key] = [] if isinstance(nxt, int) else {}
                node = node[key]
            else:
                raise ConfigError(f"{path}: no entry {key!r} in the config") from None
    return node, parts[-1]


def set_path(cfg: dict, path: str, value: Any, how: str = "set") -> None:
    """Set, scale or add ``value`` at a dotted ``path`` (``a.b[0]``) of a config mapping, in
    place (:meth:`ExperimentSpec.set` and friends are the checked way)."""
    node, key = _get_parent(cfg, path)
    if how == "set":
        try:
            node[key] = value
        except (IndexError, TypeError):
            raise ConfigError(f"{path}: cannot set this entry") from None
        return
    try:
        old = node[key]
    except (KeyError, IndexError, TypeError):
        raise ConfigError(f"{path}: no value to {how} in the config") from None
    try:
        arr = np.asarray(old, float)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: cannot {how} {old!r} (not a number or list)") from None
    new = arr * value if how == "scale" else arr + value
    node[key] = new.tolist() if arr.ndim else float(new)


def deep_merge(base: Any, override: Any, where: str = "") -> Any:
    """``override`` merged into a deep copy of ``base`` (neither is modified).

    Mappings merge key by key; any other override value (lists included) replaces the base's;
    ``None`` as a value deletes that key (an error when the base has no such key, which
    catches typos); a mapping containing ``__replace__: true`` replaces the base value whole.

    Raises
    ------
    ConfigError
        Deleting a key the base does not have, or a non-boolean ``__replace__``; the message
        names the key path (``where`` is the path prefix used in messages).
    """
    if not isinstance(override, dict):
        return copy.deepcopy(override)
    override = dict(override)
    replace = override.pop(REPLACE, False)
    if not isinstance(replace, bool):
        raise ConfigError(f"{where or '<top>'}: {REPLACE} must be true or false, got {replace!r}")
    if replace or not isinstance(base, dict):
        return {k: deep_merge(None, v, _join(where, k)) for k, v in override.items()}
    out = copy.deepcopy(base)
    for key, value in override.items():
        path = _join(where, key)
        if value is None:
            if key not in out:
                have = ", ".join(map(str, out)) or "none"
                raise ConfigError(
                    f"{path}: null deletes a key, but the base has no {key!r} here (keys: {have})"
                )
            del out[key]
        else:
            out[key] = deep_merge(out.get(key), value, path)
    return out


def _join(where: str, key: Any) -> str:
    return f"{where}.{key}" if where else str(key)
