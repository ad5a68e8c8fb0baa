"""Summary metrics of a run, one definition each.

All errors are in pixels and computed from the *true* features, not from a controller's
estimates: ``‖e_xy‖ = ‖p_xy − p_xyd‖``, ``e_a = a_c − a_d``; ``e_o`` (observer error) is
included when the kinematic loop reports it. "Window" metrics are RMS values over the last
``window`` seconds (default 10 s); "peak" metrics are maxima over the whole run.

A run **converged** when it reached its final time (no stop reason) and its window RMS errors
are at most :data:`CONVERGED_EXY` px (centroid) and :data:`CONVERGED_EA` px (area).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["CONVERGED_EA", "CONVERGED_EXY", "DEFAULT_WINDOW", "summarize"]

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
    exy = np.linalg.norm(signals["e_xy"], axis=1) if "e_xy" in signals else np.zeros(0)
    ea = signals["e_a"] if "e_a" in signals else np.zeros(0)
    in_window = t >= (t[-1] - window) if t.size else np.zeros(0, bool)
    out: dict[str, Any] = {
        "t_end": float(t[-1]) if t.size else 0.0,
        "window": window,
        "rms_exy_window": _rms(exy[in_window]),
        "rms_ea_window": _rms(ea[in_window]),
        "peak_exy": _peak(exy),
        "peak_ea": _peak(ea),
    }
    if "e_o" in signals:
        eo = np.linalg.norm(signals["e_o"], axis=1)
        out["rms_eo_window"] = _rms(eo[in_window])
        out["peak_eo"] = _peak(eo)
    if "tau" in signals and signals["tau"].size:
        out["peak_tau"] = np.max(np.abs(signals["tau"]), axis=0).tolist()
    if "jacobian_ratio" in signals and signals["jacobian_ratio"].size:
        out["min_jacobian_ratio"] = float(np.min(signals["jacobian_ratio"]))
    out["converged"] = bool(
        stop_reason is None
        and out["rms_exy_window"] <= CONVERGED_EXY
        and out["rms_ea_window"] <= CONVERGED_EA
    )
    return out
