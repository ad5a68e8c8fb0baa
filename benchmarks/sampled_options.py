"""Every sampled-data option against every camera/controller condition (issue 14 table).

    python benchmarks/sampled_options.py [--jobs 2] [--duration 30]

The paper scenario (configs/paper_3r.yaml: 120°-rotated camera prior, the paper's gains),
30 s, plant by the adaptive integrator between controller ticks. Conditions:

* continuous time (no sampling; the digital options do not apply);
* a 1 kHz controller, ideal camera (a frame at every tick, no latency);
* a 250 Hz camera with one frame (4 ms) of latency, 1 kHz controller;
* a 60 Hz camera with one frame (16.7 ms) of latency and 0.5 px centroid noise, 1 kHz.

Options (docs/sampled-data.md): ``bw`` = Slotine-Li ``adaptation_bandwidth: 300`` rad/s,
``lag`` = ``kinematic_lag: latency``, ``pred`` = ``frame_prediction: model``, ``angle`` = the
kinematic loop's ``structure: {type: camera_angle, min_fraction: 0.9}``, and two singularity
safeguards of the kinematic loop for comparison. Prints one markdown table: RMS
‖e_xy‖ and |e_a| over the last 10 s, peak |τ|, the smallest adaptation scale ρ (where ``bw``
is on) and the stop reason; "goal" marks the issue's criterion (≤ 1 px, ≤ 0.5 px², ≤ 100 N·m).
"""

from __future__ import annotations

import argparse
import copy
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from vservo.experiments.config import load_yaml
from vservo.experiments.experiment import experiment_from_dict

CONDITIONS = {
    "continuous": ({}, {}),
    "1 kHz controller": ({"controller_rate": 1000.0}, {}),
    "250 Hz camera + 1 frame": (
        {"controller_rate": 1000.0},
        {"frame_rate": 250.0, "latency_frames": 1},
    ),
    "60 Hz camera + 1 frame + 0.5 px": (
        {"controller_rate": 1000.0},
        {"frame_rate": 60.0, "latency_frames": 1, "pixel_noise": 0.5, "seed": 1},
    ),
}
BW = {"dynamic": {"adaptation_bandwidth": 300.0}}
LAG = {"simulation": {"kinematic_lag": "latency"}}
PRED = {"simulation": {"frame_prediction": "model"}}
ANGLE = {"kinematic": {"structure": {"type": "camera_angle", "min_fraction": 0.9}}}
OPTIONS = {
    "paper (none)": [],
    "bw": [BW],
    "bw + lag": [BW, LAG],
    "bw + pred": [BW, PRED],
    "bw + lag + pred": [BW, LAG, PRED],
    "lag + pred": [LAG, PRED],
    "bw + hadamard 0.2": [BW, {"kinematic": {"safeguard": {"type": "hadamard", "min_ratio": 0.2}}}],
    "bw + damped λ 5": [BW, {"kinematic": {"safeguard": {"type": "damped", "lambda": 5.0}}}],
    "angle": [ANGLE],
    "angle + bw": [ANGLE, BW],
    "angle + bw + lag": [ANGLE, BW, LAG],
    "angle + bw + pred": [ANGLE, BW, PRED],
    "angle + bw + lag + pred": [ANGLE, BW, LAG, PRED],
    "angle + lag + pred": [ANGLE, LAG, PRED],
}
SAMPLED_ONLY = ("lag", "pred")


def applies(condition: str, option: str) -> bool:
    """Lag and prediction act on old frames: only where the camera is slower or late."""
    if condition == "continuous":
        return not any(word in option for word in SAMPLED_ONLY)
    if condition == "1 kHz controller":
        return not any(word in option for word in SAMPLED_ONLY)
    return True


def run_case(args):
    condition, option, duration = args
    warnings.simplefilter("ignore")
    data, label = load_yaml("paper_3r.yaml")
    data = copy.deepcopy(data)
    simulation, sensing = CONDITIONS[condition]
    data["simulation"].update(duration=duration, **simulation)
    if sensing:
        data["sensing"] = dict(sensing)
    for change in OPTIONS[option]:
        data["simulation"].update(change.get("simulation", {}))
        data["dynamic_loop"]["params"].update(change.get("dynamic", {}))
        data["kinematic_loop"]["params"].update(copy.deepcopy(change.get("kinematic", {})))
    r = experiment_from_dict(data, label).run()
    s = r.summary
    peak = float(np.nanmax(np.abs(r["tau"]))) if len(r.t) else float("nan")
    rho = float(np.nanmin(r["adaptation_scale"])) if "adaptation_scale" in r.signals else None
    return condition, option, s["rms_exy_window"], s["rms_ea_window"], peak, rho, s["stop_reason"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--duration", type=float, default=30.0)
    args = parser.parse_args()
    cases = [
        (condition, option, args.duration)
        for condition in CONDITIONS
        for option in OPTIONS
        if applies(condition, option)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run_case, cases))
    print(
        "| condition | options | RMS ‖e_xy‖ [px] | RMS abs(e_a) [px²] | peak abs(τ) [N·m] "
        "| min ρ | goal | stop |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for condition, option, exy, ea, peak, rho, stop in rows:
        ok = stop is None and exy <= 1.0 and ea <= 0.5 and peak <= 100.0
        stopped = "" if stop is None else stop.split(" at t")[0] + " at" + stop.split(" at")[-1]
        if stop is None:
            figures = f"{exy:.3f} | {ea:.3f} | {peak:.1f}"
        else:
            figures = "— | — | —"
        print(
            f"| {condition} | {option} | {figures} | "
            f"{'' if rho is None else f'{rho:.3f}'} | {'yes' if ok else 'no'} | {stopped} |"
        )


if __name__ == "__main__":
    main()
