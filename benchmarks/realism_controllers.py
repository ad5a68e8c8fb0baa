"""Final error of each kinematic loop under pixel noise and camera timing (issue 6 figures).

    python benchmarks/realism_controllers.py [--duration 30] [--jobs 2]

For the shipped paper-3R configs of each kinematic loop (indirect adaptive with the paper's
120° prior; calibrated IBVS with the true camera; direct MRAC and variable structure with a
30° prior and wrong intrinsics — see each config), all with the paper's Slotine-Li dynamic
loop, runs a sampled-data cascade (controller 4 kHz, plant RK4 0.25 ms) and prints the RMS
centroid error over the last 10 s (or the stop reason) against Gaussian centroid noise
(1 kHz camera) and against camera rate / latency.
"""

from __future__ import annotations

import argparse
import copy
import warnings
from concurrent.futures import ProcessPoolExecutor

from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict

CONFIGS = {
    "indirect (120° prior)": "paper_3r.yaml",
    "calibrated (true camera)": "paper_3r_calibrated.yaml",
    "direct MRAC (30° prior)": "paper_3r_direct_mrac.yaml",
    "variable structure (30° prior)": "paper_3r_vs.yaml",
}
CASES = {
    "noise 0 px": {"frame_rate": 1000.0, "pixel_noise": 0.0, "seed": 1},
    "noise 0.5 px": {"frame_rate": 1000.0, "pixel_noise": 0.5, "seed": 1},
    "noise 1 px": {"frame_rate": 1000.0, "pixel_noise": 1.0, "seed": 1},
    "250 Hz": {"frame_rate": 250.0},
    "60 Hz": {"frame_rate": 60.0},
    "60 Hz + 1 frame": {"frame_rate": 60.0, "latency_frames": 1},
}


def run_case(args):
    controller, case, duration = args
    warnings.simplefilter("ignore")
    data, _ = load_yaml(CONFIGS[controller])
    data = copy.deepcopy(data)
    data["simulation"] = {
        "duration": duration,
        "integrator": "rk4",
        "dt": 2.5e-4,
        "controller_rate": 4000.0,
    }
    data["sensing"] = CASES[case]
    s = experiment_from_dict(data, "<realism>").run().summary
    if s["stop_reason"]:
        t = s["t_end"]
        return controller, case, f"stops {t:.2f} s"
    return controller, case, f"{s['rms_exy_window']:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    jobs = [(c, k, args.duration) for c in CONFIGS for k in CASES]
    with ProcessPoolExecutor(args.jobs) as pool:
        cells = {(c, k): v for c, k, v in pool.map(run_case, jobs)}
    print("| kinematic loop | " + " | ".join(CASES) + " |")
    print("|---" * (len(CASES) + 1) + "|")
    for c in CONFIGS:
        print(f"| {c} | " + " | ".join(cells[c, k] for k in CASES) + " |")
    print(f"\nRMS ‖e_xy‖ [px] over the last 10 s of {args.duration:g} s; 'stops' = diverged.")


if __name__ == "__main__":
    main()
