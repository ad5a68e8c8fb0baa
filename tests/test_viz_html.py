"""The HTML replay, proven in a real browser (Debian chromium, headless, through Playwright).

A missing chromium or Playwright FAILS these tests (never skips): CI installs chromium
(.ci/run). Set VSERVO_SCREENSHOTS=<folder> to keep the screenshots (robot shown / hidden).
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from vservo import (
    Camera,
    CascadeRunner,
    IndirectAdaptiveIBVS,
    Robot,
    SlotineLiAdaptive,
    SphereTarget,
    look_at_rotation,
    make_integrator,
)
from vservo.cli import main
from vservo.experiments.experiment import load_experiment
from vservo.model.dynamic_regressors import BaseParameters
from vservo.model.kinematic_regressors import CameraOnly
from vservo.model.reference import SumOfSines
from vservo.viz import Scene, export_html, sample_frames
from vservo.viz.scene import back_project, depth_of

CHROMIUM = "/usr/bin/chromium"
# design/meshcat.md: WebGL through SwiftShader on the CPU; --enable-unsafe-swiftshader is required
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
VIEWPORT = {"width": 900, "height": 650}
SEEK_TIME = 1.0  # s: frame 30 at 30 fps = recorded sample 100 at record_dt 0.01 s
ALLOWED_URLS = {"http://www.w3.org/1999/xhtml"}  # an XML namespace string in three.js, not a fetch


# ---------------------------------------------------------------------------- browser
@pytest.fixture(scope="module")
def browser_context():
    """One headless chromium for the module. Missing browser or Playwright: the test fails."""
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        pytest.fail(
            f"{CHROMIUM} not found: the browser tests need Debian's chromium "
            "(apt-get install -y chromium; .ci/run does it)"
        )
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:  # pragma: no cover - the test extra installs it
        pytest.fail(f"Playwright is missing ({exc}): pip install -e '.[test]'")
    profile = tempfile.mkdtemp(prefix="vservo-chromium-")
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM,
            headless=True,
            args=CHROMIUM_FLAGS,
            viewport=VIEWPORT,
        )
        try:
            yield context
        finally:
            context.close()
            shutil.rmtree(profile, ignore_errors=True)


def screenshot_dir() -> Path | None:
    folder = os.environ.get("VSERVO_SCREENSHOTS")
    if not folder:
        return None
    path = Path(folder)
    path.mkdir(parents=True, exist_ok=True)
    return path


JS_COUNT_MESHES = """() => { let n = 0; viewer.scene.traverse(o => { if (o.isMesh) n++; });
  return n; }"""

JS_SEEK = """(t) => { viewer.animator.play(); viewer.animator.pause(); viewer.animator.seek(t);
  for (const name of ["Grid", "Axes"])  // pitfall 8: lines crossing the near plane
    viewer.scene_tree.find([name]).set_property("visible", false);
  viewer.scene.updateMatrixWorld(true); viewer.set_dirty(); return viewer.animator.duration; }"""

# position of a /meshcat/... node in the meshcat (= Pinocchio world) frame; three.js is y-up
JS_NODE_POSITION = """(path) => {
  const root = viewer.scene_tree.find(["meshcat"]).object;
  const obj = viewer.scene_tree.find(["meshcat", ...path]).object;
  viewer.scene.updateMatrixWorld(true);
  const m = root.matrixWorld.clone().invert().multiply(obj.matrixWorld).elements;
  return [m[12], m[13], m[14]]; }"""

# pixel box of the robot on screen: its meshes' world bounding-box corners projected
JS_ROBOT_BOX = """() => {
  const group = viewer.scene_tree.find(["meshcat", "robot"]).object, cam = viewer.camera;
  viewer.scene.updateMatrixWorld(true);
  const canvas = viewer.renderer.domElement, w = canvas.clientWidth, h = canvas.clientHeight;
  let x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  group.traverse(o => { if (!o.isMesh) return;
    o.geometry.computeBoundingBox(); const b = o.geometry.boundingBox;
    for (const cx of [b.min.x, b.max.x]) for (const cy of [b.min.y, b.max.y])
      for (const cz of [b.min.z, b.max.z]) {
        const v = b.min.clone().set(cx, cy, cz).applyMatrix4(o.matrixWorld).project(cam);
        const px = (v.x + 1) / 2 * w, py = (1 - v.y) / 2 * h;
        x0 = Math.min(x0, px); x1 = Math.max(x1, px); y0 = Math.min(y0, py); y1 = Math.max(y1, py);
      } });
  return [x0, y0, x1, y1, w, h]; }"""

JS_SET_ROBOT_VISIBLE = """(visible) => {
  viewer.scene_tree.find(["meshcat", "robot"]).set_property("visible", visible);
  viewer.set_dirty(); }"""


def _external_urls(text: str) -> set[str]:
    return set(re.findall(r"https?://[^\s\"'<>)\\]+", text)) - ALLOWED_URLS


def _png(data: bytes) -> np.ndarray:
    import io

    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=np.int16)


def check_replay(context, html: Path, robot: Robot, result, scene: Scene, link: str, label: str):
    """Load, wait, check network / rendering / FK; returns the robot-shown screenshot."""
    text = html.read_text(encoding="utf-8")
    assert not _external_urls(text), f"external URLs in the replay: {_external_urls(text)}"
    assert "<script src" not in text and "<link " not in text

    page = context.new_page()
    requests: list[str] = []
    page.on("request", lambda request: requests.append(request.url))
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    try:
        page.goto(html.resolve().as_uri())
        page.wait_for_function("window.vservoReady === true", timeout=30_000)
        n_visuals = scene.visual_model.ngeoms
        expected = n_visuals + 3 + len(scene.frames.image)  # + target, desired, image plane
        page.wait_for_function(f"({JS_COUNT_MESHES})() >= {expected}", timeout=30_000)
        assert not errors, errors
        offsite = [u for u in requests if not u.startswith(("file://", "data:", "blob:"))]
        assert not offsite, f"network requests during load: {offsite}"
        duration = page.evaluate(JS_SEEK, SEEK_TIME)
        assert duration == pytest.approx(scene.frames.t[-1], abs=1.5 / scene.fps)
        k = round(SEEK_TIME * scene.fps)
        page.wait_for_function(f"window.vservoImageFrame === {k}", timeout=10_000)  # panel

        # one link and the sphere, read back from the page, against Pinocchio FK
        assert scene.frames.t[k] == pytest.approx(SEEK_TIME, abs=1e-12)
        i = int(np.argmin(np.abs(result.t - SEEK_TIME)))
        q = result["q"][i]
        data = robot.model.createData()
        geom_data = scene.visual_model.createData()
        pin.forwardKinematics(robot.model, data, q)
        pin.updateGeometryPlacements(robot.model, data, scene.visual_model, geom_data)
        gid = scene.visual_model.getGeometryId(link)
        expected_link = geom_data.oMg[gid].translation
        got_link = np.array(page.evaluate(JS_NODE_POSITION, ["robot", "visuals", link]))
        np.testing.assert_allclose(got_link, expected_link, atol=1e-6)
        got_sphere = np.array(page.evaluate(JS_NODE_POSITION, ["vservo", "target"]))
        np.testing.assert_allclose(got_sphere, robot.target_position(q), atol=1e-6)

        # the robot really renders: shown vs hidden differ inside its projected box
        page.wait_for_timeout(400)
        shown = page.screenshot()
        x0, y0, x1, y1, w, h = page.evaluate(JS_ROBOT_BOX)
        page.evaluate(JS_SET_ROBOT_VISIBLE, False)
        page.wait_for_timeout(400)
        hidden = page.screenshot()
        page.evaluate(JS_SET_ROBOT_VISIBLE, True)
    finally:
        page.close()
    a, b = _png(shown), _png(hidden)
    sy, sx = a.shape[0] / h, a.shape[1] / w
    box = (
        slice(max(0, int((y0 - 10) * sy)), min(a.shape[0], int((y1 + 10) * sy) + 1)),
        slice(max(0, int((x0 - 10) * sx)), min(a.shape[1], int((x1 + 10) * sx) + 1)),
    )
    changed = np.max(np.abs(a - b), axis=2) > 40
    inside, total = int(changed[box].sum()), int(changed.sum())
    assert inside > 300, f"robot shown vs hidden: only {inside} pixels differ near the robot"
    assert inside >= 0.9 * total, f"{total - inside} changed pixels lie outside the robot box"
    folder = screenshot_dir()
    if folder is not None:
        (folder / f"{label}.png").write_bytes(shown)
        (folder / f"{label}-robot-hidden.png").write_bytes(hidden)
    return shown


# ---------------------------------------------------------------------------- results
@pytest.fixture(scope="module")
def paper_result(tmp_path_factory):
    exp = load_experiment()
    exp.duration = 2.0
    result = exp.run()
    folder = result.save(tmp_path_factory.mktemp("paper") / "run")
    return exp, result, folder


def ur5_runner() -> tuple[CascadeRunner, Robot, Camera, SphereTarget]:
    robot = Robot.load("ur5", target_frame="tool0", target_offset=[0.0, 0.0, 0.05])
    q0 = np.array([0.3, -1.2, 1.6, -1.9, -1.5, 0.2])
    p0 = robot.target_position(q0)
    position = p0 + np.array([1.0, 0.5, 0.7])
    camera = Camera(np.array([600.0, 600.0]), np.zeros(2), look_at_rotation(position, p0), position)
    target = SphereTarget(radius=0.03)
    beta = target.beta_for(camera)
    a_perp, a_z = CameraOnly(robot).true_parameters(camera, beta)
    dyn = BaseParameters(robot)
    reference = SumOfSines(
        offset=camera.features(p0, beta),
        amplitude=[[40.0, 40.0, 5.0]],
        omega=[[1.0, 1.0, 0.5]],
        phase=[[0.0, 1.6, 0.0]],
    )
    kin = IndirectAdaptiveIBVS(0.9 * a_perp, 1.1 * a_z, "camera_only", gamma_perp=0.1)
    dynamic = SlotineLiAdaptive(1.1 * dyn.true_parameters(robot), dyn)
    return CascadeRunner(robot, camera, target, reference, kin, dynamic, q0), robot, camera, target


# ---------------------------------------------------------------------------- geometry
def test_desired_path_reimages_at_the_reference(paper_result):
    exp, result, _ = paper_result
    frames = sample_frames(result, exp.camera, fps=30)
    for k in (0, 17, len(frames) - 1):
        xy, z = exp.camera.project(frames.p_desired[k])
        np.testing.assert_allclose(xy, frames.image["reference"][k], atol=1e-9)
        assert z == pytest.approx(depth_of(exp.camera, frames.p[k]), abs=1e-12)
    pts = back_project(exp.camera, np.array([[12.0, -40.0]]), np.array([0.7]))
    xy, z = exp.camera.project(pts[0])
    np.testing.assert_allclose(xy, [12.0, -40.0], atol=1e-9)
    assert z == pytest.approx(0.7)


def test_scene_from_saved_result_uses_its_config(paper_result):
    exp, _, folder = paper_result
    from vservo.simulation.results import Result

    scene = Scene(Result.load(folder))
    assert scene.robot.n == 3
    assert scene.radius == pytest.approx(exp.target.radius_for(exp.camera))
    assert scene.visual_model.ngeoms > 0  # simple link geometry for the mesh-less 3R
    assert len(scene.frames) == 61 and scene.frames.t[30] == pytest.approx(1.0)


# ---------------------------------------------------------------------------- browser
def test_paper_3r_replay_renders_offline(browser_context, paper_result, tmp_path):
    exp, result, _ = paper_result
    html = export_html(result, tmp_path / "paper_3r.html")
    scene = Scene(result)
    check_replay(browser_context, html, exp.plant, result, scene, "link_joint3", "paper_3r")


def test_ur5_replay_renders_offline(browser_context, tmp_path):
    runner, robot, camera, target = ur5_runner()
    result = runner.run(1.5, make_integrator("rk4", dt=1e-3), 0.01)
    assert result.stop_reason is None
    html = export_html(result, tmp_path / "ur5.html", robot=robot, camera=camera, target=target)
    scene = Scene(result, robot, camera, target)
    assert all(not g.meshPath for g in scene.visual_model.geometryObjects)  # pitfall 5
    check_replay(browser_context, html, robot, result, scene, "wrist_3_link_0", "ur5")


def test_cli_run_writes_html(tmp_path, capsys):
    import yaml

    from vservo.experiments.config import load_yaml

    config, _ = load_yaml(None)
    config["simulation"]["duration"] = 0.5
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(config))
    out = tmp_path / "run.html"
    assert main(["run", str(path), "--out", str(tmp_path / "r"), "--html", str(out)]) == 0
    assert "window.vservoFrames = 16;" in out.read_text(encoding="utf-8")
    assert f"replay: {out}" in capsys.readouterr().out


def test_cli_replay_writes_html(paper_result, tmp_path, capsys):
    _, _, folder = paper_result
    out = tmp_path / "cli.html"
    assert main(["replay", str(folder), "--html", str(out), "--fps", "10"]) == 0
    text = out.read_text(encoding="utf-8")
    assert "window.vservoReady = true" in text and "window.vservoFrames = 21;" in text
    assert "replay:" in capsys.readouterr().out
    assert main(["replay", str(folder)]) == 2  # neither --viz nor --html
    assert main(["replay", str(tmp_path / "missing"), "--html", str(out)]) == 2


def test_the_sphere_sampler_refuses_an_image_point_run_and_make_replay_chooses():
    from vservo.viz.points import PointReplay
    from vservo.viz.replay import make_replay
    from vservo.viz.scene import VizError

    exp = load_experiment("ur5_eye_to_hand_points.yaml")
    exp.duration = 0.05
    result = exp.run()
    with pytest.raises(VizError, match=r"image-point result: replay it with .*PointReplay"):
        sample_frames(result, exp.camera)
    replay = make_replay(result, fps=100.0)
    assert isinstance(replay, PointReplay) and len(replay.frames) == 6
    assert sorted(replay.frames.image)[:2] == ["goal0", "goal1"]


def test_eye_in_hand_point_replay_renders_offline(browser_context, tmp_path):
    """An image-point run with the camera on the hand: the frustum rides the flange (its node
    at the true optical centre, frame by frame), the points sit where the plant puts them, and
    the image panel follows the animation."""
    from vservo.viz.points import PointReplay

    exp = load_experiment("ur5_eye_in_hand_point_ibvs.yaml")
    exp.duration = 1.5
    result = exp.run()
    html = export_html(result, tmp_path / "eye_in_hand.html")
    replay = PointReplay(result)
    text = html.read_text(encoding="utf-8")
    assert not _external_urls(text) and "<script src" not in text
    page = browser_context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    try:
        page.goto(html.resolve().as_uri())
        page.wait_for_function("window.vservoReady === true", timeout=30_000)
        n_points = replay.frames.points.shape[1]
        expected = replay.visual_model.ngeoms + n_points + 1 + len(replay.frames.image)
        page.wait_for_function(f"({JS_COUNT_MESHES})() >= {expected}", timeout=30_000)
        centres = {}
        for t in (0.0, SEEK_TIME):
            page.evaluate(JS_SEEK, t)
            k = round(t * replay.fps)
            page.wait_for_function(f"window.vservoImageFrame === {k}", timeout=10_000)
            i = int(np.argmin(np.abs(result.t - t)))
            data = exp.plant.new_data()
            kin = exp.scene.view.kinematics(result["q"][i], np.zeros(6), data)
            R_c, c = exp.scene.view.camera_pose(data)
            got = np.array(page.evaluate(JS_NODE_POSITION, ["vservo", "camera"]))
            np.testing.assert_allclose(got, c, atol=1e-6)
            got_point = np.array(page.evaluate(JS_NODE_POSITION, ["vservo", "points", "2"]))
            np.testing.assert_allclose(got_point, c + R_c.T @ kin.P[2], atol=1e-6)
            centres[t] = got
        assert not errors, errors
        folder = screenshot_dir()
        if folder is not None:  # the frame at SEEK_TIME, as docs/figures/viz_ur5_eye_in_hand.png
            page.wait_for_timeout(400)
            (folder / "ur5_eye_in_hand.png").write_bytes(page.screenshot())
    finally:
        page.close()
    assert np.linalg.norm(centres[SEEK_TIME] - centres[0.0]) > 0.02  # the camera moved with the arm


def test_eye_in_hand_sphere_replay_renders_offline(browser_context, tmp_path):
    """The paper's sphere with the camera on the hand: the camera's visuals ride the flange
    (the node moves by the camera's motion since the first frame), the sphere stays where it
    is on the table, and each image marker lies on the moving image plane, on the ray of its
    pixel through the camera of that frame."""
    exp = load_experiment("ur5_eye_in_hand_sphere.yaml")
    exp.duration = 1.5
    result = exp.run()
    assert result.stop_reason is None
    html = export_html(result, tmp_path / "eye_in_hand_sphere.html")
    scene = Scene(result)
    assert scene.mounted and not _external_urls(html.read_text(encoding="utf-8"))
    page = browser_context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    moved = []
    try:
        page.goto(html.resolve().as_uri())
        page.wait_for_function("window.vservoReady === true", timeout=30_000)
        for t in (0.0, SEEK_TIME):
            page.evaluate(JS_SEEK, t)
            k = round(t * scene.fps)
            page.wait_for_function(f"window.vservoImageFrame === {k}", timeout=10_000)
            camera = np.array(page.evaluate(JS_NODE_POSITION, ["vservo", "camera"]))
            np.testing.assert_allclose(camera, scene.camera_motion(k)[:3, 3], atol=1e-6)
            sphere = np.array(page.evaluate(JS_NODE_POSITION, ["vservo", "target"]))
            np.testing.assert_allclose(sphere, exp.plant.target_offset, atol=1e-6)
            marker = np.array(page.evaluate(JS_NODE_POSITION, ["vservo", "image", "centroid"]))
            xy, z = scene.frames.cameras[k].project(marker)  # the frame's own camera
            np.testing.assert_allclose(xy, scene.frames.image["centroid"][k], atol=1e-4)
            assert z == pytest.approx(scene.image_depth, rel=1e-6)
            moved.append(scene.frames.cameras[k].position)
        assert not errors, errors
        folder = screenshot_dir()
        if (
            folder is not None
        ):  # the frame at SEEK_TIME, as docs/figures/viz_ur5_eye_in_hand_sphere.png
            page.wait_for_timeout(400)
            (folder / "ur5_eye_in_hand_sphere.png").write_bytes(page.screenshot())
    finally:
        page.close()
    assert np.linalg.norm(moved[1] - moved[0]) > 0.003  # it moved with the arm (6.1 mm in 1 s)
