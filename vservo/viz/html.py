"""Self-contained HTML replay of a result: no server, no network, opens from disk.

The scene is recorded offline by a :class:`RecordingWindow` (a stand-in for meshcat's
``ViewerWindow`` that keeps the scene tree the way the meshcat server does) and written with
the three.js viewer bundled in the meshcat wheel, inlined. The replay is a
``meshcat.animation.Animation`` at ``fps`` frames per second: play / pause / reset and a time
scrubber in the *Animations* panel (top right). A panel (top left) draws the camera image at
the animation's current time: border, reference path and point, centroid trail and point, and
the observer estimate. Commands are decoded synchronously from inline
base64 (no ``fetch``), so the page makes no request at all, and ``window.vservoReady`` is set
when the scene is built.

>>> from vservo.viz import export_html
>>> export_html(result, "replay.html")          # doctest: +SKIP
"""

from __future__ import annotations

import base64
import html as html_lib
import json
import os
from pathlib import Path

import numpy as np

from vservo.files import make_folder, write_atomic
from vservo.simulation.results import Result
from vservo.viz.replay import make_replay
from vservo.viz.scene import DEFAULT_FPS, Scene, import_meshcat

__all__ = ["RecordingWindow", "export_html", "replay_html"]

_COMMANDS = ("set_transform", "set_object", "delete", "set_property", "set_animation")


def _viewer_js() -> str:
    meshcat = import_meshcat()

    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


class RecordingWindow:
    """An offline meshcat window: ``send`` stores commands in a scene tree.

    Same semantics as the meshcat server (``set_object`` replaces a node's object and clears its
    properties, ``set_transform`` / ``set_animation`` replace, ``set_property`` appends,
    ``delete`` removes a subtree), so the page built from it equals meshcat's ``static_html``.
    """

    def __init__(self) -> None:
        import_meshcat()
        from meshcat.servers.tree import SceneTree

        self._new_tree = SceneTree
        self.tree = SceneTree()
        self.web_url = None

    def connect_zmq(self) -> None:  # the ViewerWindow interface, nothing to connect
        pass

    def send(self, command) -> None:
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        kind = data["type"]
        if kind not in _COMMANDS:
            raise ValueError(f"unsupported meshcat command {kind!r}")
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        if kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = self._new_tree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        else:
            node.animation = packed

    def commands(self) -> list[bytes]:
        """Packed commands in replay order: objects, properties, transforms; animations last."""
        from meshcat.servers.tree import walk

        out, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#vservo-legend {{ position: absolute; left: 8px; bottom: 8px; padding: 6px 10px;
  font: 12px/1.5 sans-serif; background: rgba(255,255,255,0.85); border-radius: 4px; }}
#vservo-legend b {{ display: inline-block; width: 10px; height: 10px; border-radius: 5px;
  margin-right: 4px; }}
#vservo-image {{ position: absolute; left: 8px; top: 8px; background: rgba(255,255,255,0.9);
  border-radius: 4px; font: 12px sans-serif; padding: 4px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="vservo-legend">{legend}</div>
