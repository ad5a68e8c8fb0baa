"""The replay scene: what a saved :class:`~vservo.simulation.results.Result` looks like in Meshcat.

A :class:`Scene` is built from a result (its ``config`` rebuilds robot, camera and target, or
they are given) and writes into any meshcat ``Visualizer``-like node: a live server
(:mod:`vservo.viz.live`), an offline recorder (:mod:`vservo.viz.html`) or one frame of a
``meshcat.animation.Animation``. It never touches the simulation loop.

Contents (Meshcat paths under ``/meshcat``):

* ``robot/visuals/*`` — the robot: its own meshes (example-robot-data), sent as Pinocchio's
  mesh copy (``meshPath`` cleared: complete UR5 visuals, 3× smaller files), or, for a robot
  without visuals (the paper 3R), cylinders between joint origins, joint spheres and a post;
* ``vservo/target`` — the sphere at its true radius (``SphereTarget.radius_for(camera)``);
* ``vservo/camera/*`` — the camera frustum (edges to the image border at a display depth),
  its optical axis and the image plane with the image border; a camera on a robot frame
  (eye-in-hand) is drawn at its first pose and the node moves with it frame by frame
  (:meth:`Scene.camera_motion`);
* ``vservo/image/{centroid,reference,estimate}`` — the measured centroid ``p_v[:2]``, the
  reference ``p_d[:2]`` and the observer estimate ``p_xyo`` drawn on that image plane;
* ``vservo/paths/{travelled,desired}`` — the target's path and the desired path: ``p_d``
  back-projected through the camera at the target's current depth ``z_c``, with a marker
  ``vservo/desired`` at the current desired point;
* the view camera (``/Cameras/default``) framing robot, paths and camera.

Colours: centroid / travelled path red, reference / desired path green, estimate blue.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from vservo.model.camera import WORLD_FRAME, Camera, SphereTarget
from vservo.model.robot import Robot
from vservo.simulation.results import Result

__all__ = [
    "DEFAULT_FPS",
    "Frames",
    "Scene",
    "VizError",
    "back_project",
    "image_border",
    "import_meshcat",
    "link_geometry",
    "load_robot",
    "replay_animation",
    "sample_frames",
    "set_view_camera",
]

DEFAULT_FPS = 30.0

RED, GREEN, BLUE = 0xD62728, 0x2CA02C, 0x1F77B4
CAMERA_COLOR, AXIS_COLOR = 0x333333, 0xFF7F0E
LINK_RGBA = (0.93, 0.55, 0.18, 1.0)
JOINT_RGBA = (0.25, 0.25, 0.28, 1.0)
POST_RGBA = (0.6, 0.6, 0.62, 1.0)
ROBOT_ROOT = "robot"
IMAGE_MARKERS = {"centroid": RED, "reference": GREEN, "estimate": BLUE}
DEFAULT_IMAGE = (640.0, 480.0)  # image size [px] when the camera has no image_bounds


class VizError(ValueError):
    """A result cannot be visualized as asked; the message says why."""


def import_meshcat():
    """``import meshcat`` without its zmq DeprecationWarning (pitfall 9); ImportError if absent."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"meshcat\..*")
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"zmq\..*")
        import meshcat
    return meshcat


