"""Reference feature trajectories with two derivatives: ``p_d(t) = [x_d, y_d, a_d]`` of the
sphere (:class:`SumOfSines`), or a set-point of any features (:class:`ConstantFeatures`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vservo.kernels import compiled as kernels

__all__ = ["ConstantFeatures", "ReferenceError", "SumOfSines"]


class ReferenceError(ValueError):
    """A reference trajectory specification is invalid."""


@dataclass(frozen=True)
class SumOfSines:
    """``p_d(t) = offset + Σ_k A_k ∘ sin(ω_k t + φ_k)``, element-wise per feature.

    The paper's reference (Section 4) is two terms for the centroid and one for the area.
    A reference with no terms is a constant set-point.

    Parameters
    ----------
    offset : (3,) [px, px, px]
    amplitude, omega, phase : (m, 3)
        Per term and feature: amplitude [px], angular frequency [rad/s], phase [rad].

    The arrays are kept as read-only C-contiguous float64 copies: the compiled kernel and the
    compiled right-hand side bind them (and the terms array built from them) by reference.
    """

    offset: np.ndarray
    amplitude: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    omega: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    phase: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self) -> None:
        offset = np.array(self.offset, dtype=float)  # a copy: contiguous, ours to freeze
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise ReferenceError(f"offset must be 3 finite numbers, got {self.offset!r}")
        if offset[2] <= 0.0:
            raise ReferenceError(f"reference area offset must be > 0 px, got {offset[2]}")
        arrays = []
        for name in ("amplitude", "omega", "phase"):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.ndim == 1 and arr.size == 3:
                arr = arr[None, :]
            if arr.ndim != 2 or arr.shape[1] != 3:
                raise ReferenceError(f"{name} needs one row of 3 numbers per term, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ReferenceError(f"{name} must be finite")
            arrays.append(arr)
        if len({a.shape for a in arrays}) != 1:
            raise ReferenceError("amplitude, omega and phase need one row of 3 per term")
        amp, omega, phase = arrays
        for arr in (offset, *arrays):
            arr.setflags(write=False)
        if offset[2] - np.abs(amp[:, 2]).sum() <= 0.0:
            raise ReferenceError("the reference area must stay positive: offset > Σ|amplitude|")
        object.__setattr__(self, "offset", offset)
        object.__setattr__(self, "amplitude", amp)
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "phase", phase)
        # The hot path loops over the non-zero (feature, A, ω, φ) terms in Python floats:
        # cheaper than numpy for the few terms a reference has.
        terms = tuple(
            (j, float(amp[k, j]), float(omega[k, j]), float(phase[k, j]))
            for k in range(amp.shape[0])
            for j in range(3)
            if amp[k, j] != 0.0
        )
        object.__setattr__(self, "_terms", terms)
        object.__setattr__(self, "_offset", tuple(offset.tolist()))
        terms_array = np.array(terms, float).reshape(-1, 4)  # what the kernels read
        terms_array.setflags(write=False)
        object.__setattr__(self, "_terms_array", terms_array)

    def __setstate__(self, state: dict) -> None:
        """Unpickled (a sweep's worker) or deep-copied: the arrays read-only again (numpy
        restores them writable)."""
        self.__dict__.update(state)
        for name in ("offset", "amplitude", "omega", "phase", "_terms_array"):
            state[name].setflags(write=False)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(p_d, ṗ_d, p̈_d)`` at time ``t`` [s] (the compiled kernel when it is built, else
        :meth:`evaluate_reference`)."""
        if kernels is None:
            return self.evaluate_reference(t)
        out = np.empty(9)
        kernels.sum_of_sines(float(t), self._terms_array, self.offset, out)
        return out[:3], out[3:6], out[6:]

    def evaluate_reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(p_d, ṗ_d, p̈_d)`` in Python floats (the kernel's specification)."""
        p = list(self._offset)
        dp = [0.0, 0.0, 0.0]
        ddp = [0.0, 0.0, 0.0]
        for j, amp, omega, phase in self._terms:
            arg = omega * t + phase
            s = amp * math.sin(arg)
            p[j] += s
            dp[j] += amp * omega * math.cos(arg)
            ddp[j] -= omega * omega * s
        return np.array(p), np.array(dp), np.array(ddp)


@dataclass(frozen=True, eq=False)
class ConstantFeatures:
    """A set-point in feature space: ``s_d(t) = s*``, ``ṡ_d = s̈_d = 0`` (regulation, the
    classical visual-servoing task; e.g. ``s*`` = the image seen at a desired pose).

    Parameters
    ----------
    features : (m,) array_like
        ``s*`` [px] (any number of features).
    """

    features: np.ndarray

    def __post_init__(self) -> None:
        s = np.array(self.features, dtype=float).reshape(-1)
        if s.size == 0 or not np.all(np.isfinite(s)):
            raise ReferenceError(
                f"set-point features must be finite numbers, got {self.features!r}"
            )
        s.setflags(write=False)
        object.__setattr__(self, "features", s)
        object.__setattr__(self, "_zero", np.zeros(s.size))

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s*, 0, 0)`` at any time ``t`` [s]."""
        return self.features, self._zero, self._zero
