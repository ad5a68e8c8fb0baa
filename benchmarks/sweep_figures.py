"""Figures for the note: sweep throughput (1 vs 2 local Dask workers), coordinator memory,
and the misalignment convergence regions.

    python benchmarks/sweep_figures.py throughput [--runs 40] [--duration 6] [--repeats 3]
    python benchmarks/sweep_figures.py memory [--runs 200] [--duration 0.5]
    python benchmarks/sweep_figures.py regions [--out runs/sweep_misalignment] [--workers 2]

``throughput`` runs the same sweep (the paper scenario, adaptive integrator, a random prior
focal error per run) alternately with 1 and with 2 local workers, ``--repeats`` times, and
prints runs/min, both over the whole call (cluster start-up included) and over the runs alone
(first to last completion), the mean CPU and wall time of a run, the CPU time the hypervisor
stole meanwhile, and the median speed-up of the back-to-back pairs (a shared machine's speed
drifts: alternate). Before and after, it measures the machine's own ceiling: what 2 bare
processes (no Dask) gain over 1 at that moment, on pure-Python work and on the paper scenario's
closed-loop right-hand side (the runs' inner loop).
``memory`` runs sweeps of 50 and ``--runs`` runs, each in a fresh subprocess, and prints the
coordinating process's peak RSS (``resource.getrusage(RUSAGE_SELF).ru_maxrss``; the workers are
separate processes). ``regions`` runs (or resumes) ``configs/sweep_misalignment.yaml`` and
prints each variant's convergence region.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def machine() -> str:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{os.cpu_count()} cores, {cpu}, load average {load:.2f}"


def sweep_config(runs: int, duration: float) -> dict:
    return {
        "name": "bench",
        "base": "paper_3r.yaml",
        "overrides": {
            "simulation": {
                "duration": duration,
                "integrator": "adaptive",
                "metrics_window": duration / 2,
            }
        },
        "seed": 1,
        "samples": runs,
        "variants": {"indirect": {}},
        "parameters": {"focal_error": {"uniform": [-0.05, 0.05], "effect": "prior_focal_error"}},
    }


def _run_rate(out: Path) -> float:
    """Runs per minute between the first and the last completion (from run-file mtimes)."""
    times = sorted(p.stat().st_mtime for p in (out / "runs").glob("*.json"))
    if len(times) < 2:
        return float("nan")
    return (len(times) - 1) / (times[-1] - times[0]) * 60


def _mean_run(out: Path, key: str) -> float:
    values = [json.loads(p.read_text())["metrics"][key] for p in (out / "runs").glob("*.json")]
    return sum(values) / len(values) if values else float("nan")


def _stolen() -> float:
    """CPU seconds the hypervisor took from this VM so far (Linux /proc/stat 'steal'; 0 else)."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def _burn(_: int) -> float:
    """Wall time of a pure-Python loop (branchy, latency-bound work)."""
    start = time.perf_counter()
    s = 0
    for i in range(4_000_000):
        s += i * i % 7
    return time.perf_counter() - start


def _rhs_loop(_: int) -> float:
    """Wall time of 10,000 closed-loop right-hand sides of the paper scenario (no Dask)."""
    from vservo.experiments.experiment import load_experiment

    runner = load_experiment().runner()
    x = runner.initial_state()
    for _ in range(1000):
        runner.rhs(0.1, x)
    start = time.perf_counter()
    for _ in range(10_000):
        runner.rhs(0.1, x)
    return time.perf_counter() - start


def ceiling() -> tuple[float, float]:
    """What 2 bare processes (no Dask) gain over 1 on this machine right now.

    Returns the speed-up on pure-Python work and on the paper scenario's right-hand side.
    """
    from multiprocessing import get_context

    out = []
    with get_context("spawn").Pool(2) as pool:
        for fn in (_burn, _rhs_loop):
            pool.map(fn, [0, 1], chunksize=1)
            one = min(pool.map(fn, [0], chunksize=1)[0] for _ in range(3))
            two = min(max(pool.map(fn, [0, 1], chunksize=1)) for _ in range(3))
            out.append(2 * one / two)
    return out[0], out[1]


def _ceiling_line() -> str:
    burn, rhs = ceiling()
    return (
        f"  machine ceiling now, 2 bare processes vs 1 (no Dask): {burn:.2f}x on pure-Python "
        f"work, {rhs:.2f}x on the paper right-hand side"
    )


