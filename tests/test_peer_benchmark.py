"""The speed peer (benchmarks/peer_scipy.py) computes the same closed loop as vservo.

A ratio of wall times means something only if both integrate the same system to the same
accuracy: the peer's RMS errors over the last 10 s must equal vservo's to 0.01 px.
"""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

from vservo import load_experiment

PEER = Path(__file__).resolve().parents[1] / "benchmarks" / "peer_scipy.py"


def test_the_peer_and_vservo_agree_on_the_paper_scenario():
    peer = runpy.run_path(str(PEER))["peer_run"]()
    ours = load_experiment().run().summary
    assert peer["rms_exy"] == pytest.approx(ours["rms_exy_window"], abs=0.01)
    assert peer["rms_ea"] == pytest.approx(ours["rms_ea_window"], abs=0.01)
    assert 5000 < peer["rhs_evaluations"] < 10000  # RK23 at 1e-4: measured 7,628
