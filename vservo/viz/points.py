"""The replay of an image-point run: the arm, the target's points and a camera that may ride it.

:class:`PointReplay` is :class:`~vservo.viz.scene.Scene`'s counterpart for a result of an
image-point experiment (``target: {type: points}``), eye-to-hand or eye-in-hand. The camera's
visuals live under one node whose pose follows the camera at every frame, so on the hand the
frustum moves with the flange:

* ``robot/visuals/*`` — the robot, as in :class:`~vservo.viz.scene.Scene`;
* ``vservo/points/<i>`` — the target's points (small red spheres, where the plant puts them);
* ``vservo/camera`` — posed at the camera (camera → world); under it, in camera coordinates:
  ``frustum``, ``axis``, ``image`` (the image plane at a display depth), ``border`` and
  ``markers/{point,goal}<i>``: each point's image and its goal image drawn on that plane;
* ``vservo/paths/camera`` — the optical centre's path (orange); ``vservo/paths/<i>`` — each
  point's path in the world (red; a fixed target's points do not move);
* the view camera framing arm, points and camera.

``frames.image`` holds the per-frame pixels (``point<i>``, ``goal<i>``) for the HTML image
panel (:mod:`vservo.viz.html`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from vservo.model.robot import Robot
from vservo.model.scene import PointScene
from vservo.simulation.results import Result
from vservo.viz.scene import (
    AXIS_COLOR,
    DEFAULT_FPS,
    DEFAULT_IMAGE,
    GREEN,
    RED,
    VizError,
    _interp,
    _line,
    _visuals,
    draw_camera,
    experiment_of,
    import_meshcat,
    load_robot,
    replay_animation,
    set_view_camera,
)

__all__ = ["PointFrames", "PointReplay"]

POINT_TRACK, GOAL_TRACK = "point", "goal"


@dataclass
class PointFrames:
    """An image-point result resampled at a display rate (frame axis first).

    Attributes
    ----------
    t : (F,) times [s]; q : (F, n) joint positions [rad].
    camera : (F, 4, 4) camera → world poses.
    points : (F, N, 3) the target's points in the world [m].
    image : dict name → (F, 2) pixels: ``point<i>`` (measured) and ``goal<i>`` (reference).
    """

    t: np.ndarray
    q: np.ndarray
    camera: np.ndarray
    points: np.ndarray
    image: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.t)


def sample_point_frames(result: Result, scene: PointScene, fps: float) -> PointFrames:
    """Resample ``result`` at ``fps`` and pose camera and points with the plant's ``scene``."""
    if not (math.isfinite(fps) and fps > 0):
        raise VizError(f"fps must be > 0, got {fps!r}")
    for name in ("q", "s", "s_d"):
        if name not in result:
            raise VizError(f"the result has no signal {name!r}; it cannot be replayed")
    t = np.asarray(result.t, float)
    if len(t) == 0:
        raise VizError("the result is empty (no recorded sample)")
    times = t[0] + np.arange(math.floor((t[-1] - t[0]) * fps + 1e-9) + 1) / fps
    q = _interp(times, t, result["q"])
    s, s_d = _interp(times, t, result["s"]), _interp(times, t, result["s_d"])
    data, zero = scene.robot.new_data(), np.zeros(scene.robot.n)
    poses, points = [], []
    for qk in q:
        P = scene.view.kinematics(qk, zero, data).P
        R_c, c = scene.view.camera_pose(data)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R_c.T, c
        poses.append(T)
        points.append(c + P @ R_c)  # world: c + R_cᵀ P_i
    image = {}
    for i in range(s.shape[1] // 2):
        image[f"{POINT_TRACK}{i}"] = s[:, 2 * i : 2 * i + 2]
        image[f"{GOAL_TRACK}{i}"] = s_d[:, 2 * i : 2 * i + 2]
    return PointFrames(times, q, np.array(poses), np.array(points), image)


class PointReplay:
    """Robot, points and (moving) camera of one image-point result (module docs).

    Parameters
    ----------
    result : Result
        An image-point run (``q``, ``s``, ``s_d``).
    robot, scene : optional
        The plant and its :class:`~vservo.model.scene.PointScene`; default rebuilt from the config
        saved with the result.
    fps, meshes
        As for :class:`~vservo.viz.scene.Scene`.
    """

    def __init__(
        self,
        result: Result,
        robot: Robot | None = None,
        scene: PointScene | None = None,
        *,
        fps: float = DEFAULT_FPS,
        meshes: str = "compact",
    ) -> None:
        if robot is None or scene is None:
            exp = experiment_of(result, "robot and scene")
            robot, scene = robot or exp.plant, scene or exp.scene
        self.result, self.robot, self.scene = result, robot, scene
        self.fps = float(fps)
        self.frames = sample_point_frames(result, scene, self.fps)
        self.visual_model = _visuals(robot, meshes)
        features = scene.features
        self.focal, self.principal_point = features.focal, features.principal_point
        if scene.image_bounds is not None:
            self.border = np.array(scene.image_bounds, float)
        else:
            half = np.array(DEFAULT_IMAGE) / 2.0
            ox, oy = self.principal_point
            self.border = np.array([[ox - half[0], ox + half[0]], [oy - half[1], oy + half[1]]])
        depths = np.einsum(
            "fij,fj->fi",
            np.linalg.inv(self.frames.camera)[:, :3, :3],
            self.frames.points.mean(axis=1) - self.frames.camera[:, :3, 3],
        )[:, 2]
        self.image_depth = 0.35 * float(np.median(depths)) if np.any(depths > 0) else 0.1
        extent = np.ptp(features.points, axis=0).max()
        self.radius = 0.06 * float(extent) if extent > 0 else 0.005
        self._pin = None

    # ------------------------------------------------------------------ geometry helpers
    def image_point(self, xy: np.ndarray) -> np.ndarray:
        """Pixel(s) ``xy`` on the displayed image plane, in camera coordinates [m]."""
        xy = np.asarray(xy, float)
        d = self.image_depth
        return np.stack(
            [
                (xy[..., 0] - self.principal_point[0]) * d / self.focal[0],
                (xy[..., 1] - self.principal_point[1]) * d / self.focal[1],
                np.full(xy.shape[:-1], d),
            ],
            axis=-1,
        )

    def _image_corners(self) -> np.ndarray:
        (x0, x1), (y0, y1) = self.border
        return self.image_point(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))

    def view_pose(self, about_origin: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(look-at point, eye) of a view camera that frames arm, points and camera, from 30°
        elevation and −60° azimuth."""
        model = self.robot.model
        data = model.createData()
        pts = [self.frames.points.reshape(-1, 3), self.frames.camera[:, :3, 3]]
        for q in self.frames.q[:: max(1, len(self.frames) // 50)]:
            pin.forwardKinematics(model, data, q)
            pts.append(np.array([data.oMi[j].translation for j in range(1, model.njoints)]))
        pts = np.vstack(pts)
        centre = np.zeros(3) if about_origin else (pts.min(axis=0) + pts.max(axis=0)) / 2.0
        radius = max(float(np.max(np.linalg.norm(pts - centre, axis=1))), 0.1)
        az, el = math.radians(-60.0), math.radians(30.0)
        direction = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                              math.sin(el)])  # fmt: skip
        return centre, centre + radius / math.sin(math.radians(75.0) / 2.0) * direction

    # ------------------------------------------------------------------ writing
    def load(self, vis, about_origin: bool = True) -> None:
        """Send the static scene and the first frame (as :meth:`Scene.load`)."""
        import_meshcat()
        import meshcat.geometry as mg

        self._pin = load_robot(vis, self.robot, self.visual_model)
        root = vis["vservo"]
        for i in range(self.frames.points.shape[1]):
            root["points"][str(i)].set_object(
                mg.Sphere(self.radius), mg.MeshLambertMaterial(color=RED, reflectivity=0.3)
            )
            root["paths"][str(i)].set_object(_line(self.frames.points[:, i], RED))
        root["paths"]["camera"].set_object(_line(self.frames.camera[:, :3, 3], AXIS_COLOR))
        cam = root["camera"]
        (x0, x1), (y0, y1) = self.border
        plane = np.eye(4)
        plane[:3, 3] = self.image_point(np.array([(x0 + x1) / 2, (y0 + y1) / 2]))
        axis_end = np.array([0.0, 0.0, 2.5 * self.image_depth])
        size = draw_camera(cam, np.zeros(3), self._image_corners(), axis_end, plane)
        marker = 0.015 * size
        for name in self.frames.image:
            color = GREEN if name.startswith(GOAL_TRACK) else RED
            cam["markers"][name].set_object(mg.Sphere(marker), mg.MeshBasicMaterial(color=color))
        self.orbit_target = set_view_camera(vis, *self.view_pose(about_origin))
        self.show(vis, 0)

    def show(self, vis, k: int) -> None:
        """Write frame ``k`` (robot, points, camera and its image markers)."""
        if self._pin is None:
            raise RuntimeError("PointReplay.load(vis) must be called before show()")
        f = self.frames
        self._pin.viewer = vis
        self._pin.display(f.q[k])
        root = vis["vservo"]
        for i, p in enumerate(f.points[k]):
            T = np.eye(4)
            T[:3, 3] = p
            root["points"][str(i)].set_transform(T)
        root["camera"].set_transform(f.camera[k])
        for name, xy in f.image.items():
            T = np.eye(4)
            T[:3, 3] = self.image_point(xy[k])
            root["camera"]["markers"][name].set_transform(T)

    def animation(self, vis) -> Any:
        """A ``meshcat.animation.Animation`` of every frame at :attr:`fps`."""
        return replay_animation(self, vis)
