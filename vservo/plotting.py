"""Figures of a result, in the layout of the paper's Figs. 1-4 (PNG, matplotlib Agg).

* Fig. 1 — image-plane trajectory of target, observer and reference; area tracking.
* Fig. 2 — centroid, area and observer errors.
* Fig. 3 — kinematic estimates â⊥ and â_z (true values dashed).
* Fig. 4 — torques τ and dynamic estimates â_d (true values dashed).

Plots read a :class:`~vservo.results.Result`, never the live loop; a signal a controller does
not report (e.g. no observer) is simply left out of its panel.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from vservo.results import Result

__all__ = ["plot_paper_figures"]


def _estimates(ax, result: Result, name: str, label: str) -> None:
    t = result.t
    values = result[name]
    truth = result.summary.get("true_parameters", {}).get(name)
    for i in range(values.shape[1]):
        (line,) = ax.plot(t, values[:, i], label=f"{label}{i + 1}")
        if truth is not None:
            ax.axhline(truth[i], color=line.get_color(), ls="--", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)


def plot_paper_figures(result: Result, folder: str | Path) -> list[Path]:
    """Write ``fig1_image_plane.png`` … ``fig4_torques.png`` into ``folder``; return paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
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
    ax2.set(xlabel="t [s]", ylabel="area [px]", title="Area tracking")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    paths.append(_save(fig, folder / "fig1_image_plane.png"))

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    e_xy = result["e_xy"]
    axes[0].plot(t, e_xy[:, 0], label="$e_x$")
    axes[0].plot(t, e_xy[:, 1], label="$e_y$")
    axes[0].set(ylabel="centroid error [px]")
    axes[1].plot(t, result["e_a"], label="$e_a$")
    axes[1].set(ylabel="area error [px]")
    if "e_o" in result:
        axes[2].plot(t, result["e_o"][:, 0], label="$e_{ox}$")
        axes[2].plot(t, result["e_o"][:, 1], label="$e_{oy}$")
    axes[2].set(ylabel="observer error [px]", xlabel="t [s]")
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    paths.append(_save(fig, folder / "fig2_errors.png"))

    names = [n for n in ("a_perp", "a_z") if n in result]
    if names:
        fig, axes = plt.subplots(len(names), 1, figsize=(8, 3 * len(names)), squeeze=False)
        for ax, name in zip(axes[:, 0], names, strict=True):
            _estimates(ax, result, name, r"$\hat a_\perp$" if name == "a_perp" else r"$\hat a_z$")
            ax.set_title(f"{name} estimates (dashed: true)")
        paths.append(_save(fig, folder / "fig3_kinematic_estimates.png"))

    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5))
    tau = result["tau"]
    for i in range(tau.shape[1]):
        axes[0].plot(t, tau[:, i], label=rf"$\tau_{i + 1}$")
    axes[0].set(ylabel="torque [N m]", xlabel="t [s]", title="Control torques")
    axes[0].legend(fontsize=8)
    axes[0].grid(alpha=0.3)
    if "a_d" in result:
        _estimates(axes[1], result, "a_d", r"$\hat a_d$")
        axes[1].set_title("Dynamic estimates (dashed: true)")
    paths.append(_save(fig, folder / "fig4_torques.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
