"""Command line: ``vservo run | replay | list | compare | sweep | bench``.

    vservo run [CONFIG] [--out DIR] [--force] [--plot] [--quiet] [--integrator rk4|adaptive]
               [--html OUT.html] [--viz [--speed S]]
    vservo replay RESULT_DIR [--html OUT.html] [--viz] [--fps F]
    vservo bench [--quick]
    vservo list [controllers|parameterizations|robots|configs] [--json]
    vservo inspect [CONFIG]
    vservo init ROBOT [--out FILE] [--target-frame F] [--force]
    vservo compare CONFIG [--out DIR] [--workers N | --scheduler ADDRESS] [--force] [--no-plot]
                   [--quiet]
    vservo sweep CONFIG [--out DIR] [--workers N | --scheduler ADDRESS] [--force] [--retry-failed]
                 [--tls-ca-file CA.pem --tls-cert CERT.pem [--tls-key KEY.pem]]

With no CONFIG, ``run`` runs the shipped paper scenario. Exit status: 0 when the run reached
its final time, 1 when it stopped early (the partial result is saved), 2 for bad input
(a one-line message naming the file and key; never a traceback), 130 when Ctrl-C or SIGTERM
stopped a comparison, a sweep, or any command outside a run (e.g. while a config is built;
one line). ``compare`` exits 1 when a variant failed, ``sweep`` when every run failed.
``--fps`` is in :data:`FPS_RANGE`.
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TextIO

from vservo import __version__
from vservo.experiments.config import ConfigError, parse_value
from vservo.experiments.output import claim_folder, safe_name
from vservo.experiments.spec import ExperimentSpec
from vservo.files import FileError, write_atomic
from vservo.simulation.results import Result

__all__ = ["main"]


class Progress:
    """A progress bar on a terminal, or a line every 10 % of simulated time otherwise."""

    def __init__(self, stream: TextIO, label: str) -> None:
        self.stream = stream
        self.label = label
        self.tty = stream.isatty()
        self.start = time.perf_counter()
        self.next_mark = 0.0
        self.last_draw = 0.0

    def __call__(self, t: float, t_end: float) -> None:
        frac = t / t_end if t_end > 0 else 1.0
        now = time.perf_counter()
        if self.tty:
            if now - self.last_draw < 0.1 and frac < 1.0:
                return
            self.last_draw = now
            filled = int(30 * frac)
            self.stream.write(
                f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] "
                f"{t:6.2f}/{t_end:g} s  {now - self.start:5.1f} s wall"
            )
            if frac >= 1.0:
                self.stream.write("\n")
        elif frac >= self.next_mark - 1e-9:
            self.stream.write(
                f"{self.label}: t = {t:.2f}/{t_end:g} s ({100 * frac:3.0f} %), "
                f"{now - self.start:.1f} s wall\n"
            )
            self.next_mark = math.floor(frac * 10 + 1e-9) / 10 + 0.1
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.last_draw:
            self.stream.write("\n")


def summary_rows(result: Result) -> list[tuple[str, str]]:
    """Human-readable (label, value) rows of a result's summary."""
    s = result.summary
    w = s.get("window", 10.0)
    span = f"last {w:g} s"
    if s.get("stop_reason"):  # the metrics describe what ran, not the planned run
        span = f"last {w:g} s of the partial run (to t = {s.get('t_end', 0.0):.3f} s)"
    if "rms_es_window" in s:  # image points
        rows = [
            (f"RMS point error over {span}", f"{s['rms_es_window']:.3f} px"),
            ("peak RMS point error", f"{s['peak_es']:.2f} px"),
        ]
    else:
        rows = [
            (f"RMS |e_xy| over {span}", f"{s['rms_exy_window']:.3f} px"),
            (f"RMS |e_a|  over {span}", f"{s['rms_ea_window']:.3f} px²"),
        ]
        if "rms_eo_window" in s:
            rows.append((f"RMS |e_o|  over {span}", f"{s['rms_eo_window']:.3f} px"))
        rows += [
            ("peak |e_xy|", f"{s['peak_exy']:.2f} px"),
            ("peak |e_a|", f"{s['peak_ea']:.2f} px²"),
        ]
    if "peak_tau" in s:
        rows.append(("peak |tau| per joint", ", ".join(f"{v:.2f}" for v in s["peak_tau"]) + " N m"))
    for joint, (peak, limit) in (s.get("over_effort_limit") or {}).items():
        rows.append((f"over the URDF effort limit: {joint}", f"{peak:.1f} N m > {limit:g} N m"))
    if "min_jacobian_ratio" in s:
        rows.append(("min Hadamard ratio of J*_hat", f"{s['min_jacobian_ratio']:.3g}"))
    rows += [
        ("converged", "yes" if s["converged"] else "no"),
        ("stopped early", s["stop_reason"] or "no"),
        *((("likely cause", s["stop_hint"]),) if s.get("stop_hint") else ()),
        (
            "integrator",
            f"{s['integrator']}: {s['steps']} steps, {s['rhs_evaluations']} rhs evaluations",
        ),
        ("wall time", f"{s['wall_time']:.2f} s"),
    ]
    return rows


