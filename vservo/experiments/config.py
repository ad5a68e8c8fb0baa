"""YAML experiment files → validated objects.

An experiment file has these top-level sections (``configs/paper_3r.yaml`` is the annotated
reference; every key is listed in the README):

``name``, ``description``, ``robot``, ``nominal_robot`` (optional), ``camera``, ``target``,
``reference``, ``kinematic_loop``, ``dynamic_loop``, ``simulation``, and the optional realism
sections ``sensing`` and ``actuation`` (:func:`parse_sensing`, :func:`parse_actuation`,
:mod:`vservo.simulation.sensing`; ``simulation.controller_rate`` selects sampled-data control).

Every error is a :class:`ConfigError` whose message names the file, the key path and the valid
choices, e.g. ``paper.yaml: kinematic_loop.params.K_k: must be positive definite``. YAML is
loaded with ``yaml.safe_load`` (no object tags); ``package.module:Class`` in a loop's ``type``
is the only code a config file can name.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vservo.experiments.section import ConfigError, Range, Section, shorten
from vservo.experiments.spec import ActuationSpec, RobotSpec, SensingSpec
from vservo.model.camera import (
    Camera,
    CameraError,
    SphereTarget,
    look_at_rotation,
    rotation_from_sequence,
)
from vservo.model.erd_loaders import loader_problem
from vservo.model.features import FEATURE_MODELS, square_corners
from vservo.model.mounts import WORLD_FRAME, CameraMount, TargetMount
from vservo.model.reference import ConstantFeatures, SumOfSines
from vservo.model.robot import Robot, RobotError
from vservo.model.scene import PointScene
from vservo.plugins import PluginError
from vservo.shipped import shipped_folder
from vservo.simulation.sensing import (
    AREA_RATES,
    ON_TARGET_LOST,
    PROJECTIONS,
    ActuationOptions,
    SensingError,
    SensingOptions,
)

__all__ = [
    "DEFAULT_CONFIG",
    "ConfigError",
    "Section",
    "load_yaml",
    "parse_actuation",
    "parse_camera",
    "parse_reference",
    "parse_robot",
    "parse_sensing",
    "parse_target",
]

DEFAULT_CONFIG = "paper_3r.yaml"


MAX_CONFIG_BYTES = 1 << 20
"""Largest config file read (1 MiB): experiment files are a few KB."""

MAX_EXPANDED_NODES = 100_000
"""Largest config after expanding YAML aliases (nodes): a guard against "billion laughs"."""

MAX_EXPANDED_BYTES = 4 << 20
"""Largest text of a config after expanding YAML aliases (4 MiB: the UTF-8 bytes of every
scalar, keys included, each counted at every use). One long string aliased many times stays
under :data:`MAX_EXPANDED_NODES` but is gigabytes once a message quotes it or a sweep writes
it; a config without aliases holds at most :data:`MAX_CONFIG_BYTES`, and the shipped ones
under 10 kB."""

FOCAL_RANGE = Range(1.0, 1e6, "px")
"""``camera.focal``, each of fα_x, fα_y = focal length × pixel density: 1 px to 10⁶ px (the
paper's 8 mm lens at 72,727 px/m is 582 px; a 1 m lens on 1 µm pixels 10⁶ px). Beyond it the
projection and the sphere's β ↔ radius conversion overflow or divide by zero."""

RADIUS_RANGE = Range(1e-4, 100.0, "m")
"""``target.radius``: a sphere of 0.1 mm to 100 m."""

BETA_RANGE = Range(1e-9, 1e4, "1/(m·px)")
"""``target.beta`` = 1 / (r_s sqrt(π fα_x fα_y)): what :data:`RADIUS_RANGE` and
:data:`FOCAL_RANGE` allow (the paper's 0.1); the area ``(β z_c)⁻²`` stays a float."""

_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


def _loader(base: type) -> type:
    """``yaml.safe_load``'s loader on ``base`` that also reads ``1e9`` / ``1.0e9`` as numbers
    (YAML 1.2 floats: YAML 1.1 wants a dot and a signed exponent) and bounds alias
    expansion."""

    class Loader(base):
        def get_single_node(self):
            node = super().get_single_node()
            if node is not None:
                _check_expansion(node)
            return node

    Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))
    return Loader


