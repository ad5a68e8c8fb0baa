"""Figures of a result, in the layout of the paper's Figs. 1-4 (PNG, matplotlib Agg), plus one.

* Fig. 1 — image-plane trajectory of target, observer and reference; area tracking.
* Fig. 2 — centroid, area and observer errors, and their norms on a log scale (the sub-pixel
  steady state next to the tens-of-pixel transient).
* Fig. 3 — kinematic estimates â⊥ and â_z (true values dashed, same colour), and their norms
  with the projection bounds of the config (when it has them).
* Fig. 4 — torques, one panel per joint (URDF effort limit dotted where it is in range), and
  the dynamic estimates: each entry over its true value for up to 8 parameters, else the
  relative parameter error ‖â_d − a_d‖ / ‖a_d‖ (as estimated when the truth is unknown).
* Fig. 5 — Ĵ* health (Hadamard ratio, log scale) and when each projection was active
  (written when the kinematic loop reports them).

An image-point run gets its own Figs. 1-2 (the points' image paths; point errors) and the same
Fig. 4 (:func:`plot_point_figures`).

Plots read a :class:`~vservo.simulation.results.Result`, never the live loop; a signal a controller
does
not report (e.g. no observer) is simply left out of its panel.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from vservo.files import write_atomic
from vservo.simulation.metrics import point_error
from vservo.simulation.results import Result

__all__ = ["FIGURE_FILES", "plot_paper_figures", "plot_point_figures"]

FIGURE_FILES = (
    "fig1_image_plane.png",
    "fig2_errors.png",
    "fig3_kinematic_estimates.png",
    "fig4_torques.png",
    "fig5_jacobian_health.png",
)
"""Every figure file a run's plots may write (a rerun with ``--force`` removes those it did not
write again: they showed the previous run)."""


def _kinematic_units(result: Result) -> tuple[str, str]:
    """Units of â⊥ and â_z for the run's parameterization (β in 1/(m·px), fα in px)."""
    params = result.summary.get("config", {}).get("kinematic_loop", {}).get("params", {}) or {}
    spec = params.get("parameterization", "camera_only")
    kind = spec.get("type") if isinstance(spec, dict) else spec
    return ("1/m", "1/(m·px)") if kind == "camera_only" else ("1", "1/px")


def _bounds(result: Result, name: str) -> list[float] | None:
    params = result.summary.get("config", {}).get("kinematic_loop", {}).get("params", {}) or {}
    value = params.get({"a_perp": "bounds_perp", "a_z": "bounds_z"}[name])
    return list(value) if isinstance(value, list | tuple) and len(value) == 2 else None


def _estimates(ax, result: Result, name: str, label: str, unit: str) -> None:
    t = result.t
    values = result[name]
    truth = result.summary.get("true_parameters", {}).get(name)
    for i in range(values.shape[1]):
        (line,) = ax.plot(t, values[:, i], label=f"{label}{i + 1}")
        if truth is not None:
            ax.axhline(truth[i], color=line.get_color(), ls="--", lw=0.8)
    ax.set(xlabel="t [s]", ylabel=f"{label} [{unit}]")
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)


def _positive(x: np.ndarray) -> np.ndarray:
    """For a log axis: values ≤ 0 (exact zeros) are not drawn."""
    return np.where(x > 0, x, np.nan)


