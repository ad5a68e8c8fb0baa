"""Meshcat visualization of results: a live viewer and a self-contained HTML replay.

Needs the ``viz`` extra (``pip install "vservo[viz]"``, i.e. meshcat). Viz reads a
:class:`~vservo.simulation.results.Result` (and the experiment config saved in its summary), never
the
live simulation loop.

* :class:`Scene` (:mod:`vservo.viz.scene`) — robot, target sphere, camera frustum, paths and
  the image plane of one result; :class:`PointReplay` (:mod:`vservo.viz.points`) — the same for
  an image-point run, with a camera that may ride the arm; :func:`make_replay` picks one;
* :func:`export_html` (:mod:`vservo.viz.html`) — a replay page that opens from disk;
* :func:`play_live` / :class:`LiveServer` (:mod:`vservo.viz.live`) — a loopback meshcat server
  paced to the wall clock.
"""

from vservo.viz.html import export_html, replay_html
from vservo.viz.live import LiveServer, play_live
from vservo.viz.points import PointReplay
from vservo.viz.replay import make_replay
from vservo.viz.scene import DEFAULT_FPS, Frames, Scene, VizError, sample_frames

__all__ = [
    "DEFAULT_FPS",
    "Frames",
    "LiveServer",
    "PointReplay",
    "Scene",
    "VizError",
    "export_html",
    "make_replay",
    "play_live",
    "replay_html",
    "sample_frames",
]
