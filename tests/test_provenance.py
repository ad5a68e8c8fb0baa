"""vservo.experiments.provenance: what a summary records of the machine and the versions."""

from __future__ import annotations

import platform
from importlib import metadata

from vservo.experiments.provenance import provenance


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
