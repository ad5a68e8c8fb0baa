"""Instructions per call of the two hot paths, counted by valgrind: figures that do not drift
with the machine's load, so two versions can be compared on a busy host.

For each path, runs a child interpreter under ``valgrind --tool=callgrind`` twice, with 1 and
with ``1 + N`` calls, and prints ``(count(1 + N) − count(1)) / N``: the paper 3R's compiled
right-hand side (``rhs``) and the Panda's 1 kHz digital-controller tick (``tick``)::

    python benchmarks/instruction_counts.py                    # this interpreter's vservo
    python benchmarks/instruction_counts.py --python OLD/bin/python   # another install's

BLAS threads are pinned to one (their spinning would be counted). Needs ``valgrind``; each
child takes about a minute.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile

CHILD = r"""
import sys
import numpy as np
from vservo.experiments.experiment import load_experiment

what, n = sys.argv[1], int(sys.argv[2])
if what == "rhs":
    runner = load_experiment("paper_3r.yaml").runner()
    x = runner.initial_state()
    for _ in range(n):
        runner.rhs(0.1, x)
else:
    from vservo.simulation.digital import DigitalController

    exp = load_experiment("panda_camera_only.yaml")
    controller = DigitalController.from_experiment(exp, rate=1000.0)
    q, v = exp.q0.copy(), np.zeros(exp.plant.n)
    s, a_dot, _ = exp.runner().sensor.measure(q, v)
    for k in range(n):
        controller.step(k * 1e-3, q, v, s, a_dot)
"""


def count(python: str, what: str, calls: int) -> int:
    """Instructions callgrind collects for a child making ``calls`` calls of ``what``."""
    with tempfile.TemporaryDirectory() as folder:
        script = os.path.join(folder, "child.py")
        with open(script, "w") as f:
            f.write(CHILD)
        proc = subprocess.run(
            ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", python, script,
             what, str(calls)],
            capture_output=True, text=True, cwd=folder, check=False,
            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
        )  # fmt: skip
    found = re.search(r"Collected\s*:\s*(\d+)", proc.stderr)
    if proc.returncode != 0 or found is None:
        raise SystemExit(f"valgrind run failed ({what}, {calls} calls):\n{proc.stderr[-2000:]}")
    return int(found.group(1))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--python", default=sys.executable, help="the interpreter to measure")
    parser.add_argument("--calls", type=int, default=1000, help="calls counted (1000)")
    parser.add_argument("--only", choices=("rhs", "tick"), help="one path only")
    args = parser.parse_args(argv)
    for what in ("rhs", "tick") if args.only is None else (args.only,):
        base = count(args.python, what, 1)
        more = count(args.python, what, 1 + args.calls)
        print(f"{what:5s} {(more - base) / args.calls:10,.0f} instructions per call", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
