"""ODE integrators for the closed loop ``ẋ = f(t, x)``.

* :class:`RK4` — classical fixed-step Runge-Kutta (4 evaluations per step).
* :class:`EmbeddedRK` — explicit embedded Runge-Kutta with error control: Dormand-Prince
  5(4) (``"dopri5"``, default) or Bogacki-Shampine 3(2) (``"bs23"``), both FSAL, with a PI step
  controller (Hairer, Nørsett & Wanner, *Solving ODEs I*, §II.4) and error norm

      err = sqrt(mean((e_i / (atol + rtol · max(|x0_i|, |x1_i|)))²)),   accept if err ≤ 1.

Both sample the solution at requested output times by cubic Hermite interpolation between
accepted steps (exact at step ends), so recording never shortens a step; both call
``on_step(t, x)`` after each accepted step (the runner checks stop conditions there; raising
:class:`~vservo.controllers.base.StopSimulation` ends integration).

**Step-size collapse.** A stiff closed loop (a light wrist with a gain copied from a heavy
arm) does not stop an adaptive run: it makes it crawl (the SO-101 with K_D ≥ 0.5: 452,804
evaluations for 20 s). :class:`EmbeddedRK` counts accepted steps; at every
:data:`COLLAPSE_BLOCK`-th it compares the time those steps covered with
:data:`COLLAPSE_STEP`, and once per :meth:`~EmbeddedRK.integrate` call, when their mean is
below it, it warns (:class:`StepSizeWarning`) with its
:attr:`~EmbeddedRK.stiffness_hint`'s text (the runner's CLI names the fastest mode of the
dynamic loop there: :func:`vservo.experiments.stability.stiffness_hint`).
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vservo.errors import StopSimulation
from vservo.kernels import compiled as kernels
from vservo.plugins import Registry

__all__ = [
    "COLLAPSE_BLOCK",
    "COLLAPSE_STEP",
    "INTEGRATORS",
    "RK4",
    "EmbeddedRK",
    "IntegrationStats",
    "Integrator",
    "StepSizeWarning",
    "make_integrator",
]

COLLAPSE_BLOCK = 1000
"""Accepted steps between two checks of the adaptive step size."""
COLLAPSE_STEP = 1e-3  # s
"""An adaptive run warns when its steps average less than this over a block: dopri5 then
takes more than 6,000 evaluations per simulated second (a starter of ``vservo init`` takes
≤ 1,500; the shipped scenes' blocks all average more)."""


class StepSizeWarning(RuntimeWarning):
    """The adaptive step size has collapsed: the closed loop is stiff."""


RHS = Callable[[float, np.ndarray], np.ndarray]
Callback = Callable[[float, np.ndarray], None]


@dataclass
class IntegrationStats:
    """Counters filled while integrating (kept when a run stops early)."""

    steps: int = 0
    rejected: int = 0
    evaluations: int = 0


def _as_float64(value) -> np.ndarray:
    return np.ascontiguousarray(value, dtype=float)


def _hermite(t0, x0, f0, t1, x1, f1, t):
    """Cubic Hermite interpolant of a step at time t in [t0, t1]."""
    h = t1 - t0
    s = (t - t0) / h
    s2, s3 = s * s, s * s * s
    return (
        (2 * s3 - 3 * s2 + 1) * x0
        + (s3 - 2 * s2 + s) * h * f0
        + (-2 * s3 + 3 * s2) * x1
        + (s3 - s2) * h * f1
    )


class Integrator(ABC):
    """Integrates ``f`` from ``t0`` to ``t_end``, sampling at ``sample_times``."""

    name: str = ""

    @abstractmethod
    def integrate(
        self,
        f: RHS,
        t0: float,
        x0: np.ndarray,
        t_end: float,
        sample_times: np.ndarray,
        on_sample: Callback,
        on_step: Callback,
        stats: IntegrationStats,
    ) -> None:
        """Integrate; ``on_sample(t, x)`` for each sample time reached, in order."""

    def describe(self) -> str:
        return self.name

    @staticmethod
    def _emit(samples, k, t0, x0, f0, t1, x1, f1, on_sample) -> int:
        """Sample every output time in (t0, t1]; return the next sample index."""
        while k < len(samples) and samples[k] <= t1 * (1 + 1e-14):
            t = samples[k]
            on_sample(t, x1 if t >= t1 else _hermite(t0, x0, f0, t1, x1, f1, t))
            k += 1
        return k


class RK4(Integrator):
    """Classical 4th-order Runge-Kutta with a fixed step ``dt`` [s]."""

    name = "rk4"

    def __init__(self, dt: float) -> None:
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be > 0, got {dt}")
        self.dt = float(dt)

    def describe(self) -> str:
        return f"rk4 (dt = {self.dt * 1e3:g} ms)"

    def integrate(self, f, t0, x0, t_end, sample_times, on_sample, on_step, stats) -> None:
        n_steps = max(1, round((t_end - t0) / self.dt))
        h = (t_end - t0) / n_steps
        x, t = x0, t0
        k = 0
        while k < len(sample_times) and sample_times[k] <= t0:
            on_sample(sample_times[k], x0)
            k += 1
        k1 = f(t, x)
        stats.evaluations += 1
        for i in range(n_steps):
            k2 = f(t + 0.5 * h, x + (0.5 * h) * k1)
            k3 = f(t + 0.5 * h, x + (0.5 * h) * k2)
            k4 = f(t + h, x + h * k3)
            x1 = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
            t1 = t0 + (i + 1) * h
            stats.evaluations += 3
            stats.steps += 1
            on_step(t1, x1)
            f1 = f(t1, x1)
            stats.evaluations += 1
            k = self._emit(sample_times, k, t, x, k1, t1, x1, f1, on_sample)
            t, x, k1 = t1, x1, f1


@dataclass(frozen=True)
class _Tableau:
    c: np.ndarray
    a: list[np.ndarray]  # row i: coefficients of k_0..k_{i-1} for stage i
    b: np.ndarray  # solution weights (higher order), FSAL: equals the last row of a
    e: np.ndarray  # b - b_hat (error weights)
    order: int  # order of the error estimator + 1 (for the step-size exponent)

    @property
    def a_square(self) -> np.ndarray:
        """``a`` as the strictly lower-triangular s × s matrix (the compiled loop's form)."""
        out = np.zeros((len(self.c), len(self.c)))
        for i, row in enumerate(self.a):
            out[i, : len(row)] = row
        return out


_DOPRI5 = _Tableau(
    c=np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1, 1]),
    a=[
        np.array([]),
        np.array([1 / 5]),
        np.array([3 / 40, 9 / 40]),
        np.array([44 / 45, -56 / 15, 32 / 9]),
        np.array([19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]),
        np.array([9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]),
        np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]),
    ],
    b=np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0]),
    e=np.array([71 / 57600, 0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40]),
    order=5,
)

