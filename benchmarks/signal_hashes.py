"""Hashes of every recorded signal of the shipped experiments: the proof that a refactor changed
no bit.

Runs each experiment config shipped in ``configs/`` (the sweep and comparison files are left
out: their runs are these configs with edits) and a few variants that switch on the sensing,
actuation and controller-clock paths, each shortened to ``--duration`` seconds, and prints one
SHA-256 per run over all its signals (names, shapes, dtypes and bytes, in name order)::

    python benchmarks/signal_hashes.py --out before.json        # on the old commit
    python benchmarks/signal_hashes.py --compare before.json    # on the new one: 1 if any differ

Hashes are bit-level: they hold across commits on one machine, not across CPUs (BLAS and libm
differ in the last bit). ``VSERVO_KERNELS=0`` hashes the numpy references instead of the kernels.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from vservo.experiments.spec import ExperimentSpec

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

VARIANTS: dict[str, tuple[str, dict]] = {
    "paper_3r+actuation": (
        "paper_3r.yaml",
        {"actuation": {"torque_limit": 60.0, "friction": {"viscous": 0.05, "coulomb": 0.2}}},
    ),
    "paper_3r+rk4": ("paper_3r.yaml", {"simulation": {"integrator": "rk4", "dt": 0.001}}),
    "ur5_camera_only+30hz": ("ur5_camera_only.yaml", {"sensing": {"frame_rate": 30.0}}),
}


def experiment_configs() -> list[Path]:
    """The shipped experiment files (those with a ``robot`` section), by name."""
    import yaml

    out = []
    for path in sorted(CONFIGS.glob("*.yaml")):
        data = yaml.safe_load(path.read_text())
        if isinstance(data, dict) and "robot" in data:
            out.append(path)
    return out


def signals_hash(signals: dict[str, np.ndarray]) -> str:
    """SHA-256 over every signal's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(signals):
        a = np.ascontiguousarray(signals[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def runs(duration: float) -> list[tuple[str, ExperimentSpec]]:
    """(label, spec) for every shipped experiment and variant, shortened to ``duration`` s."""
    out = []
    for path in experiment_configs():
        out.append((path.stem, ExperimentSpec.load(path)))
    for label, (name, overrides) in VARIANTS.items():
        out.append((label, ExperimentSpec.load(CONFIGS / name).merge(overrides)))
    return [(label, spec.set("simulation.duration", duration)) for label, spec in out]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=2.0, help="seconds per run (2)")
    parser.add_argument("--only", nargs="*", help="labels to run (default: all)")
    parser.add_argument("--out", type=Path, help="write the table as JSON")
    parser.add_argument("--compare", type=Path, help="a JSON table to compare with")
    args = parser.parse_args(argv)
    table: dict[str, str] = {}
    for label, spec in runs(args.duration):
        if args.only and label not in args.only:
            continue
        t0 = time.perf_counter()
        result = spec.build().run()
        table[label] = signals_hash(result.signals)
        print(
            f"{label:34s} {table[label][:16]}  {len(result.signals):3d} signals"
            f"  {time.perf_counter() - t0:6.2f} s  stop: {result.stop_reason or '-'}",
            flush=True,
        )
    if args.out:
        args.out.write_text(json.dumps(table, indent=1) + "\n")
    if args.compare:
        old = json.loads(args.compare.read_text())
        both = [k for k in table if k in old]
        differ = [k for k in both if old[k] != table[k]]
        for k in differ:
            print(f"DIFFERS: {k}")
        print(
            f"{len(both) - len(differ)} of {len(both)} identical; new here: "
            f"{sorted(set(table) - set(old))}; missing here: {sorted(set(old) - set(table))}"
        )
        return 1 if differ else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