_Loader = _loader(yaml.SafeLoader)
# libyaml's parser when PyYAML has it: ≈ 10× faster, a tenth of ``vservo run``'s start-up;
# the same nodes, and a document it refuses is read again by the reference parser above, which
# words the error (so messages do not depend on the install)
_FastLoader = _loader(yaml.CSafeLoader) if getattr(yaml, "__with_libyaml__", False) else _Loader


def _check_expansion(root: yaml.Node) -> None:
    """Refuse a document whose alias-expanded size exceeds MAX_EXPANDED_NODES nodes or
    MAX_EXPANDED_BYTES of scalar text (each alias counted as a copy of its anchor)."""
    sizes: dict[int, tuple[int, int] | None] = {}  # id → (nodes, bytes); None: being counted
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:  # iterative post-order: deep nesting must not overflow the stack here
        node, children_done = stack.pop()
        if isinstance(node, yaml.ScalarNode):
            sizes[id(node)] = (1, len(node.value.encode("utf-8", "surrogatepass")))
            continue
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        else:
            children = [n for pair in node.value for n in pair]
        if not children_done:
            if id(node) not in sizes:
                sizes[id(node)] = None
                stack.append((node, True))
                stack.extend((c, False) for c in children if id(c) not in sizes)
            continue
        size, text = 1, 0
        for child in children:  # each counted in full; one being counted (an alias of an
            nodes, length = sizes[id(child)] or (1, 0)  # enclosing anchor) as one node
            size, text = size + nodes, text + length
        if size > MAX_EXPANDED_NODES:
            raise ConfigError(
                f"the document expands to more than {MAX_EXPANDED_NODES:,} nodes through YAML "
                "aliases (anchors reused inside each other); refused"
            )
        if text > MAX_EXPANDED_BYTES:
            raise ConfigError(
                f"the document's text expands to more than {MAX_EXPANDED_BYTES >> 20} MiB "
                "through YAML aliases (a long value reused many times); refused"
            )
        sizes[id(node)] = (size, text)


def _check_integers(data: Any) -> None:
    """Refuse an integer no float can hold (beyond ±1.8e308: every number of a config is used
    as a float), naming its key; each mapping or list visited once (aliases, recursion)."""
    seen: set[int] = set()
    stack: list[tuple[Any, str]] = [(data, "")]
    while stack:
        value, path = stack.pop()
        if isinstance(value, int) and not isinstance(value, bool):
            try:
                float(value)
            except OverflowError:
                where = f"{path}: " if path else ""
                raise ConfigError(
                    f"{where}an integer of {len(str(abs(value)))} digits is out of range "
                    "(numbers are at most ±1.8e308)"
                ) from None
        elif isinstance(value, dict | list) and id(value) not in seen:
            seen.add(id(value))
            if isinstance(value, dict):
                items = ((v, f"{path}.{k}" if path else str(k)) for k, v in value.items())
            else:
                items = ((v, f"{path}[{i}]") for i, v in enumerate(value))
            stack.extend(items)


def _read_text(p: Path) -> str:
    """A config file's text: at most MAX_CONFIG_BYTES, UTF-8 (ConfigError otherwise)."""
    try:
        with open(p, "rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{p}: larger than {MAX_CONFIG_BYTES >> 20} MiB: not a config file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (byte {exc.start}): not a config file") from None


def load_yaml(path: str | Path | None) -> tuple[dict[str, Any], str]:
    """Read an experiment file (``None``: the shipped default). Returns (data, label)."""
    if path is None:
        entry = shipped_folder("configs") / DEFAULT_CONFIG
        text, label = entry.read_text(), f"<default {DEFAULT_CONFIG}>"
    else:
        p = Path(path)
        if not p.is_file():
            shipped = sorted(
                e.name for e in shipped_folder("configs").iterdir() if e.name.endswith(".yaml")
            )
            candidate = shipped_folder("configs") / p.name
            if p.parent == Path(".") and candidate.is_file():
                text, label = candidate.read_text(), f"<shipped {p.name}>"
                return _parse_text(text, label), label
            if p.is_dir():
                raise ConfigError(f"{path}: is a folder, not a config file")
            close = difflib.get_close_matches(p.name, shipped, n=1)
            hint = f" Did you mean {close[0]!r}?" if close and p.parent == Path(".") else ""
            raise ConfigError(
                f"{path}: no such file.{hint} (shipped configs usable by name: "
                f"{', '.join(shipped)})"
            )
        text, label = _read_text(p), str(p)
    return _parse_text(text, label), label


