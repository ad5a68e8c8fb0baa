"""Meshcat visualization of results: a live viewer and a self-contained HTML replay.

Needs the ``viz`` extra (``pip install "vservo[viz]"``, i.e. meshcat). Viz reads a
:class:`~vservo.results.Result` (and the experiment config saved in its summary), never the
live simulation loop.

* :class:`Scene` (:mod:`vservo.viz.scene`) — robot, target sphere, camera frustum, paths and
  the image plane of one result;
* :func:`export_html` (:mod:`vservo.viz.html`) — a replay page that opens from disk;
* :func:`play_live` / :class:`LiveServer` (:mod:`vservo.viz.live`) — a loopback meshcat server
  paced to the wall clock.
"""

from vservo.viz.html import export_html, replay_html
from vservo.viz.live import LiveServer, play_live
from vservo.viz.scene import DEFAULT_FPS, Frames, Scene, VizError, sample_frames

__all__ = [
    "DEFAULT_FPS",
    "Frames",
    "LiveServer",
    "Scene",
    "VizError",
    "export_html",
    "play_live",
    "replay_html",
    "sample_frames",
]
