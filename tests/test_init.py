"""Tests of the public API in vservo/__init__.py."""

from __future__ import annotations

import json
import subprocess
import sys

import vservo


def test_every_public_name_resolves() -> None:
    missing = [name for name in vservo.__all__ if not hasattr(vservo, name)]
    assert missing == []
    assert len(set(vservo.__all__)) == len(vservo.__all__)


def test_import_stays_light() -> None:
    """``import vservo`` pulls in neither Dask, matplotlib nor meshcat (each is lazy)."""
    code = (
        "import json, sys, vservo\n"
        "print(json.dumps([m for m in ('distributed', 'dask', 'matplotlib', 'meshcat') "
        "if m in sys.modules]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    ).stdout
    assert json.loads(out) == []
