"""Final error of the paper scenario under realistic sensing (issue 6 figures).

    /tmp/venv/bin/python benchmarks/realism_table.py [--duration 30] [--jobs 2]

Runs configs/paper_3r.yaml (30 s) as a sampled-data cascade (controller at 4 kHz, plant RK4
at 0.25 ms) and prints two markdown tables of the final error (RMS over the last 10 s of the
true centroid error ‖e_xy‖ and area error |e_a|), peak |τ| and the stop reason:

1. vs Gaussian pixel noise on the centroid (0, 0.1, 0.5, 1 px) with a 1 kHz camera;
2. vs camera frame rate (ZOH) and latency (0, 1, 2 frames);
3. the same camera rates and latencies with a calibrated camera prior (â⊥(0), â_z(0) at
   their true values instead of the paper's 120°-rotated prior), which separates the fast
   adaptation transient from the steady tracking.
"""

from __future__ import annotations

import argparse
import copy
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict

CONTROLLER_RATE = 4000.0
CALIBRATED = {"a_perp0": [15.127216, 15.127216, 0.0, 0.0], "a_z0": [0.026, 0.026]}
DT = 2.5e-4


def run_case(args):
    label, sensing, duration, calibrated = args
    warnings.simplefilter("ignore")
    data, _ = load_yaml(None)
    data = copy.deepcopy(data)
    data["simulation"].update(
        duration=duration, integrator="rk4", dt=DT, controller_rate=CONTROLLER_RATE
    )
    data["sensing"] = sensing
    if calibrated:
        data["kinematic_loop"]["params"].update(CALIBRATED)
    r = experiment_from_dict(data, "<realism>").run()
    s = r.summary
    peak = float(np.max(np.abs(r["tau"]))) if len(r.t) else float("nan")
    return label, s["rms_exy_window"], s["rms_ea_window"], peak, s["stop_reason"], s["wall_time"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--only-calibrated", action="store_true", help="only table 3")
    args = parser.parse_args()
    noise = [
        (f"{px:g} px", {"frame_rate": 1000.0, "pixel_noise": px, "seed": 1}, args.duration)
        for px in (0.0, 0.1, 0.5, 1.0)
    ]
    timing = [
        (f"{fr:g} Hz, {lat} frame(s)", {"frame_rate": fr, "latency_frames": lat}, args.duration)
        for fr in (2000.0, 1000.0, 500.0, 250.0, 120.0, 60.0, 30.0)
        for lat in (0, 1, 2)
        if lat == 0 or fr in (1000.0, 250.0)
    ]
    calibrated = [
        (f"{fr:g} Hz, {lat} frame(s)", {"frame_rate": fr, "latency_frames": lat}, args.duration)
        for fr in (250.0, 120.0, 60.0, 30.0)
        for lat in (0, 1, 2)
    ] + [
        (f"30 Hz, {px:g} px", {"frame_rate": 30.0, "pixel_noise": px, "seed": 1}, args.duration)
        for px in (0.5, 1.0)
    ]
    cases = [(*c, False) for c in noise + timing] + [(*c, True) for c in calibrated]
    if args.only_calibrated:
        noise, timing, cases = [], [], [(*c, True) for c in calibrated]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run_case, cases))
    header = (
        "| {} | RMS ‖e_xy‖ last 10 s [px] | RMS abs(e_a) last 10 s [px] | peak abs(τ) [N·m] "
        "| stop |\n"
        "|---|---|---|---|---|"
    )
    k1, k2 = len(noise), len(noise) + len(timing)
    for title, part in (
        ("paper prior, pixel noise (1 kHz camera)", rows[:k1]),
        ("paper prior, camera rate and latency", rows[k1:k2]),
        ("calibrated prior, camera rate, latency and noise", rows[k2:]),
    ):
        if not part:
            continue
        print(f"\n{title}; controller {CONTROLLER_RATE:g} Hz, plant RK4 {DT * 1e3:g} ms\n")
        print(header.format("case"))
        for label, exy, ea, peak, stop, _wall in part:
            print(f"| {label} | {exy:.3f} | {ea:.3f} | {peak:.1f} | {stop or '-'} |")


if __name__ == "__main__":
    main()
