"""Controller comparisons: one base experiment, named variants as deep-merge overrides.

A comparison file (``configs/compare_paper.yaml`` is the annotated example)::

    name: compare_paper                 # optional (default: the file name)
    description: ...                    # optional
    base: paper_3r.yaml                 # experiment file: relative to this file, or a shipped name
    overrides:                          # optional: merged into the base for every variant
      simulation: {integrator: adaptive, dt: null}   # null deletes the base's RK4 step
    variants:                           # name -> overrides of the (overridden) base
      indirect + Slotine-Li: {}
      indirect + computed torque:
        dynamic_loop: {type: computed_torque, params: {K_v: 10.0}}

Merging (:meth:`vservo.experiments.spec.ExperimentSpec.merge`): mappings merge key by key, any
other value replaces the base's, ``null`` deletes a key, and a mapping with ``__replace__:
true`` replaces the base's mapping whole. When a variant changes a loop's ``type``
(``kinematic_loop`` / ``dynamic_loop``), the base's ``params``, ``prior`` and ``basis`` of that
loop are dropped (they belong to the other controller).

Every variant runs on the same time grid (``simulation.duration`` and ``record_dt`` of the base;
a variant may change the integrator but not the grid) through the same runner. A variant with an
unknown key stops the file from loading; one whose values are invalid, or whose run raises, is
recorded as failed with its message; the others run.
Variants run one after another in this process unless ``workers``/``scheduler`` put them on
Dask (:mod:`vservo.experiments.cluster`).

Output folder: ``comparison.md`` (Markdown table), ``metrics.csv`` and ``metrics.json`` (every
metric of :func:`vservo.simulation.metrics.run_metrics`), ``overlay.png`` (‖e_xy‖ — or the RMS
point error
of an image-point variant —, |e_a|, ‖τ‖ of all variants on shared axes, log scales) and
``runs/<variant>/`` (each run's result).
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from vservo.experiments.config import ConfigError, Section, load_yaml
from vservo.experiments.experiment import Experiment
from vservo.experiments.output import safe_name
from vservo.experiments.spec import ExperimentSpec
from vservo.files import write_atomic
from vservo.simulation.metrics import DEFAULT_WINDOW, point_error, run_metrics
from vservo.simulation.results import Result, _jsonable

__all__ = [
    "Comparison",
    "VariantOutcome",
    "load_comparison",
    "merge_variants",
    "resolve_base",
    "run_comparison",
]

GRID_KEYS = ("duration", "record_dt")


def merge_variants(
    top: Section,
    base_data: dict[str, Any],
    base_label: str,
    changes: dict[str, Any] | None = None,
) -> tuple[ExperimentSpec, dict[str, ExperimentSpec]]:
    """The base with ``overrides`` merged in, and every variant of a base + variants file as
    the base with its overrides merged in (:meth:`ExperimentSpec.merge`) and its ``name``;
    ``changes`` (``{path: value}``, the CLI's ``--set``) are then set in the base and in every
    variant, so they win over the file.

    A variant's structural error (an unknown key, say) is raised here, naming the variant:
    nothing runs from a file with a typo; an invalid value is the variant's failure at its run.
    """
    spec = ExperimentSpec.from_dict(base_data, base_label)
    base = spec.merge(top.get("overrides") or {}, "overrides")
    variants_raw = top.get("variants")
    if not isinstance(variants_raw, dict) or not variants_raw:
        raise top.error("variants", "expected a non-empty mapping of variant name -> overrides")
    variants: dict[str, ExperimentSpec] = {}
    for name, ov in variants_raw.items():
        where = f"variants.{name}"
        try:
            variants[str(name)] = base.merge(ov or {}, where).set("name", str(name))
        except ConfigError as exc:
            raise ConfigError(f"{top.file}: {where}: {exc}") from None
    if changes:
        try:
            base = base.set(changes)
            variants = {name: spec.set(changes) for name, spec in variants.items()}
        except ConfigError as exc:
            raise ConfigError(f"--set: {exc}") from None
    return base, variants


def resolve_base(base: Any, relative_to: str | Path | None) -> tuple[dict[str, Any], str]:
    """Load the ``base:`` experiment: a path relative to ``relative_to``'s folder, or a
    shipped config name. Returns (data, label); the label is the base file's path so that its
    relative URDF paths keep working."""
    if not isinstance(base, str):
        raise ConfigError(f"base: expected an experiment file name, got {base!r}")
    if relative_to is not None and Path(relative_to).is_file():
        candidate = Path(relative_to).parent / base
        if candidate.is_file():
            return load_yaml(candidate)
    return load_yaml(base)


def slug(name: str) -> str:
    """A file-system-safe version of a variant name (never ``.``, ``..`` or hidden)."""
    return safe_name(name, default="variant")


@dataclass
class Comparison:
    """A loaded comparison file: the merged base and each variant's full config."""

    name: str
    description: str
    source: str
    base_label: str
    base: ExperimentSpec
    variants: dict[str, ExperimentSpec]
    grid: dict[str, Any] = field(default_factory=dict)


def _top(data: Any, label: str, extra: tuple[str, ...] = ()) -> Section:
    if not isinstance(data, dict):
        raise ConfigError(f"{label}: the top level must be a mapping")
    top = Section(data, "", label)
    top.check_keys(("base", "variants"), ("name", "description", "overrides", *extra))
    return top


def load_comparison(
    path: str | Path | dict[str, Any],
    label: str | None = None,
    *,
    changes: dict[str, Any] | None = None,
) -> Comparison:
    """Read and merge a comparison file (or an already-loaded mapping with its ``label``);
    ``changes`` ``{path: value}`` are set in every variant (:func:`merge_variants`)."""
    if isinstance(path, dict):
        data, label = path, label or "<dict>"
    else:
        data, label = load_yaml(path)
    top = _top(data, label)
    return _build_comparison(top, data, label, changes)


def _build_comparison(
    top: Section, data: dict[str, Any], label: str, changes: dict[str, Any] | None
) -> Comparison:
    base_data, base_label = resolve_base(data["base"], label)
    base, variants = merge_variants(top, base_data, base_label, changes)
    grid = {k: getattr(base.simulation, k) for k in GRID_KEYS}
    slugs: dict[str, str] = {}
    for name, spec in variants.items():
        where = f"variants.{name}"
        for key in GRID_KEYS:
            if getattr(spec.simulation, key) != grid[key]:
                raise ConfigError(
                    f"{label}: {where}.simulation.{key}: every variant runs on the base's time "
                    f"grid ({key} = {grid[key]!r}); change it in 'overrides' instead"
                )
        s = slug(name)
        if s in slugs:
            raise ConfigError(
                f"{label}: {where}: its folder name {s!r} clashes with variant {slugs[s]!r}"
            )
        slugs[s] = name
    return Comparison(
        name=str(data.get("name") or Path(label).stem.strip("<>")),
        description=str(data.get("description", "")),
        source=label,
        base_label=base_label,
        base=base,
        variants=variants,
        grid=grid,
    )


@dataclass
class VariantOutcome:
    """One variant's run: ``status`` is ``ok``, ``stopped`` (ended early) or ``failed``."""

    name: str
    status: str
    message: str | None
    metrics: dict[str, Any]
    folder: Path | None = None


def build_variant(comp: Comparison, name: str) -> Experiment:
    """The validated experiment of one variant (ConfigError names the variant)."""
    try:
        return comp.variants[name].build()
    except ConfigError as exc:
        raise ConfigError(f"variant {name!r}: {exc}") from None


def run_variant(comp: Comparison, name: str, folder: Path | None) -> VariantOutcome:
    """Validate, run and save one variant; never raises for a bad variant."""
    start = time.perf_counter()
    try:
        exp = build_variant(comp, name)
    except Exception as exc:  # invalid config: record it, run the others
        return VariantOutcome(name, "failed", _message(exc), {"wall_time": 0.0})
    try:
        result = exp.run()
    except Exception as exc:  # a controller raising mid-run
        metrics = {"wall_time": time.perf_counter() - start, "success": False}
        return VariantOutcome(name, "failed", _message(exc), metrics)
    if result.stop_reason == "interrupted":  # Ctrl-C / SIGTERM: stop the comparison here
        raise KeyboardInterrupt
    metrics = run_metrics(result)
    if folder is not None:  # <out>/runs/<slug>: no link followed below <out>
        result.save(folder, inside=folder.parent.parent)
    status = "ok" if result.stop_reason is None else "stopped"
    return VariantOutcome(name, status, result.stop_reason, metrics, folder)


def _message(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    if not isinstance(exc, ConfigError):
        text = f"{type(exc).__name__}: {text}"
        tb = traceback.extract_tb(exc.__traceback__)
        if tb:
            frame = tb[-1]
            text += f" ({Path(frame.filename).name}:{frame.lineno})"
    return text


def run_comparison(
    comp: Comparison,
    out: str | Path,
    *,
    plot: bool = True,
    log: Callable[[str], None] | None = None,
    workers: int | None = 1,
    scheduler: str | None = None,
    security: Any = None,
) -> list[VariantOutcome]:
    """Run every variant into ``out`` and write the table, CSV, JSON and overlay plot.

    Parameters
    ----------
    workers : int, optional
        ``1`` (default) or ``0``: one variant after another in this process, so wall times
        compare controllers, not contention. ``N > 1`` or ``None`` (one per core): on a local
        Dask cluster; each variant's wall time then includes sharing the machine.
    scheduler : str, optional
        Address of an existing Dask scheduler; workers must reach ``out``.
    security : distributed.Security, optional
        Credentials for ``scheduler`` (default: Dask's configuration).

    Returns the outcomes in the order of the file's variants.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = list(comp.variants)
    done: dict[str, VariantOutcome] = {}

    def finished(outcome: VariantOutcome) -> None:
        done[outcome.name] = outcome
        if log:
            extra = f" ({outcome.message})" if outcome.message else ""
            wall = outcome.metrics.get("wall_time") or 0.0
            head = f"[{len(done)}/{len(names)}] {outcome.name}"
            log(f"{head}: {outcome.status}{extra}, {wall:.1f} s wall")

    if workers in (0, 1) and scheduler is None:
        for i, name in enumerate(names, 1):
            if log:
                log(f"[{i}/{len(names)}] {name} ...")
            finished(run_variant(comp, name, out / "runs" / slug(name)))
    else:
        _run_on_dask(comp, names, out.resolve(), (workers, scheduler, security), finished, log)
    outcomes = [done[name] for name in names]
    write_tables(comp, outcomes, out)
    if plot:
        plot_overlay(outcomes, out / "overlay.png", comp.name)
    return outcomes


def _run_on_dask(
    comp: Comparison,
    names: list[str],
    out: Path,
    cluster: tuple[int | None, str | None, Any],
    finished: Callable[[VariantOutcome], None],
    log: Callable[[str], None] | None,
) -> None:
    from distributed import as_completed

    from vservo.experiments.cluster import dask_client

    with dask_client(*cluster) as client:
        if log:
            n = len(client.scheduler_info()["workers"])
            log(f"{len(names)} variants on {n} Dask worker(s)")
        comp_future = client.scatter(comp, broadcast=True)
        futures = {
            client.submit(
                run_variant, comp_future, name, out / "runs" / slug(name), pure=False
            ): name
            for name in names
        }
        for fut in as_completed(futures):
            try:
                outcome = fut.result()
            except Exception as exc:  # the worker died (killed, out of memory, ...)
                outcome = VariantOutcome(
                    futures[fut], "failed", f"worker lost: {_message(exc)}", {"success": False}
                )
            finished(outcome)


# ----------------------------------------------------------------------------- tables
TABLE_COLUMNS: list[tuple[str, str, str]] = [
    # (metric key, header, format)
    ("rms_exy_window", "RMS ‖e_xy‖ win [px]", ".3g"),
    ("rms_ea_window", "RMS |e_a| win [px²]", ".3g"),
    ("rms_es_window", "RMS point err win [px]", ".3g"),
    ("max_exy", "max ‖e_xy‖ [px]", ".3g"),
    ("settling_time", "settle [s]", ".3g"),
    ("itae_exy", "ITAE ‖e_xy‖", ".3g"),
    ("peak_tau", "peak |τ| [N m]", ".3g"),
    ("control_energy", "∫‖τ‖² dt", ".3g"),
    ("chattering", "TV(τ)/s", ".3g"),
    ("min_jacobian_ratio", "min ratio Ĵ*", ".2g"),
    ("wall_time", "wall [s]", ".1f"),
]


def _fmt(value: Any, spec: str) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float) and not math.isfinite(value):
        return "–"
    if isinstance(value, int | float):
        return format(value, spec)
    return str(value)


def _peak_tau(metrics: dict[str, Any]) -> float | None:
    peaks = [v for k, v in metrics.items() if k.startswith("peak_tau_j")]
    return max(peaks) if peaks else None


def markdown_table(outcomes: list[VariantOutcome]) -> str:
    """The comparison as a Markdown table (one row per variant; a feature's error columns
    only when some variant has them: sphere centroid and area, image points)."""
    optional = {"rms_exy_window", "rms_ea_window", "max_exy", "itae_exy", "rms_es_window"}
    columns = [
        c for c in TABLE_COLUMNS if c[0] not in optional or any(c[0] in o.metrics for o in outcomes)
    ]
    header = ["variant", "success", *[h for _, h, _ in columns], "stop reason / error"]
    header = [h.replace("|", "\\|") for h in header]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for o in outcomes:
        m = o.metrics
        cells = [
            o.name.replace("|", "\\|"),
            "failed" if o.status == "failed" else _fmt(m.get("success"), ""),
        ]
        for key, _, spec in columns:
            value = _peak_tau(m) if key == "peak_tau" else m.get(key)
            cells.append(_fmt(value, spec))
        msg = (o.message or "").replace("|", "\\|").replace("\n", " ")
        cells.append(msg[:160] + ("…" if len(msg) > 160 else ""))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_tables(comp: Comparison, outcomes: list[VariantOutcome], out: Path) -> None:
    """``comparison.md``, ``metrics.csv`` and ``metrics.json`` in ``out``."""
    md = [f"# {comp.name}", ""]
    if comp.description:
        md += [comp.description, ""]
    grid = comp.grid
    window = comp.base.simulation.metrics_window or DEFAULT_WINDOW
    md += [
        f"Base: `{comp.base_label}`; {grid.get('duration') or 30.0:g} s simulated, recorded every "
        f"{grid.get('record_dt') or 0.01:g} s; window = last "
        f"{window:g} s. Metrics: `vservo.simulation.metrics.run_metrics`.",
        "",
        markdown_table(outcomes),
    ]
    write_atomic(out / "comparison.md", "\n".join(md))
    keys: list[str] = []
    for o in outcomes:
        keys += [k for k in o.metrics if k not in keys]
    table = io.StringIO(newline="")
    writer = csv.writer(table)
    writer.writerow(["variant", "status", "message", *keys])
    for o in outcomes:
        row = [o.name, o.status, o.message or ""]
        row += ["" if o.metrics.get(k) is None else o.metrics.get(k) for k in keys]
        writer.writerow(row)
    write_atomic(out / "metrics.csv", table.getvalue())
    rows = [
        {
            "variant": o.name,
            "status": o.status,
            "message": o.message,
            "folder": str(o.folder) if o.folder else None,
            "metrics": o.metrics,
        }
        for o in outcomes
    ]
    write_atomic(out / "metrics.json", json.dumps(_jsonable(rows), indent=1) + "\n")


# ----------------------------------------------------------------------------- plots
def plot_overlay(outcomes: list[VariantOutcome], path: Path, title: str = "") -> Path | None:
    """‖e_xy‖(t), |e_a|(t) and ‖τ‖(t) (log scales) of every run that has a result folder."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [
        (o.name, o.folder) for o in outcomes if o.folder and (o.folder / "result.npz").is_file()
    ]
    if not runs:
        return None
    fig, axes = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
    colors = plt.get_cmap("tab20").colors if len(runs) > 10 else plt.get_cmap("tab10").colors
    styles = ("-", "--", "-.", ":")
    for k, (name, folder) in enumerate(runs):
        r = Result.load(folder)
        t = r.t
        style = {"color": colors[k % len(colors)], "ls": styles[(k // 10) % 4], "lw": 1.1}
        if "e_s" in r:  # image points: the RMS point error; no area
            axes[0].semilogy(t, np.maximum(point_error(r["e_s"]), 1e-6), **style)
            axes[1].plot([], [], **style)
        else:
            axes[0].semilogy(t, np.maximum(np.linalg.norm(r["e_xy"], axis=1), 1e-6), **style)
            axes[1].semilogy(t, np.maximum(np.abs(r["e_a"]), 1e-6), **style)
        tau = np.maximum(np.linalg.norm(r["tau"], axis=1), 1e-6)
        axes[2].semilogy(t, tau, label=name, **style)
        if r.stop_reason:
            for ax in axes:
                ax.plot(t[-1], ax.get_lines()[-1].get_ydata()[-1], "x", color=style["color"])
    axes[0].set_ylabel("‖e_xy‖ or RMS point error [px]")
    axes[1].set_ylabel("|e_a| [px²]")
    axes[2].set_ylabel("‖τ‖ [N m]")
    axes[2].set_xlabel("t [s]")
    rows = math.ceil(len(runs) / 3)
    fig.legend(  # below the axes, never over the data
        *axes[2].get_legend_handles_labels(), loc="lower center", ncol=3, fontsize=8,
        frameon=False,
    )  # fmt: skip
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    if title:
        axes[0].set_title(f"{title}  (x: run stopped early)")
    fig.tight_layout(rect=(0, 0.025 * rows + 0.01, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=110))
    finally:
        plt.close(fig)
    return path


def print_table(outcomes: list[VariantOutcome], stream: TextIO) -> None:
    """A compact plain-text summary (for the terminal)."""
    width = max(len(o.name) for o in outcomes)
    for o in outcomes:
        m = o.metrics
        if o.status == "failed":
            stream.write(f"  {o.name:<{width}}  FAILED: {o.message}\n")
            continue
        stream.write(
            f"  {o.name:<{width}}  success={_fmt(m.get('success'), '')}  "
            + (
                f"rms point err={_fmt(m.get('rms_es_window'), '.3g')} px  "
                if "rms_es_window" in m
                else f"rms|e_xy|={_fmt(m.get('rms_exy_window'), '.3g')} px  "
                f"rms|e_a|={_fmt(m.get('rms_ea_window'), '.3g')} px²  "
            )
            + f"wall={_fmt(m.get('wall_time'), '.1f')} s"
            + (f"  stopped: {o.message}" if o.message else "")
            + "\n"
        )