def _parse_text(text: str, label: str) -> dict[str, Any]:
    data = parse_value(text, label)
    if data is None:
        raise ConfigError(f"{label}: the file is empty")
    if not isinstance(data, dict):
        raise ConfigError(f"{label}: the top level must be a mapping of sections")
    return data


def parse_value(text: str, label: str) -> Any:
    """A YAML value read as config files are (``1e9`` a number, aliases bounded, integers
    within float range; no tags).

    Raises
    ------
    ConfigError
        Invalid YAML (with its line and column) or a value Python cannot hold, after ``label``.
    """
    try:
        try:
            data = yaml.load(text, Loader=_FastLoader)
        except yaml.YAMLError:
            if _FastLoader is _Loader:
                raise
            data = yaml.load(text, Loader=_Loader)
        _check_integers(data)
        return data
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{label}: invalid YAML{where}: {problem}") from None
    except ConfigError as exc:
        raise ConfigError(f"{label}: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{label}: nested too deeply to be a config file") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise ConfigError(f"{label}: invalid value: {shorten(str(exc))}") from None


ROBOT_KEYS = RobotSpec.MODEL_KEYS
"""The optional keys of a robot model (``robot:`` adds ``q0`` and ``v0``; ``nominal_robot:``
takes only these)."""


def parse_robot(sec: Section) -> tuple[Robot, np.ndarray, np.ndarray]:
    """``robot:`` → (Robot, q0, v0)."""
    sec.check_keys(("source",), (*ROBOT_KEYS, "q0", "v0"))
    robot = load_robot(sec)
    q0 = sec.vector("q0", robot.n, default=robot.neutral())
    v0 = sec.vector("v0", robot.n, default=np.zeros(robot.n))
    return robot, q0, v0


def load_robot(sec: Section) -> Robot:
    """Build a Robot from ``source``, ``target_frame``, ``target_offset``, ``locked_joints``."""
    source = sec.get("source")
    if not isinstance(source, str):
        raise sec.error("source", f"expected a robot name or URDF path, got {source!r}")
    if source.endswith(".urdf") and not Path(source).is_absolute():
        source = str(Path(sec.file).parent / source) if Path(sec.file).is_file() else source
    locked = sec.get("locked_joints", []) or []
    if not isinstance(locked, list) or not all(isinstance(j, str) for j in locked):
        raise sec.error("locked_joints", f"expected a list of joint names, got {locked!r}")
    lock_cfg = sec.get("lock_configuration", {}) or {}
    if not isinstance(lock_cfg, dict):
        raise sec.error("lock_configuration", "expected a mapping joint name -> position")
    frame = sec.get("target_frame")
    if frame is not None and not isinstance(frame, str):
        raise sec.error("target_frame", f"expected a frame name, got {frame!r}")
    offset = sec.vector("target_offset", 3, default=np.zeros(3))
    package_dirs = sec.get("package_dirs", []) or []
    if not isinstance(package_dirs, list) or not all(isinstance(d, str) for d in package_dirs):
        raise sec.error("package_dirs", f"expected a list of folders, got {package_dirs!r}")
    here = Path(sec.file).parent if Path(sec.file).is_file() else Path(".")
    package_dirs = [str(here / d) if not Path(d).is_absolute() else d for d in package_dirs]
    problem = loader_problem(source)
    if problem:
        raise sec.error("source", problem)
    try:
        return Robot.load(source, frame, offset, locked, lock_cfg, package_dirs)
    except RobotError as exc:
        raise sec.error(exc.key, str(exc)) from None


def camera_frame(sec: Section, robot: Robot) -> str:
    """The frame ``camera:`` is fixed in: ``mount.frame``, checked on ``robot``, or the world."""
    if "mount" not in sec.data:
        return WORLD_FRAME
    msec = sec.section("mount")
    frame = msec.get("frame")
    if not isinstance(frame, str):
        raise msec.error("frame", f"expected a frame name, got {frame!r}")
    try:
        robot.frame_id(frame)
    except RobotError as exc:
        raise msec.error("frame", str(exc)) from None
    return frame