def _print_table(rows: list[tuple[str, str]], stream: TextIO) -> None:
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        stream.write(f"  {label:<{width}}  {value}\n")


def _changes(args: argparse.Namespace) -> dict[str, object]:
    """``--set PATH=VALUE`` items as ``{path: value}`` (values read as YAML)."""
    changes: dict[str, object] = {}
    for item in getattr(args, "set", None) or ():
        path, sep, text = item.partition("=")
        if not sep or not path.strip():
            raise ConfigError(f"--set {item!r}: expected PATH=VALUE, e.g. simulation.duration=5")
        changes[path.strip()] = parse_value(text, f"--set {path.strip()}")
    return changes


def _spec(args: argparse.Namespace) -> ExperimentSpec:
    """The experiment file of ``args.config`` with ``--set`` and ``--integrator``/``--dt``
    applied (through the spec, so the saved config records them)."""
    spec = ExperimentSpec.load(args.config)
    for path, value in _changes(args).items():
        try:
            spec = spec.set(path, value)
        except ConfigError as exc:
            raise ConfigError(f"--set {path}: {exc}") from None
    return _simulation_overrides(spec, args)


def _simulation_overrides(spec: ExperimentSpec, args: argparse.Namespace) -> ExperimentSpec:
    """``--integrator`` / ``--dt`` into ``simulation``.

    ``--integrator rk4`` without ``--dt`` takes 1 ms; ``--dt`` alone sets the step of a config
    that already uses RK4; anything else is a usage error (ConfigError: one line, exit 2).
    """
    if getattr(args, "integrator", None) is None and getattr(args, "dt", None) is None:
        return spec
    sim = spec.simulation
    kind = args.integrator or sim.integrator or "rk4"
    if args.dt is not None:
        if kind != "rk4":
            raise ConfigError(
                f"--dt is the RK4 step; this run uses integrator {kind!r} (add --integrator rk4)"
            )
        if not (math.isfinite(args.dt) and args.dt > 0):
            raise ConfigError(f"--dt must be a positive number of seconds, got {args.dt!r}")
    changes: dict[str, object] = {}
    if args.integrator is not None and args.integrator != (sim.integrator or "rk4"):
        for key in ("dt", "method", "rtol", "atol", "min_step"):  # the other integrator's keys
            changes[f"simulation.{key}"] = None
        changes["simulation.integrator"] = args.integrator
    if kind == "rk4":
        changes["simulation.dt"] = args.dt if args.dt is not None else (sim.dt or 1e-3)
    return spec.set(changes)


def _cmd_run(args: argparse.Namespace) -> int:
    _check_fps(args.fps)
    exp = _spec(args).build()
    if (args.viz or args.html) and (missing := _viz_missing()):
        sys.stderr.write(f"vservo: error: {missing}\n")  # before the run, not after it
        return 2
    with claim_folder(args.out, exp.name, args.force) as out:
        return _run_into(args, exp, out)


