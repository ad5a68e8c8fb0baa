"""Issue 3 negative control (kinematic loop, ideal velocity servo): with the camera prior
rotated by 120°, calibrated-but-misaligned IBVS and direct MRAC do not converge, while the
indirect adaptive scheme does (math.md §5-6)."""

from __future__ import annotations

from kinematic_scenarios import BETA, FOCAL, paper_config, run_config

from vservo.experiments.config import load_yaml


def _summary(kind: str, params: dict, duration: float = 20.0) -> dict:
    data = paper_config(kind, params, duration)
    data["simulation"] = {"duration": duration, "integrator": "adaptive", "metrics_window": 5.0}
    return run_config(data).summary


def test_prior_rotated_by_120_degrees():
    paper_params = load_yaml(None)[0]["kinematic_loop"]["params"]  # â⊥(0): φ̂ = 120°
    indirect = _summary("indirect_adaptive_ibvs", paper_params)
    calibrated = _summary(
        "calibrated_ibvs",
        dict(
            focal=[FOCAL, FOCAL],
            rotation=[["x", 180.0], ["z", 120.0]],  # believed R_x(180) R_z(120); true φ = 0
            position=[0.0, 0.0, 1.0],
            beta=BETA,
        ),
    )
    mrac = _summary("direct_mrac_ibvs", dict(focal=FOCAL, beta=BETA, phi0=120.0))
    # the indirect scheme converges (measured: 0.19 px, 0.011 px² over the last 5 s)
    assert indirect["stop_reason"] is None and indirect["converged"]
    assert indirect["rms_exy_window"] < 0.5 and abs(indirect["rms_ea_window"]) < 0.05
    # the others do not (measured: both leave the workspace within 1 s, peaks > 100 px)
    for s in (calibrated, mrac):
        assert not s["converged"]
        assert s["stop_reason"] is not None or s["rms_exy_window"] > 10.0
        assert s["peak_exy"] > 20.0
