"""The README's generated figures match docs/figures.json, and a fast subset still holds.

``python benchmarks/readme_figures.py`` measures the figures and renders the README's generated
blocks from ``docs/figures.json``. Here: (1) the README's blocks are exactly what the stored
figures render to (no hand edits, no drift between the two); (2) the paper scenario, UR5 and
Panda are re-measured (≈ 5 s) and must agree with the stored figures within 1 % relative
(these are deterministic simulations: another CPU changes them far below that, and
``tests/test_robustness.py`` shows they have margin); the evaluation count within 2 %.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SPEC = importlib.util.spec_from_file_location(
    "readme_figures", ROOT / "benchmarks/readme_figures.py"
)
figures = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(figures)

STORED = json.loads((ROOT / "docs" / "figures.json").read_text())


def test_readme_blocks_are_rendered_from_the_stored_figures():
    text = (ROOT / "README.md").read_text()
    assert figures.render_readme(text, STORED) == text
    for name in figures.BLOCKS:
        assert f"<!-- figures:{name} -->" in text


def test_render_fails_when_a_figure_changes():
    text = (ROOT / "README.md").read_text()
    changed = json.loads(json.dumps(STORED))
    changed["paper"]["adaptive"]["rms_exy"] *= 1.5
    assert figures.render_readme(text, changed) != text


def test_paper_figures_still_hold():
    fresh = figures.measure_paper("adaptive")
    stored = STORED["paper"]["adaptive"]
    for key in ("rms_exy", "rms_ea", "rms_eo", "peak_exy", "peak_tau1"):
        assert fresh[key] == pytest.approx(stored[key], rel=0.01), key
    for key in ("t_peak_exy", "t_peak_tau1"):
        assert fresh[key] == pytest.approx(stored[key], abs=0.011), key  # one record step
    assert fresh["rhs_evaluations"] == pytest.approx(stored["rhs_evaluations"], rel=0.02)


@pytest.mark.parametrize("name", figures.ARMS)
def test_arm_figures_still_hold(name):
    fresh, stored = figures.measure_run(name), STORED["arms"][name]
    assert fresh["stop_reason"] is None and stored["stop_reason"] is None
    for key in ("rms_exy", "rms_ea", "peak_exy", "min_jacobian_ratio", "peak_tau"):
        assert fresh[key] == pytest.approx(stored[key], rel=0.01), key