def _run_into(args: argparse.Namespace, exp, out: Path) -> int:
    from vservo.experiments.stability import rk4_hint, stiffness_hint
    from vservo.simulation.integrators import EmbeddedRK

    err = sys.stderr
    if isinstance(exp.integrator, EmbeddedRK):
        exp.integrator.stiffness_hint = functools.partial(stiffness_hint, exp)
    hint = rk4_hint(exp)
    if hint:
        err.write(f"vservo: warning: {hint}\n")
    if not args.quiet:
        err.write(f"vservo: {exp.name} — {exp.duration:g} s with {exp.integrator.describe()}\n")
    progress = None if args.quiet else Progress(err, exp.name)
    with warnings.catch_warnings():
        warnings.showwarning = lambda message, *_, **__: err.write(
            f"\nvservo: warning: {message}\n"
        )
        result = exp.run(progress)
    if progress is not None:
        progress.close()
    if result.stop_reason and hint:
        result.summary["stop_hint"] = hint
    try:
        result.save(out)
    except FileError as exc:
        err.write(f"vservo: error: {exc}; this run is not saved\n")
        return 2
    figures = []
    if args.plot:
        from vservo.reports.plotting import plot_paper_figures

        figures = plot_paper_figures(result, out)
    if args.force:  # figures of the run this one replaced would describe the wrong result
        from vservo.reports.plotting import FIGURE_FILES

        for name in set(FIGURE_FILES) - {p.name for p in figures}:
            (out / name).unlink(missing_ok=True)
    if not args.quiet:
        sys.stdout.write(f"{exp.name}: results in {out}/\n")
        _print_table(summary_rows(result), sys.stdout)
        for path in figures:
            sys.stdout.write(f"  figure: {path}\n")
    if args.viz or args.html:
        code = _visualize(args, result)
        if code:
            return code
    return 0 if result.stop_reason is None else 1


def _cmd_bench(args: argparse.Namespace) -> int:
    from vservo.reports.bench import run_benchmarks

    run_benchmarks(quick=args.quick, stream=sys.stdout)
    return 0


