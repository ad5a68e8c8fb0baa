"""What a sweep found: quantiles, success regions, ``summary.md`` / ``.json`` and plots.

:func:`summarize_sweep`, called at the end of every :func:`~vservo.experiments.sweep.run_sweep`,
reads
the index and writes ``index.csv``, the summaries and (unless told not to) the plots of
:func:`plot_sweep`; :func:`print_summary` is its terminal form.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from vservo.experiments.sweep.spec import Sweep
from vservo.experiments.sweep.storage import _write_index_csv, read_index
from vservo.files import write_atomic
from vservo.simulation.results import _jsonable


def _quantiles(values: list[float]) -> dict[str, float | None]:
    arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    if not arr.size:
        return {"n": 0, "median": None, "p10": None, "p90": None, "max": None}
    p10, med, p90 = np.percentile(arr, [10, 50, 90])
    return {
        "n": int(arr.size),
        "median": float(med),
        "p10": float(p10),
        "p90": float(p90),
        "max": float(arr.max()),
    }


def _regions(xs: list[float], ok: list[bool]) -> list[list[float]]:
    """Maximal runs of consecutive successful grid values, as [first, last]."""
    regions: list[list[float]] = []
    for x, good in sorted(zip(xs, ok, strict=True)):
        if good and regions and regions[-1][2]:
            regions[-1][1] = x
        elif good:
            regions.append([x, x, True])
        elif regions:
            regions[-1][2] = False
    return [[a, b] for a, b, _ in regions]


def summarize_sweep(sweep: Sweep, out: Path, plot: bool = True) -> dict[str, Any]:
    """Success rates, metric quantiles and success regions per variant, from the index."""
    rows = sorted(read_index(out / "index.jsonl", sweep).values(), key=lambda r: r["index"])
    _write_index_csv(rows, out / "index.csv")
    grid = sweep.grid_parameters
    xparam = grid[0].name if grid else None
    summary: dict[str, Any] = {
        "name": sweep.name,
        "runs": sweep.n_runs(),
        "finished": len(rows),
        "x_parameter": xparam,
        "variants": {},
    }
    for vname in sweep.variants:
        vrows = [r for r in rows if r["variant"] == vname]
        if not vrows:
            continue
        entry: dict[str, Any] = {
            "runs": len(vrows),
            "success_rate": sum(r["success"] for r in vrows) / len(vrows),
            "failed": sum(r["status"] == "failed" for r in vrows),
            "stopped": sum(r["status"] == "stopped" for r in vrows),
        }
        for key in ("rms_exy_window", "rms_ea_window", "settling_time", "wall_time"):
            entry[key] = _quantiles([r.get(key) for r in vrows])
        if xparam is not None:
            by_x: dict[float, list[dict]] = {}
            for r in vrows:
                by_x.setdefault(r["params"][xparam], []).append(r)
            xs = sorted(by_x)
            rate = [sum(r["success"] for r in by_x[x]) / len(by_x[x]) for x in xs]
            entry["success_by_x"] = dict(zip(map(str, xs), rate, strict=True))
            entry["success_region"] = _regions(xs, [r == 1.0 for r in rate])
            completed = [all(r["status"] == "ok" for r in by_x[x]) for x in xs]
            entry["completed_region"] = _regions(xs, completed)
        reasons: dict[str, int] = {}
        for r in vrows:
            if r["status"] != "ok":
                key = _reason_class(r.get("message") or "")
                reasons[key] = reasons.get(key, 0) + 1
        entry["stop_reasons"] = reasons
        summary["variants"][vname] = entry
    if grid:
        summary["grid"] = [p.name for p in grid]
        summary["points"] = _by_point(rows, summary["grid"])
    write_atomic(out / "summary.json", json.dumps(_jsonable(summary), indent=1) + "\n")
    write_atomic(out / "summary.md", _summary_markdown(summary))
    if plot and rows:
        plot_sweep(sweep, rows, out)
    return summary


def _by_point(rows: list[dict[str, Any]], names: list[str]) -> list[dict[str, Any]]:
    """Per grid point (in task order) and variant: runs, converged, ran to the end."""
    points: dict[str, dict[str, Any]] = {}
    for r in rows:
        at = {name: r["params"][name] for name in names}
        point = points.setdefault(json.dumps(at), {"at": at, "variants": {}})
        cell = point["variants"].setdefault(
            r["variant"], {"runs": 0, "converged": 0, "completed": 0}
        )
        cell["runs"] += 1
        cell["converged"] += bool(r["success"])
        cell["completed"] += r["status"] == "ok"
    return list(points.values())


def _reason_class(message: str) -> str:
    """A stop reason without its time stamp and numbers, for counting."""
    text = message.split(" at t = ")[0]
    return text.split(" (")[0][:80]


def _fmt(v: Any, spec: str = ".3g") -> str:
    return "–" if v is None else format(v, spec)


def _grid_value(v: Any) -> str:
    return format(v, "g") if isinstance(v, int | float) and not isinstance(v, bool) else str(v)


def _summary_markdown(summary: dict[str, Any]) -> str:
    lines = [
        f"# Sweep {summary['name']}",
        "",
        f"{summary['finished']}/{summary['runs']} runs finished.",
        "",
        "| variant | runs | success | failed | stopped | RMS ‖e_xy‖ win median [p10, p90] px"
        " | settle median [s] | success region | ran-to-the-end region |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    x = summary.get("x_parameter")
    for name, e in summary["variants"].items():
        q = e["rms_exy_window"]
        region, done = (
            (
                ", ".join(f"[{a:g}, {b:g}]" for a, b in e.get(key, [])) or "none"
                for key in ("success_region", "completed_region")
            )
            if x
            else ("–", "–")
        )
        lines.append(
            f"| {name} | {e['runs']} | {100 * e['success_rate']:.0f} % | {e['failed']} | "
            f"{e['stopped']} | {_fmt(q['median'])} [{_fmt(q['p10'])}, {_fmt(q['p90'])}] | "
            f"{_fmt(e['settling_time']['median'])} | {region} | {done} |"
        )
    if x:
        lines += [
            "",
            f"Success region: maximal intervals of `{x}` (grid values) where every run converged "
            "(reached the final time with window RMS ‖e_xy‖ ≤ 1 px and |e_a| ≤ 0.5 px²); "
            "ran-to-the-end: where no run stopped early (bounded, possibly not converged).",
        ]
    if summary.get("points"):
        names, variants = summary["grid"], list(summary["variants"])
        lines += [
            "",
            "By grid point — converged / ran to the end / runs:",
            "",
            "| " + " | ".join(names + variants) + " |",
            "|" + "---|" * (len(names) + len(variants)),
        ]
        for point in summary["points"]:
            cells = [point["variants"].get(v) for v in variants]
            lines.append(
                "| "
                + " | ".join(
                    [_grid_value(point["at"][n]) for n in names]
                    + [
                        f"{c['converged']} / {c['completed']} / {c['runs']}" if c else "–"
                        for c in cells
                    ]
                )
                + " |"
            )
    lines += ["", "Stop reasons (non-ok runs):", ""]
    for name, e in summary["variants"].items():
        if e["stop_reasons"]:
            reasons = "; ".join(f"{k} ×{n}" for k, n in e["stop_reasons"].items())
            lines.append(f"- {name}: {reasons}")
    return "\n".join(lines) + "\n"


def _score(row: dict[str, Any]) -> float:
    """1 converged, 0.5 ran to the end without converging, 0 stopped early or failed."""
    if row["success"]:
        return 1.0
    return 0.5 if row["status"] == "ok" else 0.0


def plot_sweep(sweep: Sweep, rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """``success_region.png`` (first grid parameter × variant), box plot and histogram."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    names = [v for v in sweep.variants if any(r["variant"] == v for r in rows)]
    grid = sweep.grid_parameters
    if grid:
        x = grid[0].name
        fig, ax = plt.subplots(figsize=(10, 0.6 * len(names) + 1.8))
        for j, v in enumerate(names):
            by_x: dict[float, list[dict]] = {}
            for r in rows:
                if r["variant"] == v:
                    by_x.setdefault(r["params"][x], []).append(r)
            xs = sorted(by_x)
            score = [np.mean([_score(rr) for rr in by_x[k]]) for k in xs]
            failed = [any(rr["status"] == "failed" for rr in by_x[k]) for k in xs]
            colors = ["0.6" if f else plt.cm.RdYlGn(c) for c, f in zip(score, failed, strict=True)]
            ax.scatter(xs, [j] * len(xs), c=colors, s=120, marker="s", edgecolors="k", lw=0.3)
        ax.set_yticks(range(len(names)), names, fontsize=8)
        ax.invert_yaxis()  # the file's first variant on top
        ax.set_xlabel(f"{x} [{grid[0].unit}]" if grid[0].unit else x)
        ax.set_title(
            "green: converged, yellow: ran to the end without converging, "
            "red: stopped early (diverged / singular), grey: error",
            fontsize=9,
        )
        ax.grid(alpha=0.3, axis="x")
        fig.tight_layout()
        paths.append(out / "success_region.png")
        _save_png(fig, paths[-1])
    data = []
    for v in names:
        vals = [r.get("rms_exy_window") for r in rows if r["variant"] == v]
        data.append([max(val, 1e-6) for val in vals if val is not None and math.isfinite(val)])
    if any(data):
        fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(names)), 4))
        ax.boxplot([d or [np.nan] for d in data])
        ax.set_xticks(range(1, len(names) + 1), names, rotation=20, fontsize=8, ha="right")
        ax.set_yscale("log")
        ax.set_ylabel("RMS ‖e_xy‖ over the window [px]")
        ax.grid(alpha=0.3, which="both")
        fig.tight_layout()
        paths.append(out / "rms_exy_box.png")
        _save_png(fig, paths[-1])
        fig, ax = plt.subplots(figsize=(7, 4))
        allv = [v for d in data for v in d]
        bins = np.logspace(np.log10(min(allv)), np.log10(max(allv)) + 1e-9, 30)
        for v, d in zip(names, data, strict=True):
            if d:
                ax.hist(d, bins=bins, histtype="step", label=v)
        ax.set_xscale("log")
        ax.set_xlabel("RMS ‖e_xy‖ over the window [px]")
        ax.set_ylabel("runs")
        ax.legend(fontsize=7)
        fig.tight_layout()
        paths.append(out / "rms_exy_hist.png")
        _save_png(fig, paths[-1])
    return paths


def _save_png(fig, path: Path) -> None:
    """``fig`` written to ``path`` as PNG (:func:`vservo.files.write_atomic`), then closed."""
    import matplotlib.pyplot as plt

    try:
        write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=110))
    finally:
        plt.close(fig)


def print_summary(summary: dict[str, Any], stream: TextIO = sys.stdout) -> None:
    """The per-variant success rates and regions on the terminal."""
    for name, e in summary["variants"].items():
        reg = ""
        for key, label in (("success_region", "converged"), ("completed_region", "ran to end")):
            if key in e:
                reg += f"  {label}: " + (", ".join(f"[{a:g}, {b:g}]" for a, b in e[key]) or "none")
        stream.write(
            f"  {name}: {e['runs']} runs, success {100 * e['success_rate']:.0f} %, "
            f"{e['failed']} failed, {e['stopped']} stopped{reg}\n"
        )
