"""The replay of a result, whatever its target: :func:`make_replay`.

Below the two replays (:class:`~vservo.viz.scene.Scene` for the sphere,
:class:`~vservo.viz.points.PointReplay` for a point target), so neither imports the other's
module to choose.
"""

from __future__ import annotations

from vservo.simulation.results import Result
from vservo.viz.points import PointReplay
from vservo.viz.scene import DEFAULT_FPS, Scene

__all__ = ["make_replay"]


def make_replay(result: Result, fps: float = DEFAULT_FPS, **scene_args) -> Scene | PointReplay:
    """The replay of ``result``: a :class:`~vservo.viz.scene.Scene` (sphere) or a
    :class:`~vservo.viz.points.PointReplay` (a point target: its run records ``e_s``)."""
    if "e_s" in result:
        return PointReplay(result, fps=fps, **scene_args)
    return Scene(result, fps=fps, **scene_args)