def _positive(text: str) -> float:
    """A finite number > 0 (argparse reports anything else: one line, exit 2)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}")
    return value


FPS_RANGE = (1.0, 240.0)
"""``--fps`` bounds [frames/s]: a replay holds one frame per 1/fps of simulated time (30 s at
10⁹ frames/s would be 3·10¹⁰ frames)."""


def _check_fps(fps: float) -> None:
    """``--fps`` in :data:`FPS_RANGE` (ConfigError otherwise: one line, exit 2), checked before
    a run, not after it."""
    low, high = FPS_RANGE
    if not low <= fps <= high:
        raise ConfigError(f"--fps: must be in [{low:g}, {high:g}] frames/s, got {fps:g}")


def _worker_count(text: str) -> int:
    """``--workers``: a whole number >= 0 (argparse reports anything else, exit 2)."""
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}")
    return n


def _cmd_compare(args: argparse.Namespace) -> int:
    from vservo.experiments.compare import load_comparison, print_table, run_comparison

    comp = load_comparison(args.config, changes=_changes(args))
    log = None if args.quiet else (lambda line: sys.stderr.write(f"vservo compare: {line}\n"))
    with claim_folder(args.out, comp.name, args.force) as out:
        try:
            outcomes = run_comparison(
                comp,
                out,
                plot=not args.no_plot,
                log=log,
                workers=args.workers,
                scheduler=args.scheduler,
            )
        except KeyboardInterrupt:
            sys.stderr.write(f"\nvservo compare: interrupted; finished variants are in {out}/\n")
            return 130
    if not args.quiet:
        sys.stdout.write(f"{comp.name}: {len(outcomes)} variants, results in {out}/\n")
        print_table(outcomes, sys.stdout)
        sys.stdout.write(f"  table: {out / 'comparison.md'}\n")
    return 0 if all(o.status != "failed" for o in outcomes) else 1


def _cmd_sweep(args: argparse.Namespace) -> int:
    from vservo.experiments.sweep import load_sweep, print_summary, run_sweep

    sweep = load_sweep(args.config, changes=_changes(args))
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{safe_name(sweep.name)}"
    if not args.quiet:
        where = args.scheduler or (
            "this process (no Dask)"
            if args.workers == 0
            else f"{args.workers or 'one per core'} local worker(s)"
        )
        sys.stderr.write(f"vservo sweep: {sweep.name} — {sweep.n_runs()} runs on {where}\n")
    try:
        report = run_sweep(
            sweep,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            security=_tls_credentials(args),
            force=args.force,
            retry_failed=args.retry_failed,
            progress=None if args.quiet else sys.stderr,
            plot=not args.no_plot,
        )
    except KeyboardInterrupt:
        lead = "\n" if sys.stderr.isatty() and not args.quiet else ""  # after a progress bar
        sys.stderr.write(
            f"{lead}vservo sweep: interrupted; rerun the same command to resume ({out})\n"
        )
        return 130
    if not args.quiet:
        sys.stdout.write(
            f"{sweep.name}: {report.ran} runs now, {report.skipped} already done, "
            f"{report.failed} failed, {report.wall_time:.1f} s; results in {out}/\n"
        )
        print_summary(report.summary, sys.stdout)
    return _sweep_exit_code(report.summary)


def _sweep_exit_code(summary: dict) -> int:
    """1 when every finished run of the sweep failed (nothing was simulated), else 0; a sweep
    with some failed runs still succeeded (the summary counts them per variant)."""
    finished = summary["finished"]
    failed = sum(v["failed"] for v in summary["variants"].values())
    if finished and failed == finished:
        sys.stderr.write(
            f"vservo sweep: every run failed ({failed} of {finished}); see the stop reasons in "
            "summary.md\n"
        )
        return 1
    return 0


def _tls_credentials(args: argparse.Namespace) -> object | None:
    """``--tls-ca-file/--tls-cert/--tls-key`` as a ``distributed.Security`` (None: none given,
    Dask's configuration applies). Raises SchedulerError (exit 2) when they are incomplete."""
    from vservo.experiments.cluster import SchedulerError, tls_security

    given = [args.tls_ca_file, args.tls_cert, args.tls_key]
    if not any(given):
        return None
    if args.scheduler is None or not (args.tls_ca_file and args.tls_cert):
        raise SchedulerError("--tls-ca-file and --tls-cert (and --tls-key) go with --scheduler")
    return tls_security(args.tls_ca_file, args.tls_cert, args.tls_key)


def _cmd_list(args: argparse.Namespace) -> int:
    from vservo.reports.catalog import SECTIONS, catalog, format_catalog

    sections = SECTIONS if args.what in (None, "all") else (args.what,)
    if args.check:
        return _check_robots()
    format_catalog(catalog(), sys.stdout, sections, as_json=args.json)
    return 0


def _check_robots() -> int:
    """``vservo list robots --check``: which robots ``vservo init NAME`` gives a running
    starter for (cached per example-robot-data version: :func:`check_robots`)."""
    from vservo.reports.catalog import check_robots

    def progress(i: int, total: int, name: str) -> None:
        sys.stderr.write(f"\rvservo: checking {i}/{total}: {name:<28}")
        sys.stderr.flush()

    results = check_robots(progress)
    sys.stderr.write("\r" + " " * 60 + "\r")
    for r in results:
        mark = "usable" if r["usable"] else "   –  "
        sys.stdout.write(f"  {mark} {r['name']:<28} {r['detail']}\n")
    usable = sum(r["usable"] for r in results)
    sys.stdout.write(
        f"{usable} of {len(results)} usable: vservo init NAME writes a starter that runs and "
        "converges as written (20 s simulated; a free-flyer root, grippers and the joints off "
        "the chain locked)\n"
    )
    return 0


def _cmd_init(args: argparse.Namespace) -> int:
    from vservo.experiments.starter import first_run_problem, starter_config
    from vservo.model.robot import RobotError

    out = Path(args.out)
    if out.exists() and not args.force:
        raise ConfigError(f"--out {out}: exists (use --force to overwrite)")
    written = args.robot
    if args.robot.lower().endswith(".urdf"):
        written = os.path.relpath(Path(args.robot).resolve(), out.resolve().parent)
    try:
        text = starter_config(args.robot, args.target_frame, written)
    except RobotError as exc:
        raise ConfigError(str(exc)) from None
    try:
        write_atomic(out, text)
    except FileError as exc:
        raise ConfigError(f"--out {exc}") from None
    sys.stdout.write(f"wrote {out}: a starter experiment for {args.robot}\n")
    if not args.no_check:
        problem = first_run_problem(text, str(out))
        if problem:
            sys.stderr.write(
                f"vservo: warning: {out} does not run as written: {problem}; edit its gains "
                "or q0, or try vservo init --target-frame (vservo list robots --check)\n"
            )
            return 1
        sys.stdout.write("  its first run converges (checked: 20 s simulated)\n")
    sys.stdout.write(
        f"  vservo inspect {out}    # what it starts from\n"
        f"  vservo run {out} --plot # run it (≈ 20 s simulated)\n"
    )
    return 0


def _cmd_inspect(args: argparse.Namespace) -> int:
    from vservo.reports.overview import overview

    sys.stdout.write(overview(_spec(args).build()))
    return 0


VIZ_INSTALL = 'pip install "vservo[viz]"  (or: pip install "meshcat>=0.3.2")'


def _viz_missing() -> str | None:
    """Why visualization cannot run here (the viz extra is not installed), or None."""
    try:
        from vservo.viz.scene import import_meshcat

        import_meshcat()
    except ImportError as exc:
        return f"visualization needs the 'viz' extra ({exc}); install it with\n    {VIZ_INSTALL}"
    return None


def _visualize(args: argparse.Namespace, result: Result) -> int:
    """``--html OUT`` and/or ``--viz`` on a result; 0 on success, 2 when viz cannot run."""
    missing = _viz_missing()
    if missing:
        sys.stderr.write(f"vservo: error: {missing}\n")
        return 2
    from vservo.viz import VizError, export_html, play_live

    try:
        if args.html:
            start = time.perf_counter()
            path = export_html(result, args.html, fps=args.fps, meshes=args.meshes)
            size = path.stat().st_size / 1e6
            sys.stdout.write(
                f"  replay: {path} ({size:.1f} MB, {args.fps:g} fps, "
                f"{time.perf_counter() - start:.1f} s)\n"
            )
        if args.viz:
            status = play_live(
                result,
                speed=args.speed,
                fps=args.fps,
                hold=not args.no_hold,
                wait=args.wait,
                meshes=args.meshes,
            )
            if status == "interrupted":
                sys.stderr.write("vservo: viewer stopped\n")
    except (VizError, ValueError, RuntimeError, FileError) as exc:
        sys.stderr.write(f"vservo: error: {exc}\n")
        return 2
    return 0


def _add_viz_arguments(parser: argparse.ArgumentParser) -> None:
    viz = parser.add_argument_group("visualization (needs the viz extra: meshcat)")
    viz.add_argument(
        "--viz",
        action="store_true",
        help="play the result in a live Meshcat viewer on 127.0.0.1 (URL printed; Ctrl-C quits)",
    )
    viz.add_argument(
        "--html", metavar="OUT.html", help="write a self-contained HTML replay (opens offline)"
    )
    viz.add_argument(
        "--speed",
        type=_positive,
        default=1.0,
        help="--viz playback speed x real time (default 1)",
    )
    viz.add_argument(
        "--fps", type=float, default=30.0, help="replay frame rate, 1-240 (default 30 frames/s)"
    )
    viz.add_argument(
        "--no-hold",
        action="store_true",
        help="--viz: exit when playback ends (default: keep the viewer up until Ctrl-C)",
    )
    viz.add_argument(
        "--wait", action="store_true", help="--viz: wait for a browser tab before playing"
    )
    viz.add_argument(
        "--meshes",
        choices=("compact", "file"),
        default="compact",
        help="robot meshes: Pinocchio's copy (compact, default) or the original mesh files",
    )


def _add_set_argument(parser: argparse.ArgumentParser, whose: str = "") -> None:
    parser.add_argument(
        "--set",
        action="append",
        metavar="PATH=VALUE",
        help=f"change one config entry{' ' + whose if whose else ''} (repeatable): a dotted "
        "path with [i] indices and a YAML value, e.g. --set simulation.duration=5 --set "
        "'robot.q0=[0, 0.5, -1]'; an empty value removes the key",
    )


def _cmd_replay(args: argparse.Namespace) -> int:
    _check_fps(args.fps)
    if not (args.viz or args.html):
        raise ConfigError("replay: give --viz and/or --html OUT.html")
    try:
        result = Result.load(args.result)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if not result.summary.get("config"):
        raise ConfigError(
            f"{args.result}: the result has no experiment config in summary.json; "
            "replays need one (results written by 'vservo run' have it)"
        )
    return _visualize(args, result)


def _run_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", nargs="?", help="experiment YAML (default: paper_3r)")
    parser.add_argument("--out", help="result folder (default: runs/<name>-<timestamp>)")
    parser.add_argument("--force", action="store_true", help="write into a non-empty --out")
    parser.add_argument(
        "--plot",
        action="store_true",
        help="write the paper's Figs. 1-4 as PNG, and Fig. 5 (Ĵ* health) when the "
        "kinematic loop reports it",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress and no summary")
    parser.add_argument(
        "--integrator",
        choices=("rk4", "adaptive"),
        help="override simulation.integrator (with its defaults)",
    )
    parser.add_argument(
        "--dt", type=float, help="RK4 step [s] (default 1 ms with --integrator rk4)"
    )
    _add_set_argument(parser)
    _add_viz_arguments(parser)
    parser.set_defaults(func=_cmd_run)


def _replay_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("result", help="result folder (with result.npz and summary.json)")
    _add_viz_arguments(parser)
    parser.set_defaults(func=_cmd_replay)


def _bench_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="fewer repetitions, no reference")
    parser.set_defaults(func=_cmd_bench)


def _compare_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="comparison YAML (e.g. compare_paper.yaml)")
    parser.add_argument("--out", help="output folder (default: runs/<name>-<timestamp>)")
    parser.add_argument("--force", action="store_true", help="write into a non-empty --out")
    parser.add_argument(
        "--workers",
        type=_worker_count,
        default=1,
        help="run variants on N local Dask workers (default 1: one after another, in-process, "
        "so wall times do not include contention)",
    )
    parser.add_argument("--scheduler", help="address of an existing Dask scheduler")
    parser.add_argument("--no-plot", action="store_true", help="skip the overlay plot")
    parser.add_argument("--quiet", action="store_true", help="no progress and no summary")
    _add_set_argument(parser, "of every variant")
    parser.set_defaults(func=_cmd_compare)


