"""vservo.reports.plotting: the paper's figures plus Ĵ* health, from a result."""

from __future__ import annotations

from pathlib import Path

from vservo import load_experiment
from vservo.reports.plotting import _bounds, _kinematic_units, plot_paper_figures


def test_figures_of_a_paper_run(tmp_path: Path):
    exp = load_experiment()
    exp.duration = 1.0
    result = exp.run()
    names = [p.name for p in plot_paper_figures(result, tmp_path)]
    assert names == [
        "fig1_image_plane.png",
        "fig2_errors.png",
        "fig3_kinematic_estimates.png",
        "fig4_torques.png",
        "fig5_jacobian_health.png",
    ]
    assert all((tmp_path / n).read_bytes()[:4] == b"\x89PNG" for n in names)
    assert _kinematic_units(result) == ("1", "1/px")  # paper_3r: β fα l and β l
    assert _bounds(result, "a_perp") == [2.0, 28.28]
    del result.signals["jacobian_ratio"]  # a loop that does not report Ĵ* health
    assert len(plot_paper_figures(result, tmp_path / "b")) == 4


def test_figures_of_an_image_point_run(tmp_path: Path):
    exp = load_experiment("ur5_eye_to_hand_points.yaml")
    exp.duration = 0.5
    names = [p.name for p in plot_paper_figures(exp.run(), tmp_path)]
    assert names == ["fig1_image_plane.png", "fig2_errors.png", "fig4_torques.png"]
    assert all((tmp_path / n).read_bytes()[:4] == b"\x89PNG" for n in names)
