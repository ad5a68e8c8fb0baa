"""The damped-inverse safeguard of IndirectAdaptiveIBVS (math.md §6) on a prior the plain law
cannot survive: φ̂(0) = 150° (true 0), kinematic loop with an ideal velocity servo."""

from __future__ import annotations

import numpy as np
from kinematic_scenarios import paper_config, run_config

from vservo.experiments.config import load_yaml


def _rotated_prior(phi_deg: float) -> dict:
    params = load_yaml(None)[0]["kinematic_loop"]["params"]
    ap = np.array(params["a_perp0"])
    r2, r3 = np.hypot(ap[0], ap[2]), np.hypot(ap[1], ap[3])  # β fα l2, β fα l3 of the prior
    c, s = np.cos(np.radians(phi_deg)), np.sin(np.radians(phi_deg))
    return dict(params, a_perp0=[r2 * c, r3 * c, r2 * s, r3 * s])


def _run(params: dict, duration: float, integrator: str = "rk4") -> dict:
    data = paper_config("indirect_adaptive_ibvs", params, duration)
    data["simulation"] = {"duration": duration, "integrator": integrator, "metrics_window": 2.0}
    return run_config(data).summary


def test_damped_inverse_keeps_a_150_degree_prior_bounded_but_does_not_rescue_it():
    """The plain law goes singular from 150°; damping keeps the run going, not converging.

    An earlier version of this test claimed a rescue (0.7 px at 6 s with λ = [5, 5, 20] and
    RK4 at 1 ms). That was integration error on a knife edge: 3 of 5 reruns with q0 and the
    prior perturbed by 1e-6 stopped singular, and an accurate (adaptive) solve of the same ODE
    gives 113 px. With the adaptive integrator the outcome below holds for every perturbation.
    """
    params = _rotated_prior(150.0)
    # Without the safeguard Ĵ* collapses at t ≈ 0.22 s: the adaptive integrator's steps
    # collapse with it (it stops on "step size underflow", 0.1 µs, just before the singular
    # check trips; with RK4 1 ms the run goes on but diverges: 66 px RMS, 515 px peak).
    plain = _run(params, 1.0, "adaptive")
    assert plain["stop_reason"] is not None
    assert "singular" in plain["stop_reason"] or "underflow" in plain["stop_reason"]
    assert 0.15 < plain["t_end"] < 0.3
    damped_params = dict(params, safeguard={"type": "damped", "lambda": [20.0, 30.0, 50.0]})
    damped = _run(damped_params, 6.0, "adaptive")
    assert damped["stop_reason"] is None  # bounded through the singularity
    assert damped["min_jacobian_ratio"] < 1e-3  # Ĵ* did pass near singularity
    assert damped["rms_exy_window"] > 50.0  # ... and stays stuck there: measured 112.5 px
