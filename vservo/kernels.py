"""The compiled kernels of the built-in controllers, camera and reference, or None.

``vservo._kernels`` is a small C extension (``vservo/_kernels.c``, ``vservo/_rigid_body.c``,
``vservo/_mounts.c`` and ``vservo/_point_ibvs.c``, plain C on the Python API: no numpy headers,
no Pinocchio headers) built by ``pip install`` when a C compiler is there.
Each kernel has a Python reference beside it, the specification it is tested against to 1e-9
(``tests/test_kernels.py`` and the controllers' tests): ``IndirectAdaptiveIBVS.compute_reference``,
``DirectMRACIBVS.compute_reference``, ``CalibratedIBVS.compute_reference``,
``Paper3R.tensors_reference``, ``Paper3RDynamics.regressor_reference``,
``SumOfSines.evaluate_reference``, ``FullInertial.regressor`` (Pinocchio's, for the tree kernel
of Slotine-Li), ``View.kinematics_reference``, ``Robot._relative_kinematics_reference``,
``AdaptivePointIBVS._rates_reference``, ``PointIBVS._law_reference``, and
:mod:`vservo.simulation.compiled` against the runner's
Python evaluation. Without the extension, or with the environment variable ``VSERVO_KERNELS=0``,
every built-in runs its Python reference (slower, same results to rounding).

Each kernel has size limits (``vservo/_kernels.h``, :data:`LIMITS`: 64 joints, 256 estimated
parameters, 128 point features, ...); beyond them a caller runs its reference, decided once
when it configures (:func:`fits`). The kernels check every buffer they are given (C-contiguous
float64, or int64 indices) and every size and index they read, and raise on anything else.

When the extension is missing although it could be there — a compiled vservo is installed
beside this one (a python started in a clone imports the source tree's ``vservo/``), or this
is a source tree (``setup.py`` beside it) and a C compiler is on the PATH — importing this
module warns once per process (a :class:`RuntimeWarning`), unless ``VSERVO_KERNELS=0`` turned
the kernels off on purpose. (An installed copy whose build failed does not warn: rebuilding
it would fail again.)
"""

from __future__ import annotations

import importlib.machinery
import os
import shlex
import shutil
import sys
import sysconfig
import warnings
from pathlib import Path
from types import ModuleType

import numpy as np

__all__ = ["LIMITS", "all_finite", "compiled", "fits"]

_PACKAGE = Path(__file__).resolve().parent


def _installed_elsewhere() -> Path | None:
    """A ``vservo`` folder on ``sys.path`` other than this one that holds a compiled
    ``_kernels`` (an installed copy this process does not import), or None."""
    for entry in sys.path:
        folder = Path(entry or ".").resolve() / "vservo"
        if folder == _PACKAGE or not folder.is_dir():
            continue
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            if (folder / f"_kernels{suffix}").is_file():
                return folder
    return None


def _compiler() -> str | None:
    """The C compiler a build would use (``$CC``, else Python's configured one) when it is
    on the PATH, else None."""
    words = shlex.split(os.environ.get("CC") or sysconfig.get_config_var("CC") or "")
    return shutil.which(words[0]) if words else None


def _warn_missing() -> None:
    """Warn that the kernels are missing although they could be there (module docs)."""
    installed = _installed_elsewhere()
    source_tree = (_PACKAGE.parent / "setup.py").is_file()
    compiler = None if installed is not None or not source_tree else _compiler()
    if installed is None and compiler is None:
        return
    why = (
        f"a compiled vservo is installed in {installed}, but this python imports {_PACKAGE}"
        if installed is not None
        else f"a C compiler ({compiler}) is available"
    )
    warnings.warn(
        f"vservo: the compiled kernels are missing from {_PACKAGE}, so every run uses the "
        "Python references (same results, about 20x slower on the paper run); "
        f"{why}. Build them in place with `pip install -e .`, run from outside the clone, "
        "or set VSERVO_KERNELS=0 to choose the references.",
        RuntimeWarning,
        stacklevel=2,
    )


compiled: ModuleType | None
if os.environ.get("VSERVO_KERNELS", "1") == "0":
    compiled = None
else:
    try:
        from vservo import _kernels as compiled
    except ImportError:  # depends on the install
        compiled = None
        _warn_missing()

LIMITS: dict[str, int] = {} if compiled is None else dict(compiled.LIMITS)
"""The kernels' size limits (``vservo/_kernels.h``): ``joints`` and ``parameters`` (the
sphere loops, classical point IBVS, the generic Slotine-Li update), ``tree_joints`` and
``tree_parameters`` (the tree Slotine-Li kernel), ``point_features`` (classical point IBVS),
``stages`` (the embedded Runge-Kutta loop). Empty without the kernels."""


def fits(**sizes: int) -> bool:
    """Whether the kernels are built and every size given is within its limit in
    :data:`LIMITS`, e.g. ``fits(joints=n, parameters=p + q)``: a caller's test, once when it
    configures, for a kernel rather than its numpy reference."""
    return compiled is not None and all(size <= LIMITS[key] for key, size in sizes.items())


_EMPTY = np.zeros(0)


def all_finite(a: np.ndarray, b: np.ndarray = _EMPTY) -> bool:
    """Whether every entry of the arrays ``a`` and ``b`` is finite: one kernel call when the
    kernels are built (≈ 0.3 µs against ≈ 1.2 µs per ``np.isfinite(·).all()``), for the
    checks a run makes at every step or tick."""
    if compiled is None:
        return bool(np.isfinite(a).all() and np.isfinite(b).all())
    f64 = np.ascontiguousarray
    return compiled.all_finite(f64(a, dtype=float), f64(b, dtype=float))
