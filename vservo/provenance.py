"""Where a result was computed: package versions, Python and the CPU, recorded in every summary.

Results of the same config agree to the last bit on one machine, but another CPU (other BLAS
kernels, other rounding) or another Pinocchio release may differ in the last bits, and a
scenario without margin may then end differently. ``summary.json`` therefore records what a
user needs to tell such drift from a bug: :func:`provenance`.
"""

from __future__ import annotations

import functools
import os
import platform
import re
import sys

__all__ = ["provenance"]

_PACKAGES = ("vservo", "pin", "example-robot-data", "numpy", "scipy")


def _installed_versions() -> dict[str, str]:
    """``{normalized name: version}`` read off the ``name-version.dist-info`` folders on
    ``sys.path``, the first on the path winning as for imports (≈ 1 ms, against ≈ 4 ms per
    package through :mod:`importlib.metadata`, which also costs ≈ 15 ms to import)."""
    found: dict[str, str] = {}
    for entry in sys.path:
        try:
            listing = os.scandir(entry or ".")
        except OSError:
            continue
        with listing:
            for item in listing:
                if item.name.endswith(".dist-info"):
                    name, _, version = item.name[: -len(".dist-info")].partition("-")
                    found.setdefault(_normalized(name), version)
    return found


def _normalized(name: str) -> str:
    """A distribution name as PEP 503 compares them (``example_robot_data`` is
    ``example-robot-data``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _version(name: str, installed: dict[str, str]) -> str | None:
    """The installed version of ``name``: from its dist-info folder's name, else (an egg or
    another layout) from :mod:`importlib.metadata`."""
    version = installed.get(_normalized(name))
    if version:
        return version
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    """The CPU's model name (Linux: ``/proc/cpuinfo``), else what :mod:`platform` knows."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


@functools.cache
def _static() -> dict[str, object]:
    installed = _installed_versions()
    versions = {name: _version(name, installed) for name in _PACKAGES}
    versions["python"] = platform.python_version()
    return {
        "versions": versions,
        "python_implementation": sys.implementation.name,
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
    }


def provenance() -> dict[str, object]:
    """Versions of vservo, pin, example-robot-data, numpy, scipy and Python, and the CPU.

    ``openblas_coretype`` is the ``OPENBLAS_CORETYPE`` environment variable when set (it selects
    the BLAS kernels, and so the last bits of some results).
    """
    out = dict(_static())
    out["versions"] = dict(out["versions"])  # a caller may change its copy
    coretype = os.environ.get("OPENBLAS_CORETYPE")
    if coretype:
        out["openblas_coretype"] = coretype
    return out