# ---------------------------------------------------------------------------- geometry
def back_project(camera: Camera, xy: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Base-frame points imaged at pixels ``xy`` (..., 2) at depths ``depth`` (...) [m].

    Inverse of the pinhole projection: ``p_cam = [(x − O_x) z / fα_x, (y − O_y) z / fα_y, z]``
    and ``p_b = Rᵀ p_cam + p_bc``.
    """
    xy = np.asarray(xy, float)
    z = np.asarray(depth, float)
    fx, fy = camera.focal
    ox, oy = camera.principal_point
    p_cam = np.stack([(xy[..., 0] - ox) * z / fx, (xy[..., 1] - oy) * z / fy, z], axis=-1)
    return p_cam @ camera.rotation + camera.position


def depth_of(camera: Camera, p_b: np.ndarray) -> np.ndarray:
    """Depth ``z_c = K_z (p_b − p_bc)`` of base-frame points (..., 3) [m]."""
    return (np.asarray(p_b, float) - camera.position) @ camera.K_z


def image_border(camera: Camera, *pixel_sets: np.ndarray) -> np.ndarray:
    """``[[x_min, x_max], [y_min, y_max]]`` [px] to draw as the image border.

    The camera's ``image_bounds`` when set, else a 640×480 image centred on the principal
    point, grown (symmetrically) to contain every finite pixel of ``pixel_sets``.
    """
    if camera.image_bounds is not None:
        return np.array(camera.image_bounds, float)
    ox, oy = camera.principal_point
    half = np.array(DEFAULT_IMAGE) / 2.0
    for pts in pixel_sets:
        pts = np.asarray(pts, float).reshape(-1, 2)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts):
            reach = np.max(np.abs(pts - (ox, oy)), axis=0) * 1.1
            half = np.maximum(half, reach)
    return np.array([[ox - half[0], ox + half[0]], [oy - half[1], oy + half[1]]])


def _segment_placement(start: np.ndarray, end: np.ndarray) -> tuple[pin.SE3, float]:
    d = end - start
    length = float(np.linalg.norm(d))
    rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), d / length).matrix()
    return pin.SE3(rot, (start + end) / 2.0), length


def link_geometry(model: pin.Model) -> pin.GeometryModel:
    """Simple visuals for a model without meshes: cylinders between joint origins.

    Each joint gets a sphere at its origin (``joint_<joint name>``), each parent→child joint
    offset a cylinder carried by the parent joint (``link_<parent joint name>``; the last joint
    of a chain gets one to its farthest frame, e.g. the target), and the first joint a vertical
    post below it. Sizes scale with the arm's reach.
    """
    import coal

    segments: list[tuple[int, np.ndarray]] = []  # (parent joint, end point in its frame)
    has_child = set()
    for j in range(2, model.njoints):
        parent = model.parents[j]
        has_child.add(parent)
        segments.append((parent, model.jointPlacements[j].translation.copy()))
    for j in range(1, model.njoints):
        if j in has_child:
            continue
        tips = [f.placement.translation for f in model.frames if f.parentJoint == j]
        if tips:
            far = max(tips, key=lambda v: float(np.linalg.norm(v)))
            segments.append((j, np.array(far)))
    lengths = [float(np.linalg.norm(end)) for _, end in segments]
    reach = max(sum(lengths), 0.1)
    radius = min(max(0.03 * reach, 0.005), 0.04)
    geom = pin.GeometryModel()

    def add(name: str, joint: int, placement: pin.SE3, shape, rgba) -> None:
        obj = pin.GeometryObject(name, joint, placement, shape)
        obj.meshColor = np.array(rgba, float)
        geom.addGeometryObject(obj)

    names: set[str] = set()
    for joint, end in segments:
        if np.linalg.norm(end) < 1e-6:
            continue
        placement, length = _segment_placement(np.zeros(3), end)
        name = f"link_{model.names[joint]}"
        while name in names:
            name += "_"
        names.add(name)
        add(name, joint, placement, coal.Cylinder(radius, length), LINK_RGBA)
    for j in range(1, model.njoints):
        add(f"joint_{model.names[j]}", j, pin.SE3.Identity(), coal.Sphere(1.6 * radius), JOINT_RGBA)
    if model.njoints > 1:
        top = model.jointPlacements[1].translation.copy()
        height = 0.45 * reach
        placement, length = _segment_placement(top - np.array([0.0, 0.0, height]), top)
        add("post", 0, placement, coal.Cylinder(1.4 * radius, length), POST_RGBA)
    return geom


def _visuals(robot: Robot, meshes: str) -> pin.GeometryModel:
    visual = robot.visual_model
    if visual is None or visual.ngeoms == 0:
        return link_geometry(robot.model)
    visual = visual.copy()
    if meshes == "compact":  # pitfall 5: Pinocchio's own mesh copy, complete and smaller
        for obj in visual.geometryObjects:
            if obj.meshPath and hasattr(obj.geometry, "num_vertices"):
                obj.meshPath = ""
    elif meshes != "file":
        raise VizError(f"meshes must be 'compact' or 'file', got {meshes!r}")
    return visual


# ---------------------------------------------------------------------------- frames
@dataclass
class Frames:
    """A result resampled at a display rate; every array has the frame axis first.

    Attributes
    ----------
    t : (F,) times [s].
    q : (F, n) joint positions [rad].
    p : (F, 3) target (sphere centre) position, base frame [m].
    p_desired : (F, 3) desired target point: ``p_d`` back-projected at the current depth [m].
    image : dict name → (F, 2) pixels: ``centroid`` (p_v), ``reference`` (p_d) and, when
        recorded, ``estimate`` (p_xyo) [px].
    cameras : list of Camera
        The camera in the base frame at each frame: the same one for a fixed camera; for one
        on a robot frame (eye-in-hand), posed by that frame at ``q``.
    """

    t: np.ndarray
    q: np.ndarray
    p: np.ndarray
    p_desired: np.ndarray
    image: dict[str, np.ndarray]
    cameras: list[Camera]

    def __len__(self) -> int:
        return len(self.t)


def _interp(t_new: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, float)
    flat = values.reshape(len(t), -1)
    out = np.column_stack([np.interp(t_new, t, flat[:, k]) for k in range(flat.shape[1])])
    return out.reshape((len(t_new), *values.shape[1:]))


def world_camera(camera: Camera, robot: Robot, q: np.ndarray, data: pin.Data) -> Camera:
    """The camera in the base frame at ``q``: itself when fixed in the world; on a robot frame
    F (pose ``R_f, o_f``), rotation ``R_cf R_fᵀ`` and optical centre ``o_f + R_f c_f``."""
    if camera.frame == WORLD_FRAME:
        return camera
    pin.framesForwardKinematics(robot.model, data, q)
    placement = data.oMf[robot.frame_id(camera.frame)]
    R_f, o_f = placement.rotation, placement.translation
    return dataclasses.replace(
        camera,
        rotation=camera.rotation @ R_f.T,
        position=o_f + R_f @ camera.position,
        frame=WORLD_FRAME,
    )


def sample_frames(
    result: Result, camera: Camera, fps: float = DEFAULT_FPS, robot: Robot | None = None
) -> Frames:
    """Resample a result at ``fps`` frames per second (linear interpolation between samples).

    Frame k is at ``t = k / fps``; frames that coincide with recorded samples carry them
    exactly. A camera on a robot frame needs the ``robot`` (the plant) to pose it and the
    target in the base frame at every frame.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise VizError(f"fps must be > 0, got {fps!r}")
    if "e_s" in result:
        raise VizError(
            "an image-point result: replay it with vservo.viz.points.PointReplay "
            "(make_replay chooses)"
        )
    for name in ("q", "p", "p_v", "p_d"):
        if name not in result:
            raise VizError(f"the result has no signal {name!r}; it cannot be replayed")
    t = np.asarray(result.t, float)
    if len(t) == 0:
        raise VizError("the result is empty (no recorded sample)")
    n_frames = math.floor((t[-1] - t[0]) * fps + 1e-9) + 1
    times = t[0] + np.arange(n_frames) / fps
    q = _interp(times, t, result["q"])
    p_v = _interp(times, t, result["p_v"])
    p_d = _interp(times, t, result["p_d"])
    image = {"centroid": p_v[:, :2], "reference": p_d[:, :2]}
    if "p_xyo" in result:
        image["estimate"] = _interp(times, t, result["p_xyo"])
    if camera.frame == WORLD_FRAME:
        p = _interp(times, t, result["p"])
        cameras = [camera] * len(times)
        p_desired = back_project(camera, p_d[:, :2], depth_of(camera, p))
    else:  # the recorded p is relative to the camera's frame: pose both in the base frame
        if robot is None:
            raise VizError(f"a camera on the robot frame {camera.frame!r} needs the robot")
        data = robot.new_data()
        cameras = [world_camera(camera, robot, qk, data) for qk in q]
        p = np.array([robot.target_position(qk) for qk in q])
        p_desired = np.array(
            [back_project(cam, p_d[k, :2], depth_of(cam, p[k])) for k, cam in enumerate(cameras)]
        )
    return Frames(times, q, p, p_desired, image, cameras)


# ---------------------------------------------------------------------------- scene
def _translation(xyz) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T


def _set_position(node, xyz) -> None:
    """Move a node: a position track inside an animation frame, else a transform."""
    import_meshcat()
    from meshcat.animation import AnimationFrameVisualizer

    if isinstance(node, AnimationFrameVisualizer):
        node.set_property("position", "vector3", [float(v) for v in xyz])
    else:
        node.set_transform(_translation(xyz))


def _line(points: np.ndarray, color: int, segments: bool = False):
    import_meshcat()
    import meshcat.geometry as mg

    pts = np.asarray(points, np.float32)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    geometry = mg.PointsGeometry(pts.T)
    material = mg.LineBasicMaterial(color=color)
    return mg.LineSegments(geometry, material) if segments else mg.Line(geometry, material)


def draw_camera(
    node, apex: np.ndarray, corners: np.ndarray, axis_end: np.ndarray, plane: np.ndarray
) -> float:
    """Draw a camera under ``node``: the frustum from ``apex`` to the image ``corners`` (4, 3),
    the optical axis to ``axis_end``, the image plane (a translucent box posed by the 4×4
    ``plane``) and its border, all in ``node``'s coordinates [m]. Returns the image's larger
    side [m] (markers on it are sized from it)."""
    import_meshcat()
    import meshcat.geometry as mg

    edges = []
    for k in range(4):
        edges += [apex, corners[k], corners[k], corners[(k + 1) % 4]]
    node["frustum"].set_object(_line(np.array(edges), CAMERA_COLOR, segments=True))
    node["axis"].set_object(_line(np.array([apex, axis_end]), AXIS_COLOR))
    width = float(np.linalg.norm(corners[1] - corners[0]))
    height = float(np.linalg.norm(corners[3] - corners[0]))
    node["image"].set_object(
        mg.Box([width, height, 1e-4]),
        mg.MeshBasicMaterial(color=0xFFFFFF, transparent=True, opacity=0.55),
    )
    node["image"].set_transform(plane)
    node["border"].set_object(_line(np.vstack([corners, corners[:1]]), CAMERA_COLOR))
    return max(width, height)


def load_robot(vis, robot: Robot, visual_model: pin.GeometryModel):
    """Send the robot's visuals under ``robot/`` and return the Pinocchio visualizer that
    displays its configurations (``.display(q)``, into ``.viewer``)."""
    import_meshcat()
    from pinocchio.visualize import MeshcatVisualizer

    viz = MeshcatVisualizer(robot.model, pin.GeometryModel(), visual_model, copy_models=False)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=ROBOT_ROOT)
    return viz


