"""One run of a sweep: its experiment built from a task, run, and recorded.

:func:`run_task` is what a Dask worker (or the coordinator, with ``workers=0``) executes; it
never raises: a failed run is a record like any other.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from vservo.experiments.compare import _message
from vservo.experiments.sweep.effects import EFFECTS
from vservo.simulation.results import _jsonable


def build_run(bundle: dict[str, Any], task: dict[str, Any]):
    """The experiment of one task: the variant's spec with every parameter applied, built."""
    spec = bundle["variants"][task["variant"]]
    after = []
    for p in bundle["parameters"]:
        value = task["params"][p.name]
        if p.only is not None and task["variant"] not in p.only:
            continue
        if p.target == "effect":
            effect = EFFECTS.resolve(p.arg)()
            spec = effect.apply(spec, value, p.options)
            after.append((effect, value, p.options))
        elif p.target == "set":
            spec = spec.set(p.arg, value)
        else:
            spec = spec.scale(p.arg, value) if p.target == "scale" else spec.add(p.arg, value)
    if bundle.get("seed_path"):
        spec = spec.set(bundle["seed_path"], task["seed"])
    exp = spec.build()
    for effect, value, options in after:
        effect.after_build(exp, value, options)
    return exp


def run_task(bundle: dict[str, Any], task: dict[str, Any]) -> dict[str, Any]:
    """Run one task and return its record; never raises (a failure is a record)."""
    import socket

    from vservo.simulation.metrics import run_metrics

    start, cpu_start = time.perf_counter(), time.thread_time()
    record = {k: task[k] for k in ("index", "run_id", "variant", "point", "sample", "seed")}
    record["params"] = task["params"]
    record["host"] = f"{socket.gethostname()}:{os.getpid()}"
    try:
        exp = build_run(bundle, task)
        result = exp.run()
        if result.stop_reason == "interrupted":  # Ctrl-C / SIGTERM in this process: stop the
            raise KeyboardInterrupt  # sweep; the run is not recorded, so a resume redoes it
        record["metrics"] = run_metrics(result)
        record["status"] = "ok" if result.stop_reason is None else "stopped"
        record["message"] = result.stop_reason
        if bundle.get("results_dir"):
            results = Path(bundle["results_dir"])  # <out>/results: no link followed below <out>
            result.save(results / task["run_id"], inside=results.parent)
    except Exception as exc:  # a failed run is a record, never a crashed sweep
        record["status"] = "failed"
        record["message"] = _message(exc)
        record["metrics"] = {"success": False}
    record["metrics"]["wall_time"] = time.perf_counter() - start
    # CPU time of the thread that ran it: wall time above it is time the run waited for a core
    record["metrics"]["cpu_time"] = time.thread_time() - cpu_start
    return _jsonable(record)
