"""Command line: ``vservo run`` and ``vservo bench``.

    vservo run [CONFIG] [--out DIR] [--force] [--plot] [--quiet] [--integrator rk4|adaptive]
    vservo bench [--quick]

With no CONFIG, ``run`` runs the shipped paper scenario. Exit status: 0 when the run reached
its final time, 1 when it stopped early (the partial result is saved), 2 for bad input
(a one-line message naming the file and key; never a traceback).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import TextIO

from vservo.config import ConfigError
from vservo.experiment import load_experiment
from vservo.integrators import make_integrator
from vservo.results import Result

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
    rows = [
        (f"RMS |e_xy| over last {w:g} s", f"{s['rms_exy_window']:.3f} px"),
        (f"RMS |e_a|  over last {w:g} s", f"{s['rms_ea_window']:.3f} px"),
    ]
    if "rms_eo_window" in s:
        rows.append((f"RMS |e_o|  over last {w:g} s", f"{s['rms_eo_window']:.3f} px"))
    rows += [("peak |e_xy|", f"{s['peak_exy']:.2f} px"), ("peak |e_a|", f"{s['peak_ea']:.2f} px")]
    if "peak_tau" in s:
        rows.append(("peak |tau| per joint", ", ".join(f"{v:.2f}" for v in s["peak_tau"]) + " N m"))
    if "min_jacobian_ratio" in s:
        rows.append(("min Hadamard ratio of J*_hat", f"{s['min_jacobian_ratio']:.3g}"))
    rows += [
        ("converged", "yes" if s["converged"] else "no"),
        ("stopped early", s["stop_reason"] or "no"),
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


def _out_dir(arg: str | None, name: str, force: bool) -> Path:
    if arg is None:
        return Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    out = Path(arg)
    if out.exists() and any(out.iterdir()) and not force:
        raise ConfigError(f"--out {out}: folder exists and is not empty (use --force)")
    return out


def _cmd_run(args: argparse.Namespace) -> int:
    exp = load_experiment(args.config)
    if args.integrator is not None:
        exp.integrator = make_integrator(args.integrator, **({"dt": args.dt} if args.dt else {}))
    out = _out_dir(args.out, exp.name, args.force)
    err = sys.stderr
    if not args.quiet:
        err.write(f"vservo: {exp.name} — {exp.duration:g} s with {exp.integrator.describe()}\n")
    progress = None if args.quiet else Progress(err, exp.name)
    result = exp.run(progress)
    if progress is not None:
        progress.close()
    result.save(out)
    figures = []
    if args.plot:
        from vservo.plotting import plot_paper_figures

        figures = plot_paper_figures(result, out)
    if not args.quiet:
        sys.stdout.write(f"{exp.name}: results in {out}/\n")
        _print_table(summary_rows(result), sys.stdout)
        for path in figures:
            sys.stdout.write(f"  figure: {path}\n")
    return 0 if result.stop_reason is None else 1


def _cmd_bench(args: argparse.Namespace) -> int:
    from vservo.bench import run_benchmarks

    run_benchmarks(quick=args.quick, stream=sys.stdout)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vservo",
        description="Adaptive visual servoing of robot arms: run experiments from YAML.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser(
        "run",
        help="run an experiment (default: the paper scenario)",
        description="Run an experiment file. With no CONFIG, the shipped paper scenario.",
    )
    run.add_argument("config", nargs="?", help="experiment YAML (default: paper_3r)")
    run.add_argument("--out", help="result folder (default: runs/<name>-<timestamp>)")
    run.add_argument("--force", action="store_true", help="write into a non-empty --out")
    run.add_argument("--plot", action="store_true", help="write the paper's Figs. 1-4 as PNG")
    run.add_argument("--quiet", action="store_true", help="no progress and no summary")
    run.add_argument(
        "--integrator",
        choices=("rk4", "adaptive"),
        help="override simulation.integrator (with its defaults)",
    )
    run.add_argument("--dt", type=float, help="RK4 step [s] with --integrator rk4")
    run.set_defaults(func=_cmd_run)
    bench = sub.add_parser("bench", help="print the performance figures (performance.md 1-2)")
    bench.add_argument("--quick", action="store_true", help="fewer repetitions, no reference")
    bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``vservo`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, FileNotFoundError) as exc:
        sys.stderr.write(f"vservo: error: {exc}\n")
        return 2


if __name__ == "__main__":
    sys.exit(main())
