"""Summary metrics of a run, one definition each.

All errors are in pixels and computed from the *true* features, not from a controller's
estimates: ``‖e_xy‖ = ‖p_xy − p_xyd‖``, ``e_a = a_c − a_d``; ``e_o`` (observer error) is
included when the kinematic loop reports it. "Window" metrics are RMS values over the last
``window`` seconds (default 10 s); "peak" metrics are maxima over the whole run.

A run **converged** when it reached its final time (no stop reason) and its window RMS errors
are at most :data:`CONVERGED_EXY` px (centroid) and :data:`CONVERGED_EA` px² (area). With
image points the error is the RMS point error ``‖e_s‖ = sqrt(Σ_i ‖s_i − s_di‖² / N)``
(:func:`point_error`, metrics ``*_es*``), and a run converged when its window RMS is at most
CONVERGED_EXY px.

:func:`run_metrics` is the larger set used by ``vservo compare`` and ``vservo sweep`` (RMS/max
over the window and overall, ITAE, settling time, per-joint torque, control energy, chattering,
Ĵ* conditioning, projection activity, success, wall time); each is defined once, in the comment
block above it. Its ``success`` equals :func:`summarize`'s ``converged``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "CONVERGED_EA",
    "CONVERGED_EXY",
    "DEFAULT_WINDOW",
    "SETTLE_EA",
    "SETTLE_EXY",
    "point_error",
    "run_metrics",
    "summarize",
]

DEFAULT_WINDOW = 10.0
CONVERGED_EXY = 1.0
CONVERGED_EA = 0.5


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _peak(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else float("nan")


def summarize(
    signals: dict[str, np.ndarray], stop_reason: str | None, window: float = DEFAULT_WINDOW
) -> dict[str, Any]:
    """Metrics of a run from its recorded signals (see module docstring)."""
    t = signals["t"]
    in_window = t >= (t[-1] - window) if t.size else np.zeros(0, bool)
    out: dict[str, Any] = {"t_end": float(t[-1]) if t.size else 0.0, "window": window}
    if "e_s" in signals:  # image points: the RMS point error
        es = point_error(signals["e_s"])
        out.update(rms_es_window=_rms(es[in_window]), peak_es=_peak(es))
        converged = out["rms_es_window"] <= CONVERGED_EXY
    else:
        exy = np.linalg.norm(signals["e_xy"], axis=1) if "e_xy" in signals else np.zeros(0)
        ea = signals["e_a"] if "e_a" in signals else np.zeros(0)
        out.update(
            rms_exy_window=_rms(exy[in_window]),
            rms_ea_window=_rms(ea[in_window]),
            peak_exy=_peak(exy),
            peak_ea=_peak(ea),
        )
        converged = out["rms_exy_window"] <= CONVERGED_EXY and out["rms_ea_window"] <= CONVERGED_EA
    if "e_o" in signals:
        eo = np.linalg.norm(signals["e_o"], axis=1)
        out["rms_eo_window"] = _rms(eo[in_window])
        out["peak_eo"] = _peak(eo)
    if "tau" in signals and signals["tau"].size:
        out["peak_tau"] = np.max(np.abs(signals["tau"]), axis=0).tolist()
    if "jacobian_ratio" in signals and signals["jacobian_ratio"].size:
        out["min_jacobian_ratio"] = float(np.min(signals["jacobian_ratio"]))
    out["converged"] = bool(stop_reason is None and converged)
    return out


def point_error(e_s: np.ndarray) -> np.ndarray:
    """Per sample, the RMS image error of the points, ``sqrt(Σ_i ‖e_i‖² / N)`` [px], from the
    recorded ``e_s = s − s_d`` ((samples, 2N): ``[e_u0, e_v0, e_u1, ...]``)."""
    e = _as2d(e_s)
    return np.sqrt(np.sum(e * e, axis=1) / (e.shape[1] // 2)) if e.shape[1] else np.zeros(len(e))


# ---------------------------------------------------------------------------- run metrics
# The comparison / sweep metric set (``vservo compare``, ``vservo sweep``). One definition
# each; all are computed from the recorded samples (uniform ``record_dt`` grid), integrals by
# the trapezoidal rule. ``e_v`` norms are in px, torques in N·m, times in s.
#
# ``rms_<e>`` / ``max_<e>``                  over the whole run, for e = exy (‖e_xy‖), ea (|e_a|)
#                                           and eo (‖e_o‖, when the kinematic loop reports it),
#                                           or es (the RMS point error, image points);
# ``rms_<e>_window`` / ``max_<e>_window``    over the last ``window`` seconds of the record
#                                           (t ≥ t_end − window; t_end = last sample);
# ``itae_exy``, ``itae_ea``                  ITAE ∫ t ‖e_xy‖ dt [px·s²] and ∫ t |e_a| dt [px²·s²];
# ``settling_time``                         the last sample time with ‖e_xy‖ > SETTLE_EXY px or
#                                           |e_a| > SETTLE_EA px² (0 when never; NaN when the
#                                           last sample still violates or the run stopped early);
# ``peak_tau_j<k>``, ``rms_tau_j<k>``         peak |τ_k| and RMS τ_k per joint k = 1..n;
# ``control_energy``                        ∫ ‖τ‖² dt [N²·m²·s];
# ``chattering``                            total variation of τ per second,
#                                           Σ_k Σ_i |τ_k(t_{i+1}) − τ_k(t_i)| / (t_end − t_0)
#                                           [N·m/s]; a lower bound of the true variation at the
#                                           record rate (faster switching aliases);
# ``min_jacobian_ratio``                    min Hadamard ratio of Ĵ* (signal ``jacobian_ratio``);
# ``min_abs_det_jacobian``, ``max_cond_jacobian``  min |det Ĵ*| and max cond Ĵ*, only when
#                                           the kinematic loop records ``jacobian_det`` /
#                                           ``jacobian_cond``;
# ``projection_<name>_active``               fraction of samples with a projection bound active
#                                           (signal ``projection_<name>`` = ±1; 0 = inactive);
# ``success``                               the run reached its final time and its window RMS
#                                           errors are ≤ CONVERGED_EXY / CONVERGED_EA
#                                           (= ``summarize``'s ``converged``);
# ``stop_reason``                           why it ended early (None: reached the final time);
# ``t_end``, ``wall_time``                  last recorded time, and the run's wall time [s].
#
# Samples where e_xy, e_a, e_o or τ is non-finite (the last samples of a diverged run) are left
# out of every metric.

SETTLE_EXY = 1.0
SETTLE_EA = 0.5


def _max(x: np.ndarray) -> float:
    return float(np.max(x)) if x.size else float("nan")


def _trapz(y: np.ndarray, t: np.ndarray) -> float:
    if t.size < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def run_metrics(
    result: Any, window: float | None = None, *, duration: float | None = None
) -> dict[str, Any]:
    """The comparison/sweep metrics of a run (definitions: the comment block above this).

    Parameters
    ----------
    result : Result or dict
        A :class:`~vservo.simulation.results.Result` (its ``summary`` gives the stop reason, the
        wall
        time, the window and the planned duration) or a plain dict of signals (then
        ``stop_reason`` and ``wall_time`` are None).
    window : float, optional
        Window length [s]; default the result's ``summary["window"]``, else DEFAULT_WINDOW.
    duration : float, optional
        The planned final time; default ``summary["duration"]``. A run whose last sample is
        before it (by more than half a sample) is not a success.

    Returns
    -------
    dict
        Flat ``name → float | bool | str | None`` (per-joint values as ``*_j1 .. *_jn``).
    """
    with np.errstate(over="ignore", invalid="ignore"):  # diverging runs: inf is the answer
        return _run_metrics(result, window, duration)


def _run_metrics(result: Any, window: float | None, duration: float | None) -> dict[str, Any]:
    if isinstance(result, dict):
        signals, summary = result, {}
    else:
        signals, summary = result.signals, result.summary
    if window is None:
        window = float(summary.get("window", DEFAULT_WINDOW))
    if duration is None:
        duration = summary.get("duration")
    stop_reason = summary.get("stop_reason")
    t = np.asarray(signals["t"], float)
    finite = np.ones(t.size, bool)
    for name in ("e_xy", "e_a", "e_o", "e_s", "tau"):
        if name in signals and np.size(signals[name]):
            finite &= np.all(np.isfinite(_as2d(signals[name])), axis=1)
    if not finite.all():  # a diverged run's last samples: the metrics use the finite ones
        signals = {k: np.asarray(v)[finite] for k, v in signals.items()}
        t = t[finite]
    out: dict[str, Any] = {"t_end": float(t[-1]) if t.size else 0.0, "window": float(window)}
    in_window = t >= (t[-1] - window - 1e-12) if t.size else np.zeros(0, bool)

    errors: dict[str, np.ndarray] = {}
    if "e_s" in signals:
        errors["es"] = point_error(signals["e_s"])
    if "e_xy" in signals:
        errors["exy"] = np.linalg.norm(_as2d(signals["e_xy"]), axis=1)
    if "e_a" in signals:
        errors["ea"] = np.abs(np.asarray(signals["e_a"], float).reshape(-1))
    if "e_o" in signals:
        errors["eo"] = np.linalg.norm(_as2d(signals["e_o"]), axis=1)
    for name, e in errors.items():
        out[f"rms_{name}"] = _rms(e)
        out[f"max_{name}"] = _max(e)
        out[f"rms_{name}_window"] = _rms(e[in_window])
        out[f"max_{name}_window"] = _max(e[in_window])
    for name in ("exy", "ea", "es"):
        if name in errors:
            out[f"itae_{name}"] = _trapz(t * errors[name], t)

    reached_end = stop_reason is None and (
        duration is None or not t.size or t[-1] >= float(duration) - 1e-9 - 0.5 * _step(t)
    )
    if (("exy" in errors and "ea" in errors) or "es" in errors) and t.size:
        if "es" in errors:
            bad = np.flatnonzero(errors["es"] > SETTLE_EXY)
        else:
            bad = np.flatnonzero((errors["exy"] > SETTLE_EXY) | (errors["ea"] > SETTLE_EA))
        if not bad.size:
            out["settling_time"] = 0.0
        elif bad[-1] == t.size - 1 or not reached_end:
            out["settling_time"] = float("nan")
        else:
            out["settling_time"] = float(t[bad[-1]])

    if "tau" in signals and np.size(signals["tau"]):
        _torque_metrics(out, _as2d(signals["tau"]), t)

    if "jacobian_ratio" in signals and np.size(signals["jacobian_ratio"]):
        out["min_jacobian_ratio"] = float(np.min(signals["jacobian_ratio"]))
    if "jacobian_det" in signals and np.size(signals["jacobian_det"]):
        out["min_abs_det_jacobian"] = float(np.min(np.abs(signals["jacobian_det"])))
    if "jacobian_cond" in signals and np.size(signals["jacobian_cond"]):
        out["max_cond_jacobian"] = float(np.max(signals["jacobian_cond"]))
    for name in sorted(signals):
        if name.startswith("projection_"):
            flags = _as2d(signals[name])
            active = np.any(flags != 0.0, axis=1)
            out[f"{name}_active"] = float(np.mean(active)) if t.size else float("nan")

    if "es" in errors:
        small = out["rms_es_window"] <= CONVERGED_EXY
    else:
        small = (
            out.get("rms_exy_window", float("nan")) <= CONVERGED_EXY
            and out.get("rms_ea_window", float("nan")) <= CONVERGED_EA
        )
    out["success"] = bool(reached_end and small)
    out["stop_reason"] = stop_reason
    wall = summary.get("wall_time")
    out["wall_time"] = float(wall) if wall is not None else None
    return out


def _torque_metrics(out: dict[str, Any], tau: np.ndarray, t: np.ndarray) -> None:
    peak = np.max(np.abs(tau), axis=0)
    rms = np.sqrt(np.mean(tau * tau, axis=0))
    for k in range(tau.shape[1]):
        out[f"peak_tau_j{k + 1}"] = float(peak[k])
        out[f"rms_tau_j{k + 1}"] = float(rms[k])
    out["control_energy"] = _trapz(np.sum(tau * tau, axis=1), t)
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    tv = float(np.sum(np.abs(np.diff(tau, axis=0))))
    out["chattering"] = tv / span if span > 0 else float("nan")


def _as2d(x: Any) -> np.ndarray:
    """A signal as (samples, components)."""
    x = np.asarray(x, float)
    return x if x.ndim == 2 else x.reshape(x.shape[0], -1)


def _step(t: np.ndarray) -> float:
    return float(t[1] - t[0]) if t.size > 1 else 0.0
