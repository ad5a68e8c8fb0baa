"""Where the shipped robots and configs live.

Installed, they are the packages ``vservo.robots`` and ``vservo.configs`` (built from the
top-level ``robots/`` and ``configs/`` folders). When vservo is imported from a source
checkout that was not installed (``python -m vservo.cli`` run from the repository root),
those packages do not exist and the top-level folders are used directly.
"""

from __future__ import annotations

from importlib import resources
from importlib.abc import Traversable
from pathlib import Path

__all__ = ["shipped_folder"]


def shipped_folder(name: str) -> Traversable:
    """The folder of shipped ``"robots"`` or ``"configs"``."""
    try:
        return resources.files(f"vservo.{name}")
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[1] / name