def parse_camera(sec: Section, target_position: np.ndarray | None = None) -> Camera:
    """``camera:`` → Camera.

    ``rotation`` is ``[[axis, degrees], ...]`` (composed left to right), a 3×3 matrix, or
    ``{look_at: [x, y, z], up: [0, 0, 1]}`` (optical axis toward a point of the base frame;
    ``look_at: target`` aims at ``target_position``, the target at ``q0``). Or, for a camera
    on a robot frame (eye-in-hand), ``mount: {frame, rotation, position}``: the pose in that
    frame (``rotation`` frame → camera, ``position`` the optical centre), and then
    ``target_position`` is the target relative to the frame (:func:`camera_frame`).
    """
    if "mount" in sec.data:
        for key in ("rotation", "position"):
            if key in sec.data:
                raise sec.error(
                    key, "give the camera's pose under mount: (frame, rotation, position)"
                )
        sec.check_keys(("focal", "mount"), ("principal_point", "image_bounds"))
        pose = sec.section("mount")
        pose.check_keys(("frame",), ("rotation", "position"))
        frame = pose.get("frame")
        if not isinstance(frame, str):
            raise pose.error("frame", f"expected a frame name, got {frame!r}")
        position = pose.vector("position", 3, default=[0.0, 0.0, 0.0])
    else:
        for key in ("position", "rotation"):
            if key not in sec.data:
                raise sec.error(
                    key,
                    "missing: give rotation and position (a camera fixed in the world) or "
                    "mount: {frame, rotation, position} (a camera on a robot frame)",
                )
        sec.check_keys(("focal", "position", "rotation"), ("principal_point", "image_bounds"))
        frame, pose = WORLD_FRAME, sec
        position = pose.vector("position", 3)
    focal = sec.vector("focal", 2, within=FOCAL_RANGE)
    principal = sec.vector("principal_point", 2, default=[0.0, 0.0])
    rot = pose.get("rotation", _IDENTITY)
    try:
        if isinstance(rot, dict):
            rsec = Section.of(pose, rot, "rotation", sec.file)
            rsec.check_keys(("look_at",), ("up",))
            up = rsec.vector("up", 3, [0.0, 0.0, 1.0])
            aim = rsec.get("look_at")
            if aim == "target":
                if target_position is None:
                    raise rsec.error("look_at", "'target' needs the robot's initial configuration")
                point = np.asarray(target_position, float)
            elif isinstance(aim, str):
                close = difflib.get_close_matches(aim, ["target"])
                hint = " Did you mean 'target'?" if close else ""
                raise rsec.error("look_at", f"expected [x, y, z] or 'target', got {aim!r}.{hint}")
            else:
                point = rsec.vector("look_at", 3)
            R = look_at_rotation(position, point, up)
        elif (
            isinstance(rot, list)
            and rot
            and all(isinstance(r, list) and len(r) == 2 and isinstance(r[0], str) for r in rot)
        ):
            R = rotation_from_sequence([(str(a), float(d)) for a, d in rot], degrees=True)
        else:
            R = np.asarray(rot, dtype=float)
            if R.shape != (3, 3):
                raise ValueError(
                    "expected [[axis, degrees], ...], a 3x3 matrix or {look_at: [x, y, z]}, "
                    f"got {rot!r}"
                )
    except ConfigError:
        raise  # names its key already
    except (TypeError, ValueError) as exc:
        raise pose.error("rotation", str(exc)) from None
    try:
        return Camera(focal, principal, R, position, sec.get("image_bounds"), frame)
    except CameraError as exc:
        where = pose if exc.key in ("rotation", "position", "frame", None) else sec
        raise where.error(exc.key or "rotation", str(exc)) from None


def _rotation_value(sec: Section, key: str) -> np.ndarray:
    """``sec[key]``: ``[[axis, degrees], ...]`` (composed left to right) or a 3×3 matrix."""
    rot = sec.get(key)
    try:
        if (
            isinstance(rot, list)
            and rot
            and all(isinstance(r, list) and len(r) == 2 and isinstance(r[0], str) for r in rot)
        ):
            return rotation_from_sequence([(str(a), float(d)) for a, d in rot], degrees=True)
        R = np.asarray(rot, dtype=float)
        if R.shape != (3, 3):
            raise ValueError(f"expected [[axis, degrees], ...] or a 3x3 matrix, got {rot!r}")
        return R
    except (TypeError, ValueError) as exc:
        raise sec.error(key, str(exc)) from None


