"""vservo.reports.overview: an experiment's start, reported without running it."""

from __future__ import annotations

import copy

from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.reports.overview import overview


def test_paper_overview_names_features_priors_and_truth():
    data, label = load_yaml("paper_3r.yaml")
    text = overview(experiment_from_dict(data, label))
    assert "initial features: x = 213.93 px, y = 0.00 px, a = 100.00 px² (in view" in text
    assert "estimated Ĵ*(0): Hadamard ratio" in text
    assert "nominal mass-matrix diagonal at q0" in text
    # the paper's prior and the truth, in the paper's named basis
    row = next(line for line in text.splitlines() if "beta*fa*l2*cos(phi)" in line)
    assert row.split()[1:] == ["-5.67", "15.1272"]
    row = next(line for line in text.splitlines() if "g*(m2*lc2+m3*l2)" in line)
    assert row.split()[1:] == ["10.36", "9.92772"]


def test_a_singular_initial_estimate_is_reported_not_raised():
    data, label = load_yaml("paper_3r.yaml")
    data = copy.deepcopy(data)
    data["kinematic_loop"]["params"]["a_perp0"] = [0.0, 0.0, 0.0, 0.0]  # Ĵ⊥ = 0
    text = overview(experiment_from_dict(data, label))
    assert "the cascade cannot start: estimated feature Jacobian singular" in text
