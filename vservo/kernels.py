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
"""

from __future__ import annotations

import os
from types import ModuleType

import numpy as np

__all__ = ["all_finite", "compiled"]

compiled: ModuleType | None
try:
    from vservo import _kernels as compiled
except ImportError:  # pragma: no cover - depends on the install
    compiled = None
if os.environ.get("VSERVO_KERNELS", "1") == "0":
    compiled = None


_EMPTY = np.zeros(0)


def all_finite(a: np.ndarray, b: np.ndarray = _EMPTY) -> bool:
    """Whether every entry of the arrays ``a`` and ``b`` is finite: one kernel call when the
    kernels are built (≈ 0.3 µs against ≈ 1.2 µs per ``np.isfinite(·).all()``), for the
    checks a run makes at every step or tick."""
    if compiled is None:
        return bool(np.isfinite(a).all() and np.isfinite(b).all())
    f64 = np.ascontiguousarray
    return compiled.all_finite(f64(a, dtype=float), f64(b, dtype=float))