def set_view_camera(vis, centre: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Place the view camera through the ``/Cameras/default`` paths (pitfall 4).

    meshcat's three.js world is y-up (its scene root is R_x(−90°)) and the camera's parents
    cancel that rotation, so the camera position and the orbit-controls target are three.js
    world coordinates ``(x, z, −y)``. The orbit target stays (0, 0, 0) unless a page script
    moves it: returns the target to set there (``centre`` in three.js coordinates).
    """
    vis["/Cameras/default"].set_transform(np.eye(4))
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(eye[0]), float(eye[2]), float(-eye[1])]
    )
    return np.array([centre[0], centre[2], -centre[1]])


def replay_animation(replay, vis) -> Any:
    """A ``meshcat.animation.Animation`` of every frame of ``replay`` (a :class:`Scene` or a
    :class:`~vservo.viz.points.PointReplay`, loaded) at its ``fps``."""
    from meshcat.animation import Animation

    anim = Animation(default_framerate=replay.fps)
    try:
        for k in range(len(replay.frames)):
            with anim.at_frame(vis, k) as frame:
                replay.show(frame, k)
    finally:
        replay._pin.viewer = vis
    return anim


def experiment_of(result: Result, needed: str):
    """The experiment rebuilt from the config saved with ``result`` (``summary['config']``);
    VizError naming what to pass instead (``needed``) when there is none."""
    config = result.summary.get("config")
    if not isinstance(config, dict):
        raise VizError(
            f"the result has no experiment config (summary['config']): pass {needed} explicitly"
        )
    from vservo.experiments.spec import ExperimentSpec

    source = str(result.summary.get("config_source", "<result>"))
    return ExperimentSpec.from_dict(config, source).build()


class Scene:
    """Robot, target, camera, paths and image plane of one result.

    Parameters
    ----------
    result : Result
        What to show; ``q``, ``p``, ``p_v``, ``p_d`` (and ``p_xyo`` if recorded) are used.
    robot, camera, target : optional
        Default: rebuilt from ``result.summary["config"]`` (the experiment config saved with
        the run) via :class:`vservo.experiments.spec.ExperimentSpec`.
    fps : float
        Display frame rate [1/s]; frames are ``result`` resampled at ``k / fps``.
    meshes : "compact" or "file"
        ``compact`` (default) sends Pinocchio's mesh copy (``meshPath`` cleared); ``file``
        sends the original mesh files (UR5's DAE files then render with parts missing).
    """

    def __init__(
        self,
        result: Result,
        robot: Robot | None = None,
        camera: Camera | None = None,
        target: SphereTarget | None = None,
        *,
        fps: float = DEFAULT_FPS,
        meshes: str = "compact",
    ) -> None:
        if robot is None or camera is None or target is None:
            exp = experiment_of(result, "robot, camera and target")
            robot = robot or exp.plant
            camera = camera or exp.camera
            target = target or exp.target
        self.result = result
        self.robot = robot
        self.mounted = camera.frame != WORLD_FRAME
        self.fps = float(fps)
        self.frames = sample_frames(result, camera, fps, robot)
        self.camera = self.frames.cameras[0]  # in the base frame, at the first frame
        self.target = target
        self.visual_model = _visuals(robot, meshes)
        self.radius = target.radius_for(camera)
        if self.mounted:
            depths = np.array(
                [depth_of(c, p) for c, p in zip(self.frames.cameras, self.frames.p, strict=True)]
            )
        else:
            depths = depth_of(self.camera, self.frames.p)
        self.depths = depths
        self.image_depth = 0.35 * float(np.nanmedian(depths)) if np.any(depths > 0) else 0.3
        self.border = image_border(camera, *self.frames.image.values())
        self._pin = None

    @property
    def principal_point(self) -> np.ndarray:
        """The camera's principal point [px] (the image panel's cross)."""
        return self.camera.principal_point

    # ------------------------------------------------------------------ geometry helpers
    def image_point(self, xy: np.ndarray, k: int = 0) -> np.ndarray:
        """Where pixel(s) ``xy`` lie on the displayed image plane at frame ``k``, base frame
        [m] (the plane moves with a camera on the robot)."""
        xy = np.asarray(xy, float)
        camera = self.frames.cameras[k]
        return back_project(camera, xy, np.full(xy.shape[:-1], self.image_depth))

    def camera_motion(self, k: int) -> np.ndarray:
        """The 4×4 rigid motion taking the camera at the first frame to frame ``k`` (the
        identity for a fixed camera): the camera's visuals, drawn at the first frame, move
        by it."""

        def pose(camera: Camera) -> np.ndarray:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = camera.rotation.T, camera.position
            return T

        return pose(self.frames.cameras[k]) @ np.linalg.inv(pose(self.frames.cameras[0]))

    def _image_corners(self) -> np.ndarray:
        (x0, x1), (y0, y1) = self.border
        return self.image_point(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))

    def joint_origins(self) -> np.ndarray:
        """(F·n, 3) joint origins over all frames (for framing the view)."""
        model = self.robot.model
        data = model.createData()
        pts = []
        for q in self.frames.q[:: max(1, len(self.frames) // 50)]:
            pin.forwardKinematics(model, data, q)
            pts.extend(data.oMi[j].translation.copy() for j in range(1, model.njoints))
        return np.array(pts)

    def view_pose(self, about_origin: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(look-at point, eye) of a view camera that frames robot, paths and camera.

        Seen from 30° elevation, 55° in azimuth off the camera's back (−60° for a camera
        looking straight down), far enough for the workspace box (or, with
        ``about_origin``, the ball around the base-frame origin holding it) to fill the
        75° field of view of meshcat's camera.
        """
        pts = np.vstack(
            [
                self.joint_origins(),
                self.frames.p,
                self.frames.p_desired,
                np.array([c.position for c in self.frames.cameras]),
                self._image_corners(),
            ]
        )
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if about_origin:
            centre = np.zeros(3)
            radius = float(np.max(np.linalg.norm(pts, axis=1)))
        else:
            low, high = pts.min(axis=0), pts.max(axis=0)
            centre = (low + high) / 2.0
            radius = float(np.max(np.linalg.norm(pts - centre, axis=1)))
        radius = max(radius, 0.1)
        # azimuth: 55° off the camera's back (so the image plane is seen from its front side,
        # obliquely), or −60° for a camera looking straight down; elevation 30°
        back = -self.camera.K_z
        if math.hypot(back[0], back[1]) > 0.2:
            az = math.atan2(back[1], back[0]) + math.radians(55.0)
        else:
            az = math.radians(-60.0)
        el = math.radians(30.0)
        direction = np.array(
            [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
        )
        distance = 1.0 * radius / math.sin(math.radians(75.0) / 2.0)
        return centre, centre + distance * direction

    # ------------------------------------------------------------------ writing
    def load(self, vis, about_origin: bool = True) -> None:
        """Send the static scene (objects, paths, view camera) and the first frame.

        ``about_origin``: the view camera looks at the base origin (what meshcat's orbit
        controls expect); ``False`` looks at the workspace centre, for a page that then sets
        ``viewer.controls.target`` to :attr:`orbit_target` (the HTML replay does).
        """
        import_meshcat()
        import meshcat.geometry as mg

        self._pin = load_robot(vis, self.robot, self.visual_model)
        root = vis["vservo"]
        root["target"].set_object(
            mg.Sphere(self.radius), mg.MeshLambertMaterial(color=RED, reflectivity=0.3)
        )
        # camera: frustum to the image border at the display depth, optical axis, image plane
        c = self.camera.position
        (x0, x1), (y0, y1) = self.border
        plane = np.eye(4)
        plane[:3, :3] = self.camera.rotation.T  # plane axes = image x, y; normal = optical axis
        plane[:3, 3] = self.image_point(np.array([(x0 + x1) / 2, (y0 + y1) / 2]))
        axis_end = c + self.camera.K_z * float(np.nanmax(self.depths))
        size = draw_camera(root["camera"], c, self._image_corners(), axis_end, plane)
        marker = 0.02 * size
        for name in self.frames.image:
            root["image"][name].set_object(
                mg.Sphere(marker), mg.MeshBasicMaterial(color=IMAGE_MARKERS[name])
            )
        paths = root["paths"]
        paths["travelled"].set_object(_line(self.frames.p, RED))
        paths["desired"].set_object(_line(self.frames.p_desired, GREEN))
        root["desired"].set_object(mg.Sphere(0.6 * self.radius), mg.MeshBasicMaterial(color=GREEN))
        self.orbit_target = self.set_view(vis, about_origin)
        self.show(vis, 0)

    def set_view(self, vis, about_origin: bool = False) -> np.ndarray:
        """Place the view camera (:func:`set_view_camera`); returns the orbit target (zero
        with ``about_origin``)."""
        return set_view_camera(vis, *self.view_pose(about_origin))

    def show(self, vis, k: int) -> None:
        """Write frame ``k`` (robot, sphere, markers) into ``vis`` or an animation frame."""
        if self._pin is None:
            raise RuntimeError("Scene.load(vis) must be called before show()")
        f = self.frames
        self._pin.viewer = vis
        self._pin.display(f.q[k])
        root = vis["vservo"]
        _set_position(root["target"], f.p[k])
        _set_position(root["desired"], f.p_desired[k])
        if self.mounted:
            root["camera"].set_transform(self.camera_motion(k))
        for name, xy in f.image.items():
            _set_position(root["image"][name], self.image_point(xy[k], k))

    def animation(self, vis) -> Any:
        """A ``meshcat.animation.Animation`` of every frame at :attr:`fps`."""
        return replay_animation(self, vis)
