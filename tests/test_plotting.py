"""vservo.reports.plotting: the paper's figures plus Ĵ* health, from a result."""

from __future__ import annotations

from pathlib import Path

import pytest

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


def _titles(monkeypatch) -> dict[str, list[tuple[str, str]]]:
    """``{file name: [(title, y label) per axes]}`` of every figure written from now on."""
    import vservo.reports.plotting as plotting

    seen: dict[str, list[tuple[str, str]]] = {}
    save = plotting._save

    def recording(fig, path):
        seen[Path(path).name] = [(ax.get_title(), ax.get_ylabel()) for ax in fig.axes]
        return save(fig, path)

    monkeypatch.setattr(plotting, "_save", recording)
    return seen


def test_figure_legends_promise_only_what_is_drawn(tmp_path: Path, monkeypatch):
    exp = load_experiment()
    exp.duration = 0.5
    result = exp.run()
    assert result.summary["effort_limits"] == [200.0] * 3  # far above the torques
    seen = _titles(monkeypatch)
    plot_paper_figures(result, tmp_path / "a")
    torques = seen["fig4_torques.png"]
    assert torques[0][0] == "Control torques per joint"  # no limit in range, none promised
    # the 6 dynamic parameters, 10 N m next to 0.01 kg m²: each over its true value
    assert torques[-1] == (
        "Dynamic estimates over their true values (dashed: 1, true)",
        r"$\hat a_{d,i} / a_{d,i}$",
    )
    assert seen["fig3_kinematic_estimates.png"][1][0] == "norm and projection bounds (red dotted)"

    result.summary["effort_limits"] = [1.0] * 3  # in range: drawn and said
    params = result.summary["config"]["kinematic_loop"]["params"]
    del params["bounds_perp"], params["bounds_z"]  # a starter without projection bounds
    plot_paper_figures(result, tmp_path / "b")
    assert seen["fig4_torques.png"][0][0].endswith("(red dotted: URDF effort limit)")
    assert [title for title, _ in seen["fig3_kinematic_estimates.png"]][1::2] == ["norm", "norm"]


def test_the_plot_help_names_every_figure_it_writes(capsys):
    from vservo.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "Figs. 1-4 as PNG, and Fig. 5 (Ĵ* health) when the kinematic loop reports it" in text
