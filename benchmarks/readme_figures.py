"""Regenerate the README's result figures from the shipped configs, in one command.

    python benchmarks/readme_figures.py            # ≈ 1 min: measure, write docs/figures.json
                                                   # and the README's generated blocks
    python benchmarks/readme_figures.py --check    # no runs: README blocks == docs/figures.json?
    python benchmarks/readme_figures.py --slow     # also print the realism and sweep tables
                                                   # (benchmarks/realism_*.py, sweep_figures.py;
                                                   # tens of minutes) and `vservo bench --quick`

Each generated block of README.md sits between ``<!-- figures:NAME -->`` and
``<!-- /figures:NAME -->`` and is rendered from ``docs/figures.json`` only, so the two cannot
drift apart; ``tests/test_readme_figures.py`` checks that, and re-measures a fast subset
(the paper scenario, UR5, Panda) against the stored figures within stated bands. Every figure
says its setup in the block (config, integrator, window). Figures are the same on any machine
to far better than their printed digits (``tests/test_robustness.py``).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from vservo.experiments.compare import load_comparison, run_variant
from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict
from vservo.provenance import provenance
from vservo.simulation.integrators import make_integrator

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
FIGURES = ROOT / "docs" / "figures.json"

ARMS = ("ur5_camera_only.yaml", "panda_camera_only.yaml")
BASELINES = (
    ("paper_3r.yaml", "indirect adaptive (the paper's 120° prior)"),
    ("paper_3r_calibrated.yaml", "calibrated IBVS (true camera)"),
    ("paper_3r_direct_mrac.yaml", "direct MRAC (30° prior, fα −14 %, β −20 %)"),
    ("paper_3r_vs.yaml", "variable structure (30° prior, fα −14 %, β −20 %)"),
)


# ------------------------------------------------------------------------------ measuring
def _experiment(name: str, integrator: str | None = None):
    data, label = load_yaml(name)
    exp = experiment_from_dict(data, label)
    if integrator == "rk4":
        exp.integrator = make_integrator("rk4", dt=1e-3)
    return exp


def _peak(result, signal: str, column: int | None = None) -> tuple[float, float]:
    values = np.abs(result[signal] if column is None else result[signal][:, column])
    if values.ndim > 1:
        values = np.linalg.norm(result[signal], axis=1)
    k = int(np.argmax(values))
    return float(values[k]), float(result.t[k])


def measure_paper(integrator: str) -> dict[str, Any]:
    """The paper scenario (configs/paper_3r.yaml) with RK4 1 ms or the shipped adaptive."""
    exp = _experiment("paper_3r.yaml", integrator)
    result = exp.run()
    s = result.summary
    peak_exy, t_exy = _peak(result, "e_xy")
    peak_tau1, t_tau1 = _peak(result, "tau", 0)
    return {
        "integrator": s["integrator"],
        "rms_exy": s["rms_exy_window"],
        "rms_ea": s["rms_ea_window"],
        "rms_eo": s["rms_eo_window"],
        "peak_exy": peak_exy,
        "t_peak_exy": t_exy,
        "peak_tau1": peak_tau1,
        "t_peak_tau1": t_tau1,
        "rhs_evaluations": s["rhs_evaluations"],
        "wall_time": s["wall_time"],
    }


def measure_run(name: str) -> dict[str, Any]:
    """A shipped experiment as it ships: window RMS errors, Ĵ* health, torque vs limits."""
    exp = _experiment(name)
    result = exp.run()
    s = result.summary
    effort = np.asarray(exp.plant.model.effortLimit, float)
    peak = np.asarray(s["peak_tau"], float)
    limited = effort > 0
    return {
        "integrator": s["integrator"],
        "duration": exp.duration,
        "window": exp.window,
        "stop_reason": s["stop_reason"],
        "rms_exy": s["rms_exy_window"],
        "rms_ea": s["rms_ea_window"],
        "peak_exy": s["peak_exy"],
        "min_jacobian_ratio": s.get("min_jacobian_ratio"),
        "peak_tau": float(peak.max()),
        "peak_tau_over_effort": float((peak[limited] / effort[limited]).max())
        if limited.any()
        else None,
    }


def measure_variant(name: str) -> dict[str, Any]:
    comp = load_comparison("compare_paper.yaml")
    outcome = run_variant(comp, name, None)
    m = outcome.metrics
    return {
        "status": outcome.status,
        "stop_reason": outcome.message,
        "success": bool(m.get("success")),
        "rms_exy": m.get("rms_exy_window"),
        "rms_ea": m.get("rms_ea_window"),
        "settling_time": m.get("settling_time"),
        "peak_tau": max((v for k, v in m.items() if k.startswith("peak_tau_j")), default=None),
    }


def _call(job: tuple[str, str]) -> tuple[tuple[str, str], dict[str, Any]]:
    kind, arg = job
    fn = {"paper": measure_paper, "run": measure_run, "variant": measure_variant}[kind]
    return job, fn(arg)


def measure(jobs_n: int = 2) -> dict[str, Any]:
    """Every fast figure; runs spread over ``jobs_n`` processes."""
    comp = load_comparison("compare_paper.yaml")
    jobs = [("paper", "rk4"), ("paper", "adaptive")]
    jobs += [("run", name) for name in ARMS]
    jobs += [("run", name) for name, _ in BASELINES]
    jobs += [("variant", name) for name in comp.variants]
    with ProcessPoolExecutor(jobs_n) as pool:
        done = dict(pool.map(_call, jobs))
    prov = provenance()
    return {
        "generated_by": "python benchmarks/readme_figures.py",
        "machine": {"cpu": prov["cpu"], "versions": prov["versions"]},
        "paper": {k: done[("paper", k)] for k in ("rk4", "adaptive")},
        "arms": {name: done[("run", name)] for name in ARMS},
        "baselines": {name: done[("run", name)] for name, _ in BASELINES},
        "compare": {name: done[("variant", name)] for name in comp.variants},
    }


# ------------------------------------------------------------------------------ rendering
def _g(x: float | None, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}g}"


def render_paper(fig: dict[str, Any]) -> str:
    rk4, ad = fig["paper"]["rk4"], fig["paper"]["adaptive"]
    rows = [
        ("RMS ‖e_xy‖ over the last 10 s", "rms_exy", " px"),
        ("RMS \\|e_a\\| over the last 10 s", "rms_ea", " px²"),
        ("RMS ‖e_o‖ over the last 10 s", "rms_eo", " px"),
    ]
    lines = [
        "| metric (`paper_3r.yaml`, 30 s) | RK4, 1 ms | adaptive dopri5 (the shipped default) |",
        "|---|---|---|",
    ]
    for label, key, unit in rows:
        lines.append(f"| {label} | {rk4[key]:.3f}{unit} | {ad[key]:.3f}{unit} |")
    lines.append(
        f"| peak ‖e_xy‖ | {rk4['peak_exy']:.1f} px at t = {rk4['t_peak_exy']:.2f} s | "
        f"{ad['peak_exy']:.1f} px at t = {ad['t_peak_exy']:.2f} s |"
    )
    lines.append(
        f"| peak \\|τ₁\\| | {rk4['peak_tau1']:.1f} N·m at t = {rk4['t_peak_tau1']:.2f} s | "
        f"{ad['peak_tau1']:.1f} N·m at t = {ad['t_peak_tau1']:.2f} s |"
    )
    lines.append(
        f"| right-hand-side evaluations | {rk4['rhs_evaluations']:,} | {ad['rhs_evaluations']:,} |"
    )
    return "\n".join(lines)


def render_arms(fig: dict[str, Any]) -> str:
    lines = [
        "| config (20 s, adaptive dopri5; RMS over the last 5 s) | RMS ‖e_xy‖ [px] | "
        "RMS \\|e_a\\| [px²] | peak ‖e_xy‖ [px] | min Hadamard ratio of Ĵ* | "
        "peak \\|τ\\| [N·m] (of the URDF effort limit) |",
        "|---|---|---|---|---|---|",
    ]
    for name, m in fig["arms"].items():
        share = m["peak_tau_over_effort"]
        limit = f" ({100 * share:.0f} %)" if share is not None else ""
        lines.append(
            f"| `{name}` | {m['rms_exy']:.3f} | {m['rms_ea']:.3f} | {m['peak_exy']:.1f} | "
            f"{m['min_jacobian_ratio']:.3f} | {m['peak_tau']:.1f}{limit} |"
        )
    return "\n".join(lines)


def render_baselines(fig: dict[str, Any]) -> str:
    lines = [
        "| kinematic loop + Slotine-Li (shipped config, 30 s, adaptive dopri5; last 10 s) | "
        "RMS ‖e_xy‖ [px] | RMS \\|e_a\\| [px²] |",
        "|---|---|---|",
    ]
    for name, label in BASELINES:
        m = fig["baselines"][name]
        lines.append(f"| {label}: `{name}` | {m['rms_exy']:.3f} | {m['rms_ea']:.3f} |")
    return "\n".join(lines)


def render_compare(fig: dict[str, Any]) -> str:
    lines = [
        "| variant | converged | RMS ‖e_xy‖ [px] | RMS \\|e_a\\| [px²] | settling [s] | "
        "peak \\|τ\\| [N·m] | stopped early |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, m in fig["compare"].items():
        stopped = m["status"] == "stopped"
        rms = ("–", "–") if stopped else (_g(m["rms_exy"]), _g(m["rms_ea"]))
        reason = m["stop_reason"] or "no"
        reason = re.sub(r"\s*\([^)]*\)", "", reason)
        lines.append(
            f"| {name} | {'yes' if m['success'] else 'no'} | {rms[0]} | {rms[1]} | "
            f"{_g(m['settling_time'])} | {_g(m['peak_tau'])} | {reason} |"
        )
    return "\n".join(lines)


BLOCKS = {
    "paper": render_paper,
    "arms": render_arms,
    "baselines": render_baselines,
    "compare": render_compare,
}


def render_readme(text: str, fig: dict[str, Any]) -> str:
    """``text`` with every generated block re-rendered from ``fig``."""
    for name, render in BLOCKS.items():
        pattern = re.compile(
            rf"(<!-- figures:{name} -->\n)(?:.*?\n)?(<!-- /figures:{name} -->)", re.DOTALL
        )
        if not pattern.search(text):
            raise SystemExit(f"README.md has no generated block {name!r}")
        text = pattern.sub(lambda m, r=render: m.group(1) + r(fig) + "\n" + m.group(2), text)
    return text


def _slow() -> None:
    for cmd in (
        [sys.executable, "benchmarks/realism_table.py"],
        [sys.executable, "benchmarks/realism_controllers.py"],
        [sys.executable, "benchmarks/sweep_figures.py", "regions"],
        [sys.executable, "benchmarks/sweep_figures.py", "throughput"],
        ["vservo", "bench", "--quick"],
    ):
        print(f"\n$ {' '.join(cmd[1:] if cmd[0] == sys.executable else cmd)}", flush=True)
        subprocess.run(cmd, cwd=ROOT, check=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare only, run nothing")
    parser.add_argument("--slow", action="store_true", help="also the slow benchmark tables")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    text = README.read_text()
    if args.check:
        fig = json.loads(FIGURES.read_text())
        if render_readme(text, fig) != text:
            raise SystemExit("README.md's figures differ from docs/figures.json: regenerate")
        print("README.md's generated figures match docs/figures.json")
        return
    fig = measure(args.jobs)
    FIGURES.write_text(json.dumps(fig, indent=2) + "\n")
    README.write_text(render_readme(text, fig))
    for name, render in BLOCKS.items():
        print(f"\n{name}:\n{render(fig)}")
    print(f"\nwrote {FIGURES.relative_to(ROOT)} and README.md's generated blocks")
    if args.slow:
        _slow()


if __name__ == "__main__":
    main()