def throughput(runs: int, duration: float, repeats: int) -> None:
    """Alternate 1-worker and 2-worker sweeps ``repeats`` times; print medians."""
    import statistics

    from vservo.experiments.sweep import load_sweep, run_sweep

    sw = load_sweep(sweep_config(runs, duration), "<bench>")
    print(f"machine: {machine()}")
    print(f"sweep: {runs} runs of the paper scenario, {duration:g} s simulated, adaptive RK")
    print(_ceiling_line())
    res: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
    for trial in range(repeats):
        for n in (1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                stolen, start = _stolen(), time.perf_counter()
                report = run_sweep(sw, Path(tmp) / "out", workers=n, plot=False)
                wall = time.perf_counter() - start
                stolen = _stolen() - stolen
                out = Path(tmp) / "out"
                rates = (runs / wall * 60, _run_rate(out))
                res[n].append(rates)
                print(
                    f"  trial {trial + 1}, {n} worker(s): {wall:5.1f} s wall, {rates[0]:6.1f} "
                    f"runs/min overall, {rates[1]:6.1f} over the runs; mean run "
                    f"{_mean_run(out, 'wall_time'):.3f} s wall, {_mean_run(out, 'cpu_time'):.3f} s "
                    f"CPU; {stolen:.1f} CPU-s stolen by the host ({report.failed} failed)"
                )
    med = {n: [statistics.median(r[i] for r in res[n]) for i in (0, 1)] for n in res}
    pairs = [[b[i] / a[i] for a, b in zip(res[1], res[2], strict=True)] for i in (0, 1)]
    for n in (1, 2):
        print(
            f"  median {n} worker(s): {med[n][0]:.1f} runs/min overall, {med[n][1]:.1f} over runs"
        )
    print(
        f"  speed-up 2 vs 1, median of the {repeats} back-to-back pairs: "
        f"{statistics.median(pairs[0]):.2f}x overall (pairs {_list(pairs[0])}), "
        f"{statistics.median(pairs[1]):.2f}x over the runs (target >= 1.7x)"
    )
    print(_ceiling_line())


def _list(values: list[float]) -> str:
    return ", ".join(f"{v:.2f}" for v in values)


def _memory_child(runs: int, duration: float, workers: int) -> None:
    from vservo.experiments.sweep import load_sweep, run_sweep

    sw = load_sweep(sweep_config(runs, duration), "<bench>")
    with tempfile.TemporaryDirectory() as tmp:
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        report = run_sweep(sw, Path(tmp) / "out", workers=workers, plot=False)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"runs": report.ran, "rss_before_kb": before, "peak_rss_kb": peak}))


def memory(runs: int, duration: float, workers: int) -> None:
    print(f"machine: {machine()}")
    for n in (50, runs):
        cmd = [sys.executable, __file__, "_memory_child", "--runs", str(n)]
        cmd += ["--duration", str(duration), "--workers", str(workers)]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        r = json.loads(out.strip().splitlines()[-1])
        print(
            f"  {r['runs']:4d} runs on {workers} workers: coordinator peak RSS "
            f"{r['peak_rss_kb'] / 1024:.0f} MiB "
            f"(after imports: {r['rss_before_kb'] / 1024:.0f} MiB)"
        )


def regions(out: str, workers: int | None) -> None:
    from vservo.experiments.sweep import load_sweep, print_summary, run_sweep

    sw = load_sweep(ROOT / "configs" / "sweep_misalignment.yaml")
    print(f"machine: {machine()}")
    report = run_sweep(sw, out, workers=workers, progress=sys.stderr)
    print(f"{report.ran} runs now, {report.skipped} resumed, {report.wall_time:.0f} s; {out}/")
    print_summary(report.summary, sys.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("throughput", "memory", "regions", "_memory_child"))
    parser.add_argument("--runs", type=int)
    parser.add_argument("--duration", type=float)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3, help="throughput trials (alternating)")
    parser.add_argument("--out", default="runs/sweep_misalignment")
    a = parser.parse_args()
    if a.what == "throughput":
        throughput(a.runs or 40, a.duration or 6.0, a.repeats)
    elif a.what == "memory":
        memory(a.runs or 200, a.duration or 0.5, a.workers)
    elif a.what == "_memory_child":
        _memory_child(a.runs, a.duration, a.workers)
    else:
        regions(a.out, a.workers)


if __name__ == "__main__":
    main()