TARGET_TYPES = ("sphere", "points")
_IDENTITY = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def target_type(sec: Section) -> str:
    """``target.type``: ``sphere`` (default) or ``points``."""
    return sec.choice("type", TARGET_TYPES, default="sphere")


def parse_point_scene(camera: Section, target: Section, robot: Robot) -> PointScene:
    """``camera:`` and ``target: {type: points}`` → a :class:`~vservo.model.scene.PointScene` on
    ``robot``.

    ``camera``: ``focal``, ``principal_point``, ``image_bounds`` and either ``rotation`` and
    ``position`` (fixed in the world, as for the sphere) or ``mount: {frame, rotation,
    position}`` (on a robot frame: ``rotation`` frame → camera, ``position`` the optical centre
    in the frame). ``target``: ``square: side`` [m] or ``points: [[x, y, z], ...]`` (≥ 4
    coplanar, target frame) and ``mount: {frame, rotation, offset}`` (``rotation`` target →
    frame; default the world frame), and ``features``: the feature model, a name of
    :data:`~vservo.model.features.FEATURE_MODELS` or ``{type: name, **options}`` (default
    ``image_points``).
    """
    cam = parse_camera(camera)  # the sphere's grammar: fixed in the world, or mount:
    cam_mount = CameraMount.of(cam)
    where = camera.section("mount") if "mount" in camera.data else camera
    focal, principal = cam.focal, cam.principal_point
    target.check_keys(("type",), ("square", "points", "mount", "features"))
    if ("square" in target.data) == ("points" in target.data):
        raise target.error(
            "points", "give exactly one of square: side [m] or points: [[x, y, z], ...]"
        )
    tsec = target.section("mount", default={})
    tsec.check_keys((), ("frame", "rotation", "offset"))
    t_frame = tsec.get("frame", WORLD_FRAME)
    if not isinstance(t_frame, str):
        raise tsec.error("frame", f"expected a frame name, got {t_frame!r}")
    try:
        t_mount = TargetMount(
            t_frame,
            _rotation_value(tsec, "rotation") if "rotation" in tsec.data else _IDENTITY,
            tsec.vector("offset", 3, default=[0.0, 0.0, 0.0]),
        )
    except CameraError as exc:
        raise tsec.error(exc.key or "rotation", str(exc)) from None
    try:
        if "square" in target.data:
            points = square_corners(target.number("square", positive=True))
        else:
            points = target.get("points")
        features = FEATURE_MODELS.build(
            target.get("features", "image_points"),
            points,
            focal,
            principal,
            skip=("points", "focal", "principal_point"),
        )
    except PluginError as exc:
        raise target.error("features", str(exc)) from None
    except CameraError as exc:
        key = (
            exc.key
            if exc.key in ("focal", "principal_point")
            else ("square" if "square" in target.data else "points")
        )
        sec = camera if key in ("focal", "principal_point") else target
        raise sec.error(key, str(exc)) from None
    try:
        return PointScene(robot, cam_mount, t_mount, features, cam.image_bounds)
    except CameraError as exc:
        if exc.key == "frame":
            sec = where if str(exc).startswith("camera") else tsec
            raise sec.error("frame", str(exc)) from None
        raise camera.error(exc.key or "image_bounds", str(exc)) from None


def parse_set_point(sec: Section, scene: PointScene) -> ConstantFeatures:
    """``reference: {type: set_point, configuration: [θ*]}`` (the image the plant's camera sees
    at θ*: "teach by showing") or ``{type: set_point, features: [u_0, v_0, ...]}`` [px]."""
    sec.check_keys(("type",), ("configuration", "features"))
    sec.choice("type", ("set_point",))
    if ("configuration" in sec.data) == ("features" in sec.data):
        raise sec.error(
            "configuration", "give exactly one of configuration: [θ*] or features: [...]"
        )
    if "features" in sec.data:
        return ConstantFeatures(sec.vector("features", scene.size))
    q = sec.vector("configuration", scene.robot.n)
    try:
        scene.check_visible(q, "the set-point configuration")
        return ConstantFeatures(scene.features_at(q))
    except CameraError as exc:
        raise sec.error("configuration", str(exc)) from None


