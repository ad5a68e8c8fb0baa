"""vservo.provenance: what a summary records of the machine and the versions."""

from __future__ import annotations

import platform
from importlib import metadata

from vservo.provenance import provenance


def test_versions_and_cpu():
    prov = provenance()
    assert prov["versions"]["pin"] == metadata.version("pin")
    assert prov["versions"]["numpy"] == metadata.version("numpy")
    assert prov["versions"]["python"] == platform.python_version()
    assert isinstance(prov["cpu"], str) and prov["cpu"]
    prov["versions"]["numpy"] = "changed"  # a caller's copy
    assert provenance()["versions"]["numpy"] == metadata.version("numpy")


def test_openblas_coretype_is_recorded_when_set(monkeypatch):
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Haswell")
    assert provenance()["openblas_coretype"] == "Haswell"
    monkeypatch.delenv("OPENBLAS_CORETYPE")
    assert "openblas_coretype" not in provenance()


def test_every_recorded_version_is_what_importlib_metadata_reads():
    """The versions come from the dist-info folders' names (fast), not importlib.metadata."""
    from vservo.provenance import _PACKAGES

    for name in _PACKAGES:
        try:
            expected = metadata.version(name)
        except metadata.PackageNotFoundError:
            expected = None
        assert provenance()["versions"][name] == expected, name


def test_a_package_without_a_dist_info_folder_falls_back_to_importlib_metadata():
    from vservo.provenance import _version

    assert _version("numpy", {}) == metadata.version("numpy")
    assert _version("no-such-package-here", {}) is None
    assert _version("Example_Robot.Data", {"example-robot-data": "9.9"}) == "9.9"