def _sweep_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="sweep YAML (e.g. sweep_misalignment.yaml)")
    parser.add_argument("--out", help="output folder (default: runs/sweep-<name>)")
    parser.add_argument(
        "--workers",
        type=_worker_count,
        help="local worker processes (default: one per core; 0: no Dask)",
    )
    parser.add_argument("--scheduler", help="address of an existing Dask scheduler")
    tls = "PEM file: with --scheduler tls://..., instead of Dask's distributed.comm.tls config"
    parser.add_argument("--tls-ca-file", help=f"the cluster's CA certificate ({tls})")
    parser.add_argument("--tls-cert", help=f"this client's certificate ({tls})")
    parser.add_argument("--tls-key", help="this client's key (PEM; default: in --tls-cert)")
    parser.add_argument("--force", action="store_true", help="discard a previous sweep in --out")
    parser.add_argument("--retry-failed", action="store_true", help="redo runs that failed")
    parser.add_argument("--no-plot", action="store_true", help="skip the plots")
    parser.add_argument("--quiet", action="store_true", help="no progress and no summary")
    _add_set_argument(parser, "of every variant (part of the sweep's config hash)")
    parser.set_defaults(func=_cmd_sweep)


def _list_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "what",
        nargs="?",
        choices=("all", "controllers", "parameterizations", "robots", "configs"),
        help="one section only (default: all)",
    )
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.add_argument(
        "--check",
        action="store_true",
        help="mark the robots whose vservo init starter runs and converges (cached per "
        "example-robot-data version in $XDG_CACHE_HOME/vservo)",
    )
    parser.set_defaults(func=_cmd_list)


