"""vservo.viz.points: the replay frames of an image-point run (no browser; the page itself is
tested in tests/test_viz_html.py)."""

from __future__ import annotations

import numpy as np
import pytest

from vservo.experiments.experiment import load_experiment
from vservo.viz.points import PointReplay
from vservo.viz.scene import VizError


@pytest.fixture(scope="module")
def eye_to_hand():
    exp = load_experiment("ur5_eye_to_hand_points.yaml")
    exp.duration = 0.5
    return exp, exp.run()


def test_frames_pose_the_camera_and_the_points_as_the_scene_does(eye_to_hand):
    exp, result = eye_to_hand
    replay = PointReplay(result, fps=20.0)
    f = replay.frames
    assert len(f) == 11 and f.camera.shape == (11, 4, 4) and f.points.shape == (11, 4, 3)
    for k in (0, 10):
        R = f.camera[k, :3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        # the points seen from the camera pose are the scene's camera-frame points
        P = exp.scene.measure(f.q[k], np.zeros(6), exp.plant.new_data()).P
        np.testing.assert_allclose((f.points[k] - f.camera[k, :3, 3]) @ R, P, atol=1e-12)
    # eye-to-hand: the camera stays, the points move with the tool
    np.testing.assert_allclose(f.camera[0], f.camera[-1], atol=1e-15)
    assert np.linalg.norm(f.points[-1] - f.points[0]) > 1e-3
    np.testing.assert_allclose(f.image["point0"][0], result["s"][0, :2])
    np.testing.assert_allclose(f.image["goal3"][-1], result["s_d"][-1, 6:8])


def test_image_points_lie_on_the_displayed_plane_along_their_rays(eye_to_hand):
    _, result = eye_to_hand
    replay = PointReplay(result, fps=20.0)
    xy = np.array([[100.0, 50.0], [320.0, 240.0]])
    local = replay.image_point(xy)
    np.testing.assert_allclose(local[:, 2], replay.image_depth)
    pixels = replay.focal * local[:, :2] / local[:, 2:] + replay.principal_point
    np.testing.assert_allclose(pixels, xy, atol=1e-12)


def test_a_sphere_result_is_refused(eye_to_hand):
    exp = load_experiment("paper_3r.yaml")
    exp.duration = 0.05
    with pytest.raises(VizError, match="no signal 's'"):
        PointReplay(exp.run(), robot=exp.plant, scene=eye_to_hand[0].scene)