def parse_target(sec: Section) -> SphereTarget:
    """``target:`` → SphereTarget (exactly one of ``beta`` [1/(m·px)] in :data:`BETA_RANGE` or
    ``radius`` [m] in :data:`RADIUS_RANGE`)."""
    sec.check_keys((), ("type", "beta", "radius"))
    if ("beta" in sec.data) == ("radius" in sec.data):
        raise ConfigError(f"{sec.file}: {sec.path}: give exactly one of beta or radius")
    if "beta" in sec.data:
        return SphereTarget(beta=sec.number("beta", positive=True, within=BETA_RANGE))
    return SphereTarget(radius=sec.number("radius", positive=True, within=RADIUS_RANGE))


def parse_reference(sec: Section, initial_features: np.ndarray | None = None) -> SumOfSines:
    """``reference:`` → SumOfSines (``offset`` and a list of ``terms``).

    ``offset: initial`` starts the reference at ``initial_features`` (the features measured at
    t = 0): ``offset = s(0) − Σ_k amplitude_k sin(phase_k)``, so ``p_d(0) = s(0)``.
    """
    sec.check_keys(("offset",), ("type", "terms"))
    sec.choice("type", ("sum_of_sines",), default="sum_of_sines")
    at_start = sec.get("offset") == "initial"
    if at_start and initial_features is None:
        raise sec.error("offset", "'initial' needs the initial features of the experiment")
    offset = np.zeros(3) if at_start else sec.vector("offset", 3)
    terms = sec.get("terms", []) or []
    if not isinstance(terms, list):
        raise sec.error("terms", "expected a list of {amplitude, omega, phase}")
    rows = {"amplitude": [], "omega": [], "phase": []}
    for i, term in enumerate(terms):
        tsec = Section.of(sec, term, f"terms[{i}]", sec.file)
        tsec.check_keys(("amplitude", "omega"), ("phase",))
        rows["amplitude"].append(tsec.vector("amplitude", 3))
        rows["omega"].append(tsec.vector("omega", 3))
        rows["phase"].append(tsec.vector("phase", 3, default=np.zeros(3)))
    arrays = [np.reshape(rows[k], (-1, 3)) for k in rows]
    if at_start:
        amplitude, _, phase = arrays
        offset = np.asarray(initial_features, float) - (amplitude * np.sin(phase)).sum(axis=0)
    try:
        return SumOfSines(offset, *arrays)
    except ValueError as exc:
        raise ConfigError(f"{sec.file}: {sec.path}: {exc}") from None


SENSING_KEYS = SensingSpec.keys()
ACTUATION_KEYS = ActuationSpec.keys()


def _integer(sec: Section, key: str, default: int) -> int:
    value = sec.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise sec.error(key, f"expected a whole number, got {value!r}")
    if value < 0:
        raise sec.error(key, f"must be >= 0, got {value}")
    return value