def _inspect_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", nargs="?", help="experiment YAML (default: the paper's)")
    _add_set_argument(parser)
    parser.set_defaults(func=_cmd_inspect)


def _init_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("robot", help="example-robot-data name, shipped robot or URDF path")
    parser.add_argument("--out", default="experiment.yaml", help="YAML to write")
    parser.add_argument(
        "--target-frame",
        help="frame carrying the sphere (default: the tool/hand frame of the longest chain)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite --out")
    parser.add_argument(
        "--no-check",
        action="store_true",
        help="do not run the starter once (exit 1 when that run stops or does not converge)",
    )
    parser.set_defaults(func=_cmd_init)


SUBCOMMANDS: dict[str, tuple[dict[str, str], Callable[[argparse.ArgumentParser], None]]] = {
    "run": (
        dict(
            help="run an experiment (default: the paper scenario)",
            description="Run an experiment file. With no CONFIG, the shipped paper scenario.",
        ),
        _run_arguments,
    ),
    "replay": (
        dict(
            help="replay a saved result: live Meshcat viewer (--viz) or HTML file (--html)",
            description="Replay a result folder written by 'vservo run' (result.npz + "
            "summary.json).",
        ),
        _replay_arguments,
    ),
    "bench": (
        dict(help="print the speed figures: rhs cost, wall time per integrator"),
        _bench_arguments,
    ),
    "compare": (
        dict(
            help="run a comparison of controller variants (table, CSV, overlay plots)",
            description="Run every variant of a comparison file on the same time grid.",
        ),
        _compare_arguments,
    ),
    "sweep": (
        dict(
            help="run a parameter sweep on Dask (resumable)",
            description="Run a sweep file on a local Dask cluster or an existing scheduler. "
            "Rerunning the same command resumes an interrupted sweep.",
        ),
        _sweep_arguments,
    ),
    "list": (
        dict(
            help="list controllers, parameterizations, robots and shipped configs",
            description="List what a config can name: controllers per loop (with their "
            "parameters and defaults), kinematic parameterizations, dynamic regressors, robots, "
            "shipped configs.",
        ),
        _list_arguments,
    ),
    "inspect": (
        dict(
            help="what an experiment starts from: features, priors vs truth, Ĵ*(0), masses",
            description="Report an experiment at t = 0 without running it: the initial features "
            "and whether the target is in view, the reference's start, each estimated vector's "
            "prior and true values with the names of the run's own basis, the Hadamard ratio of "
            "Ĵ*(0), and the nominal mass-matrix diagonal.",
        ),
        _inspect_arguments,
    ),
    "init": (
        dict(
            help="write a working starter experiment for an arm (a name or a URDF)",
            description="Write a commented starter experiment for a fixed-base arm: a dexterous "
            "q0, a camera that sees the target, a reference starting at the first image, priors "
            "by meaning and per-joint gains from the arm's mass matrix. Robots: `vservo list "
            "robots` or a URDF path.",
        ),
        _init_arguments,
    ),
}
"""The subcommands: ``add_parser`` keywords and the function adding the arguments."""


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``vservo`` parser. When ``argv`` starts with a subcommand, only that one is built
    (all eight cost ≈ 11 ms on a slow VM, mostly argparse's gettext look-ups; one ≈ 5 ms);
    otherwise every one, for the top-level help and its choices."""
    parser = argparse.ArgumentParser(
        prog="vservo",
        description="Adaptive visual servoing of robot arms: run experiments from YAML.",
    )
    parser.add_argument(
        "--version", action="version", version=f"vservo {__version__}", help="print the version"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    names = [argv[0]] if argv and argv[0] in SUBCOMMANDS else list(SUBCOMMANDS)
    for name in names:
        keywords, add_arguments = SUBCOMMANDS[name]
        add_arguments(sub.add_parser(name, **keywords))
    return parser


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM (``timeout``, SLURM, ``docker stop``) ends a run like Ctrl-C: results kept."""
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``vservo`` console script."""
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
    try:
        return args.func(args)
    except (ConfigError, FileNotFoundError, FileError) as exc:
        sys.stderr.write(f"vservo: error: {exc}\n")
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM outside a run (a run saves its part)
        sys.stderr.write(f"vservo: interrupted ({exc.args[0] if exc.args else 'SIGINT'})\n")
        return 130
    except BrokenPipeError:  # stdout closed early (`vservo list | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so the interpreter's final flush cannot fail
        return 0


if __name__ == "__main__":
    sys.exit(main())