<div id="vservo-image"><div id="vservo-image-label">camera image</div>
<canvas id="vservo-image-canvas" width="320" height="240"></canvas></div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = {commands};
  for (var i = 0; i < commands.length; i++) {{
    var raw = atob(commands[i]);
    var bytes = new Uint8Array(raw.length);
    for (var k = 0; k < raw.length; k++) bytes[k] = raw.charCodeAt(k);
    viewer.handle_command_bytearray(bytes);
  }}
  var target = {orbit_target};
  viewer.controls.target.set(target[0], target[1], target[2]);
  viewer.controls.update();
  viewer.set_dirty();
  window.vservoFps = {fps};
  window.vservoFrames = {frames};
  window.vservoReady = true;
}})();
</script>
<script>
// The image-plane panel: border, then every track (a pixel series: the sphere's reference,
// estimate and centroid, or each image point and its goal) as its path (whole, or up to now)
// and its current dot, redrawn at the animation's current time (play or scrub).
(function () {{
  var data = {image_data};
  var canvas = document.getElementById("vservo-image-canvas");
  var label = document.getElementById("vservo-image-label");
  var ctx = canvas.getContext("2d");
  var bx = data.border[0], by = data.border[1];
  var scale = Math.min(320 / (bx[1] - bx[0]), 240 / (by[1] - by[0]));
  canvas.width = Math.round(scale * (bx[1] - bx[0]));
  canvas.height = Math.round(scale * (by[1] - by[0]));
  function px(p) {{ return [(p[0] - bx[0]) * scale, (p[1] - by[0]) * scale]; }}
  function path(points, upto, color) {{
    ctx.strokeStyle = color; ctx.lineWidth = 1; ctx.beginPath();
    for (var i = 0; i <= upto && i < points.length; i++) {{
      var q = px(points[i]); if (i === 0) ctx.moveTo(q[0], q[1]); else ctx.lineTo(q[0], q[1]);
    }}
    ctx.stroke();
  }}
  function dot(p, color, r) {{
    var q = px(p); ctx.fillStyle = color; ctx.beginPath();
    ctx.arc(q[0], q[1], r, 0, 2 * Math.PI); ctx.fill();
  }}
  var last = -1;
  function draw() {{
    var actions = viewer.animator.actions, t = 0;
    for (var i = 0; i < actions.length; i++) t = Math.max(t, actions[i].time);
    var n = data.tracks[0].xy.length;
    var k = Math.max(0, Math.min(n - 1, Math.round(t * data.fps)));
    if (k !== last) {{
      last = k;
      ctx.clearRect(0, 0, canvas.width, canvas.height);
      ctx.strokeStyle = "#333"; ctx.strokeRect(0.5, 0.5, canvas.width - 1, canvas.height - 1);
      var o = px(data.principal_point);
      ctx.strokeStyle = "#bbb"; ctx.beginPath(); ctx.moveTo(o[0] - 6, o[1]);
      ctx.lineTo(o[0] + 6, o[1]); ctx.moveTo(o[0], o[1] - 6); ctx.lineTo(o[0], o[1] + 6);
      ctx.stroke();
      data.tracks.forEach(function (tr) {{
        if (tr.path) path(tr.xy, tr.path === "whole" ? n : k, tr.path_color);
      }});
      data.tracks.forEach(function (tr) {{ dot(tr.xy[k], tr.color, tr.r); }});
      label.textContent = "camera image, t = " + (k / data.fps).toFixed(2) + " s";
      window.vservoImageFrame = k;
    }}
    requestAnimationFrame(draw);
  }}
  draw();
}})();
</script>
</body>
</html>
"""

_LEGEND = (
    "<div><b>{title}</b></div>"
    '<div><b style="background:#d62728"></b>target, travelled path, image centroid</div>'
    '<div><b style="background:#2ca02c"></b>desired point and path, image reference</div>'
    '<div><b style="background:#1f77b4"></b>observer estimate (image)</div>'
    '<div><b style="background:#ff7f0e"></b>optical axis</div>'
)


# How each image track is drawn: (dot colour, radius, path: "whole" / "upto" / None, path colour)
_TRACKS = {
    "reference": ("#2ca02c", 5.0, "whole", "rgba(44,160,44,0.45)"),
    "estimate": ("#1f77b4", 3.5, None, None),
    "centroid": ("#d62728", 3.5, "upto", "rgba(214,39,40,0.8)"),
    "goal": ("#2ca02c", 4.0, None, None),
    "point": ("#d62728", 3.0, "upto", "rgba(214,39,40,0.8)"),
}


_LEGEND_POINTS = (
    "<div><b>{title}</b></div>"
    '<div><b style="background:#d62728"></b>target points, their paths and images</div>'
    '<div><b style="background:#2ca02c"></b>goal images</div>'
    '<div><b style="background:#ff7f0e"></b>optical axis, camera path</div>'
)


def _image_panel_data(scene) -> dict:
    """Pixels for the HTML image-plane panel, rounded to 0.01 px (keeps the page small): one
    track per image series, in drawing order (sphere: reference, estimate, centroid; image
    points: goals, then points)."""
    images = scene.frames.image
    order = sorted(images, key=lambda name: (list(_TRACKS).index(name.rstrip("0123456789")), name))
    tracks = []
    for name in order:
        color, radius, path, path_color = _TRACKS[name.rstrip("0123456789")]
        xy = np.round(np.nan_to_num(images[name]), 2).tolist()
        tracks.append({"name": name, "xy": xy, "color": color, "r": radius, "path": path,
                       "path_color": path_color})  # fmt: skip
    return {
        "tracks": tracks,
        "border": scene.border.tolist(),
        "principal_point": [float(v) for v in scene.principal_point],
        "fps": scene.fps,
    }


def replay_html(
    result: Result,
    *,
    fps: float = DEFAULT_FPS,
    scene: Scene | None = None,
    autoplay: bool = True,
    **scene_args,
) -> str:
    """The replay page as a string (see :func:`export_html`)."""
    Visualizer = import_meshcat().Visualizer

    scene = scene or make_replay(result, fps=fps, **scene_args)
    window = RecordingWindow()
    vis = Visualizer(window=window)
    scene.load(vis, about_origin=False)
    vis.set_animation(scene.animation(vis), play=autoplay, repetitions=1)
    encoded = [base64.b64encode(c).decode("ascii") for c in window.commands()]
    title = html_lib.escape(
        f"vservo replay: {result.summary.get('name', scene.robot.name)} "
        f"({float(scene.frames.t[-1]):.1f} s)"
    )
    template = _LEGEND_POINTS if "e_s" in result else _LEGEND
    legend = template.replace("<div><b>{title}</b></div>", f"<div>{title}</div>")
    return _PAGE.format(
        title=title,
        legend=legend,
        viewer_js=_viewer_js(),
        commands=json.dumps(encoded, separators=(",", ":")),
        fps=json.dumps(scene.fps),
        frames=len(scene.frames),
        orbit_target=json.dumps([float(v) for v in scene.orbit_target]),
        image_data=json.dumps(_image_panel_data(scene), separators=(",", ":")),
    )


def export_html(
    result: Result,
    path: str | os.PathLike,
    *,
    fps: float = DEFAULT_FPS,
    autoplay: bool = True,
    **scene_args,
) -> Path:
    """Write a self-contained HTML replay of ``result`` to ``path``; returns the path.

    Parameters
    ----------
    result : Result
        A saved or fresh result; its summary ``config`` rebuilds robot, camera and target
        unless ``robot=``, ``camera=``, ``target=`` are given (see :class:`Scene`); an
        image-point result is replayed by :class:`~vservo.viz.points.PointReplay` (``robot=``,
        ``scene=``).
    fps : float
        Replay frame rate (default 30): the animation holds one key per frame and node.
    autoplay : bool
        Start playing when the page opens (it can be paused and scrubbed anyway).
    scene_args
        Passed to :class:`~vservo.viz.scene.Scene` (``robot``, ``camera``, ``target``,
        ``meshes``).

    Raises
    ------
    vservo.files.FileError
        ``path`` cannot be written (a folder there, a read-only folder, a full disk): one
        line; nothing is left behind and a previous file at ``path`` is unchanged.
    """
    text = replay_html(result, fps=fps, autoplay=autoplay, **scene_args)
    path = Path(path)
    make_folder(path.parent)
    return write_atomic(path, text)