def parse_sensing(sec: Section) -> SensingOptions:
    """``sensing:`` → SensingOptions (see :mod:`vservo.simulation.sensing`); every key optional.

    ``quantize``: true (1 px), false or a grid [px]; ``outliers``: ``{probability, scale}``;
    ``image_pipeline``: true/false or ``{supersample: k}``.
    """
    sec.check_keys((), SENSING_KEYS)
    kw: dict[str, Any] = {}
    if sec.get("frame_rate") is not None:
        kw["frame_rate"] = sec.number("frame_rate", positive=True)
    if "latency_frames" in sec.data:
        kw["latency_frames"] = _integer(sec, "latency_frames", 0)
    for key in ("latency", "pixel_noise", "area_noise"):
        if key in sec.data:
            value = sec.number(key)
            if value < 0:
                raise sec.error(key, f"must be >= 0, got {value}")
            kw[key] = value
    if "area_rate_filter" in sec.data:
        kw["area_rate_filter"] = sec.number("area_rate_filter", positive=True)
    quantize = sec.get("quantize", False)
    if isinstance(quantize, bool):
        kw["quantize"] = 1.0 if quantize else 0.0
    else:
        kw["quantize"] = sec.number("quantize", positive=True)
    if sec.get("outliers") is not None:
        osec = sec.section("outliers")
        osec.check_keys(("probability", "scale"))
        prob = osec.number("probability")
        if not 0.0 <= prob <= 1.0:
            raise osec.error("probability", f"must be in [0, 1], got {prob}")
        kw["outlier_probability"] = prob
        kw["outlier_scale"] = osec.number("scale", positive=True)
    if sec.get("area_rate") == "model":
        raise sec.error(
            "area_rate",
            "'model' is a controller option, not a sensor: set "
            "kinematic_loop.params.area_rate: model (valid here: measured, filtered)",
        )
    kw["area_rate"] = sec.choice("area_rate", AREA_RATES, default="measured")
    kw["projection"] = sec.choice("projection", PROJECTIONS, default="law7")
    kw["on_target_lost"] = sec.choice("on_target_lost", ON_TARGET_LOST, default="stop")
    pipeline = sec.get("image_pipeline", False)
    if isinstance(pipeline, dict):
        psec = sec.section("image_pipeline")
        psec.check_keys((), ("supersample",))
        kw["image_pipeline"] = True
        kw["supersample"] = _integer(psec, "supersample", 1)
        if not 1 <= kw["supersample"] <= 16:
            raise psec.error("supersample", f"must be in 1..16, got {kw['supersample']}")
    elif isinstance(pipeline, bool):
        kw["image_pipeline"] = pipeline
    else:
        raise sec.error(
            "image_pipeline", f"expected true, false or {{supersample: k}}, got {pipeline!r}"
        )
    kw["seed"] = _integer(sec, "seed", 0)
    try:
        return SensingOptions(**kw)
    except SensingError as exc:
        raise sec.error(exc.key, str(exc)) from None


def _limit(sec: Section, key: str) -> Any:
    value = sec.get(key)
    if value is None or value == "urdf":
        return value
    if isinstance(value, bool) or isinstance(value, str):
        raise sec.error(key, f"expected 'urdf', a number or one number per joint, got {value!r}")
    if isinstance(value, int | float):
        return sec.number(key, positive=True)
    return sec.vector(key)


def parse_actuation(sec: Section, robot: Robot) -> ActuationOptions:
    """``actuation:`` → ActuationOptions, resolved once against the plant ``robot``.

    ``torque_limit`` / ``velocity_limit``: ``urdf`` (the URDF ``effort`` / ``velocity``), a
    number or one per joint; ``position_limit``: ``urdf`` or ``[[lower, upper], ...]``;
    ``friction: {viscous, coulomb, coulomb_smoothing}`` (numbers or one per joint, ≥ 0).
    """
    sec.check_keys((), ACTUATION_KEYS)
    kw: dict[str, Any] = {k: _limit(sec, k) for k in ("torque_limit", "velocity_limit")}
    pos = sec.get("position_limit")
    if pos is not None and pos != "urdf":
        try:
            arr = np.asarray(pos, dtype=float)
        except (TypeError, ValueError):
            raise sec.error(
                "position_limit", f"expected 'urdf' or [[lower, upper], ...], got {pos!r}"
            ) from None
        if not np.all(np.isfinite(arr)):
            raise sec.error("position_limit", f"must be finite, got {pos!r}")
        pos = arr
    kw["position_limit"] = pos
    fsec = None
    if sec.get("friction") is not None:
        fsec = sec.section("friction")
        fsec.check_keys((), ("viscous", "coulomb", "coulomb_smoothing"))
        for key in ("viscous", "coulomb"):
            value = fsec.get(key, 0.0)
            if isinstance(value, bool) or isinstance(value, str):
                raise fsec.error(key, f"expected a number or one number per joint, got {value!r}")
            kw[key] = fsec.number(key, 0.0) if isinstance(value, int | float) else fsec.vector(key)
        kw["coulomb_smoothing"] = fsec.number("coulomb_smoothing", default=0.01, positive=True)
    options = ActuationOptions(**kw)
    try:
        options.resolve(robot.model)
    except SensingError as exc:
        friction_keys = ("viscous", "coulomb", "coulomb_smoothing")
        where = fsec if fsec is not None and exc.key in friction_keys else sec
        raise where.error(exc.key, str(exc)) from None
    return options