_BS23 = _Tableau(
    c=np.array([0, 1 / 2, 3 / 4, 1]),
    a=[np.array([]), np.array([1 / 2]), np.array([0, 3 / 4]), np.array([2 / 9, 1 / 3, 4 / 9])],
    b=np.array([2 / 9, 1 / 3, 4 / 9, 0]),
    e=np.array([2 / 9 - 7 / 24, 1 / 3 - 1 / 4, 4 / 9 - 1 / 3, -1 / 8]),
    order=3,
)

_TABLEAUS = {"dopri5": _DOPRI5, "bs23": _BS23}
_UNDERFLOW, _NON_FINITE = 1, 2  # why an accepted-step loop stopped before t_end


class EmbeddedRK(Integrator):
    """Adaptive explicit Runge-Kutta with error control.

    Parameters
    ----------
    method : {"dopri5", "bs23"}
    rtol, atol : float
        Relative and absolute tolerances of the error norm (module docstring). The defaults
        (1e-5, 1e-8) track the paper scenario within 1e-4 px of RK4 at 0.25 ms after the
        first second; its step count is then bounded by stability (the σ dynamics of the
        light outer link have a time constant of a few ms), not by accuracy.
    h0 : float, optional
        First step [s]; default chosen from the derivative (Hairer's starting-step rule).
    h_max : float, optional
        Largest step [s]; default ``t_end − t0``.
    h_min : float
        Smallest step [s]: reaching it stops the run ("step size underflow"). The default
        0.1 µs is 2000× below the smallest step of the paper scenario (0.19 ms) and stops a
        diverging stiff run in seconds instead of grinding on with nanosecond steps.

    Attributes
    ----------
    stiffness_hint : callable or None
        ``() -> str | None``, asked once when the steps collapse (module docs): what makes the
        loop stiff and what to do, appended to the :class:`StepSizeWarning`.
    """

    name = "adaptive"

    def __init__(
        self,
        method: str = "dopri5",
        rtol: float = 1e-5,
        atol: float = 1e-8,
        h0: float | None = None,
        h_max: float | None = None,
        h_min: float = 1e-7,
    ) -> None:
        if method not in _TABLEAUS:
            raise ValueError(f"unknown method {method!r}; valid: {', '.join(_TABLEAUS)}")
        for name, val in (("rtol", rtol), ("atol", atol)):
            if not (np.isfinite(val) and val > 0.0):
                raise ValueError(f"{name} must be > 0, got {val}")
        self.method = method
        self.rtol, self.atol = float(rtol), float(atol)
        self.h0, self.h_max, self.h_min = h0, h_max, float(h_min)
        self._tab = _TABLEAUS[method]
        self._a_square = self._tab.a_square  # once: the sampled clock integrates every tick
        self.stiffness_hint: Callable[[], str | None] | None = None

    def describe(self) -> str:
        return f"adaptive {self.method} (rtol = {self.rtol:g}, atol = {self.atol:g})"

    def _norm(self, e, x0, x1) -> float:
        scale = self.atol + self.rtol * np.maximum(np.abs(x0), np.abs(x1))
        return float(np.sqrt(np.mean((e / scale) ** 2)))

    def _initial_step(self, f, t0, x0, f0, span, stats) -> float:
        """Hairer's starting step. The RMS norms are ``sqrt(sum(z²) / n)``: numpy's mean to the
        bit (the same reduction, divided by the count) without its Python-level cost, which
        matters because the sampled-data clock restarts the integrator at every event."""
        scale = self.atol + self.rtol * np.abs(x0)
        n = x0.size

        def rms(y: np.ndarray) -> float:
            z = y / scale
            return math.sqrt(float(np.add.reduce(z * z)) / n)

        d0, d1 = rms(x0), rms(f0)
        h = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
        h = min(h, span)
        f1 = f(t0 + h, x0 + h * f0)
        stats.evaluations += 1
        d2 = rms(f1 - f0) / h
        big = max(d1, d2)
        h1 = max(1e-6, h * 1e-3) if big <= 1e-15 else (0.01 / big) ** (1.0 / self._tab.order)
        return min(100 * h, h1, span)

    def integrate(self, f, t0, x0, t_end, sample_times, on_sample, on_step, stats) -> None:
        n_stages = len(self._tab.c)
        span = t_end - t0
        h_max = span if self.h_max is None else min(self.h_max, span)
        t, x = t0, x0
        k = 0
        while k < len(sample_times) and sample_times[k] <= t0:
            on_sample(sample_times[k], x0)
            k += 1
        K = np.empty((n_stages, x0.size))
        K[0] = f(t, x)
        stats.evaluations += 1
        h = self.h0 or self._initial_step(f, t, x, K[0], span, stats)
        h = min(h, h_max)
        on_step = self._watch_steps(on_step, t0, span)
        if kernels is None:
            t, h, status = self._loop_reference(
                f, t, x, K, t_end, sample_times, k, on_sample, on_step, stats, h, h_max
            )
        else:
            t, h, status = self._loop_compiled(
                f, t, x, K, t_end, sample_times, k, on_sample, on_step, stats, h, h_max
            )
        if status == _NON_FINITE:
            raise StopSimulation(f"non-finite derivative at t = {t:.4f} s")
        if status == _UNDERFLOW:
            raise StopSimulation(f"step size underflow (h = {h:.1e} s) at t = {t:.4f} s")

    def _watch_steps(self, on_step: Callback, t0: float, span: float) -> Callback:
        """``on_step`` with a step counter that warns once when the steps collapse (module
        docs): one increment per accepted step, a comparison every :data:`COLLAPSE_BLOCK`."""
        block_start = [t0]
        count = [0]

        def watched(t: float, x: np.ndarray) -> None:
            count[0] += 1
            if count[0] % COLLAPSE_BLOCK == 0 and block_start[0] is not None:
                covered = t - block_start[0]
                block_start[0] = t
                if covered < COLLAPSE_STEP * COLLAPSE_BLOCK:
                    block_start[0] = None  # once per run
                    self._warn_collapse(t, covered / COLLAPSE_BLOCK, span)
            on_step(t, x)

        return watched

    def _warn_collapse(self, t: float, h_mean: float, span: float) -> None:
        hint = self.stiffness_hint() if self.stiffness_hint is not None else None
        warnings.warn(
            f"the adaptive step size has collapsed to a mean {h_mean:.2g} s over the last "
            f"{COLLAPSE_BLOCK} steps (t = {t:.3g} s): at that pace the {span:g} s run takes "
            f"≈ {(len(self._tab.c) - 1) * span / h_mean:,.0f} evaluations; the closed loop is stiff"
            + (f": {hint}" if hint else ""),
            StepSizeWarning,
            stacklevel=2,
        )

    def _loop_compiled(self, f, t, x, K, t_end, samples, k, on_sample, on_step, stats, h, h_max):
        """:meth:`_loop_reference` in C (``_kernels.erk_integrate``): the same steps, to
        rounding, without numpy's per-call cost on every stage (≈ 30 µs per step)."""
        tab = self._tab
        counts = np.zeros(3)  # steps, rejected, evaluations: kept if a callback raises
        try:
            status, t, h = kernels.erk_integrate(
                f,
                on_sample,
                on_step,
                np.empty,
                _as_float64,
                float(t),
                np.ascontiguousarray(x, dtype=float),
                np.ascontiguousarray(K[0]),
                float(t_end),
                np.ascontiguousarray(samples, dtype=float),
                k,
                tab.c,
                self._a_square,
                tab.b,
                tab.e,
                tab.order,
                self.rtol,
                self.atol,
                float(h),
                float(h_max),
                self.h_min,
                counts,
            )
        finally:
            stats.steps += int(counts[0])
            stats.rejected += int(counts[1])
            stats.evaluations += int(counts[2])
        return t, h, status

    def _loop_reference(self, f, t, x, K, t_end, samples, k, on_sample, on_step, stats, h, h_max):
        """The accepted-step loop from ``(t, x)`` with ``K[0] = f(t, x)`` and a first step
        ``h``: ``(t, h, status)`` where it ends (status 0 at ``t_end``, else why it stopped).
        The specification of :meth:`_loop_compiled`."""
        tab = self._tab
        n_stages = len(tab.c)
        alpha = 0.7 / tab.order
        beta = 0.4 / tab.order
        err_prev = 1e-4
        rejected_last = False
        while t < t_end:
            last = t + h >= t_end * (1 - 1e-15) - 1e-15
            if last:
                h = t_end - t
            for i in range(1, n_stages):
                K[i] = f(t + tab.c[i] * h, x + h * (tab.a[i] @ K[:i]))
                stats.evaluations += 1
            x1 = x + h * (tab.b @ K)
            err = self._norm(h * (tab.e @ K), x, x1)
            if not np.isfinite(err):
                if not np.all(np.isfinite(K)):
                    return t, h, _NON_FINITE
                err = 1e3
            if err <= 1.0:
                t1 = t_end if last else t + h
                stats.steps += 1
                on_step(t1, x1)
                # FSAL: the last stage was evaluated at (t + h, x1).
                f1 = K[n_stages - 1].copy()
                k = self._emit(samples, k, t, x, K[0], t1, x1, f1, on_sample)
                t, x = t1, x1
                K[0] = f1
                fac = 0.9 * err**-alpha * err_prev**beta if err > 0 else 5.0
                fac = min(5.0, max(0.2, fac))
                if rejected_last:
                    fac = min(fac, 1.0)
                h = min(h * fac, h_max)
                err_prev = max(err, 1e-4)
                rejected_last = False
            else:
                stats.rejected += 1
                h *= max(0.2, 0.9 * err ** (-1.0 / tab.order))
                rejected_last = True
            if h < self.h_min and t < t_end:
                return t, h, _UNDERFLOW
        return t, h, 0


INTEGRATORS: Registry[Integrator] = Registry("integrator", Integrator, "vservo.integrators")
"""The integrators by name (:mod:`vservo.plugins`): ``rk4``, ``adaptive``, plugins."""
INTEGRATORS.register("rk4", RK4)
INTEGRATORS.register("adaptive", EmbeddedRK)


def make_integrator(name: str, **options) -> Integrator:
    """``"rk4"`` (option ``dt``), ``"adaptive"`` (options of :class:`EmbeddedRK`), or a
    plugin's name or ``module:Class`` with its own options."""
    return INTEGRATORS.build({"type": name, **options})