def plot_paper_figures(result: Result, folder: str | Path) -> list[Path]:
    """Write ``fig1_image_plane.png`` … ``fig4_torques.png`` (and ``fig5_jacobian_health.png``
    when Ĵ* health is recorded) into ``folder``; return their paths. An image-point run gets
    :func:`plot_point_figures` instead."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if "e_s" in result:  # image points
        return plot_point_figures(result, folder)
    t = result.t
    p_v, p_d = result["p_v"], result["p_d"]
    paths = []

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax1.plot(p_d[:, 0], p_d[:, 1], "k--", lw=1, label="reference $p_d$")
    ax1.plot(p_v[:, 0], p_v[:, 1], lw=1.2, label="target $p_{xy}$")
    if "p_xyo" in result:
        ax1.plot(result["p_xyo"][:, 0], result["p_xyo"][:, 1], lw=0.9, label="observer $p_{xyo}$")
    ax1.plot(p_v[0, 0], p_v[0, 1], "o", ms=4, label="start")
    ax1.set(xlabel="x [px]", ylabel="y [px]", title="Image-plane trajectory")
    ax1.invert_yaxis()
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.plot(t, p_d[:, 2], "k--", lw=1, label="$a_d$")
    ax2.plot(t, p_v[:, 2], lw=1.2, label="$a_c$")
    ax2.set(xlabel="t [s]", ylabel="area [px²]", title="Area tracking")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    paths.append(_save(fig, folder / "fig1_image_plane.png"))

    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    e_xy = result["e_xy"]
    axes[0].plot(t, e_xy[:, 0], label="$e_x$")
    axes[0].plot(t, e_xy[:, 1], label="$e_y$")
    axes[0].set(ylabel="centroid error [px]")
    axes[1].plot(t, result["e_a"], label="$e_a$")
    axes[1].set(ylabel="area error [px²]")
    if "e_o" in result:
        axes[2].plot(t, result["e_o"][:, 0], label="$e_{ox}$")
        axes[2].plot(t, result["e_o"][:, 1], label="$e_{oy}$")
    axes[2].set(ylabel="observer error [px]")
    axes[3].semilogy(t, _positive(np.linalg.norm(e_xy, axis=1)), label=r"$\|e_{xy}\|$ [px]")
    axes[3].semilogy(t, _positive(np.abs(result["e_a"])), label=r"$|e_a|$ [px²]")
    if "e_o" in result:
        axes[3].semilogy(
            t, _positive(np.linalg.norm(result["e_o"], axis=1)), label=r"$\|e_o\|$ [px]"
        )
    axes[3].set(ylabel="error norms (log)", xlabel="t [s]")
    for ax in axes:
        ax.legend(fontsize=8, ncol=3)
        ax.grid(alpha=0.3)
    paths.append(_save(fig, folder / "fig2_errors.png"))

    names = [n for n in ("a_perp", "a_z") if n in result]
    if names:
        units = dict(zip(("a_perp", "a_z"), _kinematic_units(result), strict=True))
        fig, axes = plt.subplots(len(names), 2, figsize=(12, 3.2 * len(names)), squeeze=False)
        for row, name in zip(axes, names, strict=True):
            label = r"$\hat a_\perp$" if name == "a_perp" else r"$\hat a_z$"
            _estimates(row[0], result, name, label, units[name])
            row[0].set_title(f"{name} estimates (dashed: true, same colour)")
            row[1].plot(t, np.linalg.norm(result[name], axis=1), label=f"‖{label}‖")
            truth = result.summary.get("true_parameters", {}).get(name)
            if truth is not None:
                row[1].axhline(float(np.linalg.norm(truth)), color="k", ls="--", lw=0.8,
                               label="‖true‖")  # fmt: skip
            bounds = _bounds(result, name) or ()
            for bound in bounds:
                row[1].axhline(bound, color="r", ls=":", lw=1.0)
            title = "norm and projection bounds (red dotted)" if bounds else "norm"
            row[1].set(xlabel="t [s]", ylabel=f"norm [{units[name]}]", title=title)
            row[1].legend(fontsize=7)
            row[1].grid(alpha=0.3)
        paths.append(_save(fig, folder / "fig3_kinematic_estimates.png"))

    paths.append(_torque_figure(result, folder))

    if "jacobian_ratio" in result:
        fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        axes[0].semilogy(t, _positive(result["jacobian_ratio"]))
        axes[0].set(
            ylabel="Hadamard ratio of Ĵ*", title="Ĵ* health (1: orthogonal rows, 0: singular)"
        )
        lanes = [n for n in ("projection_perp", "projection_z") if n in result]
        for k, name in enumerate(lanes):
            active = np.asarray(result[name], float) != 0
            axes[1].fill_between(t, k, k + 0.8 * active, step="post", alpha=0.6)
        axes[1].set(xlabel="t [s]", title="norm projection active (filled)")
        axes[1].set_yticks([k + 0.4 for k in range(len(lanes))], lanes)
        for ax in axes:
            ax.grid(alpha=0.3)
        paths.append(_save(fig, folder / "fig5_jacobian_health.png"))
    return paths


def _torque_figure(result: Result, folder: Path) -> Path:
    """Fig. 4: torques per joint (URDF effort limit dotted where in range) and the dynamic
    estimates."""
    t = result.t
    tau = result["tau"]
    n = tau.shape[1]
    cols = 2 if n > 3 else 1
    rows = math.ceil(n / cols) + ("a_d" in result)
    fig = plt.figure(figsize=(8 if cols == 1 else 11, 1.9 * rows + 1))
    limits = result.summary.get("effort_limits")
    drawn = False
    for i in range(n):
        ax = fig.add_subplot(rows, cols, i + 1)
        ax.plot(t, tau[:, i], lw=0.9)
        peak = float(np.max(np.abs(tau[:, i]))) if len(t) else 0.0
        if limits and 0 < limits[i] <= 2 * peak:
            drawn = True
            for sign in (1, -1):
                ax.axhline(sign * limits[i], color="r", ls=":", lw=0.9)
        ax.set(ylabel=rf"$\tau_{{{i + 1}}}$ [N m]")
        ax.grid(alpha=0.3)
    legend = " (red dotted: URDF effort limit)" if drawn else ""
    fig.axes[0].set_title(f"Control torques per joint{legend}")
    if "a_d" in result:
        _dynamic_estimates(fig.add_subplot(rows, 1, rows), result)
    return _save(fig, folder / "fig4_torques.png")


def _dynamic_estimates(ax, result: Result) -> None:
    """The â_d panel of Fig. 4. Its entries differ by orders of magnitude (a mass moment next
    to an inertia), so on one linear axis most look flat: with the true values known, up to 8
    entries are drawn over their true values (1 = true), more (or a true value of 0) as the
    relative parameter error ‖â_d − a_d‖ / ‖a_d‖; without them, as estimated."""
    t, values = result.t, result["a_d"]
    truth = result.summary.get("true_parameters", {}).get("a_d")
    if truth is None:
        _estimates(ax, result, "a_d", r"$\hat a_d$", "SI")
        ax.set_title("Dynamic estimates")
        return
    truth = np.asarray(truth, float)
    scale = np.linalg.norm(truth)
    if values.shape[1] <= 8 and np.all(np.abs(truth) > 1e-9 * scale):
        for i in range(values.shape[1]):
            ax.plot(t, values[:, i] / truth[i], label=rf"$\hat a_{{d{i + 1}}}$")
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.set(xlabel="t [s]", ylabel=r"$\hat a_{d,i} / a_{d,i}$",
               title="Dynamic estimates over their true values (dashed: 1, true)")  # fmt: skip
        ax.legend(fontsize=7, ncol=4)
    else:
        ax.plot(t, np.linalg.norm(values - truth, axis=1) / scale)
        ax.set(
            xlabel="t [s]",
            ylabel=r"$\|\hat a_d - a_d\| / \|a_d\|$",
            title=f"Dynamic estimates: relative error of all {len(truth)} parameters",
        )
    ax.grid(alpha=0.3)


def plot_point_figures(result: Result, folder: Path) -> list[Path]:
    """An image-point run: ``fig1_image_plane.png`` (every point's image path to its goal),
    ``fig2_errors.png`` (point errors, and the RMS point error on a log scale) and
    ``fig4_torques.png``."""
    t, s, s_d = result.t, result["s"], result["s_d"]
    paths = []
    fig, ax = plt.subplots(figsize=(6.5, 5))
    for i in range(s.shape[1] // 2):
        (line,) = ax.plot(s[:, 2 * i], s[:, 2 * i + 1], lw=1.2, label=f"point {i}")
        ax.plot(s[0, 2 * i], s[0, 2 * i + 1], "o", ms=4, color=line.get_color())
        ax.plot(s_d[-1, 2 * i], s_d[-1, 2 * i + 1], "x", ms=7, color=line.get_color())
    ax.set(xlabel="u [px]", ylabel="v [px]", title="Image-plane paths (o start, x goal)")
    ax.invert_yaxis()
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, folder / "fig1_image_plane.png"))

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    e = result["e_s"]
    for i in range(e.shape[1]):
        axes[0].plot(t, e[:, i], lw=0.9, label=("$e_u$" if i % 2 == 0 else "$e_v$") + f"{i // 2}")
    axes[0].set(ylabel="point errors [px]")
    axes[0].legend(fontsize=7, ncol=4)
    axes[1].semilogy(t, _positive(point_error(e)))
    axes[1].set(ylabel="RMS point error [px] (log)", xlabel="t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    paths.append(_save(fig, folder / "fig2_errors.png"))
    paths.append(_torque_figure(result, folder))
    return paths


def _save(fig, path: Path) -> Path:
    """``fig`` written to ``path`` as PNG (:func:`vservo.files.write_atomic`), then closed."""
    fig.tight_layout()
    try:
        write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=110))
    finally:
        plt.close(fig)
    return path
