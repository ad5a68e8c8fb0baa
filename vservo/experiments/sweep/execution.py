"""Running a sweep: the coordinator, in this process or over Dask distributed.

:func:`run_sweep` locks the output folder, resumes from its index, validates every variant
here, sends the remaining tasks to the workers (a bounded number in flight), stores each
record as it comes back and summarizes at the end.
"""

from __future__ import annotations

import itertools
import json
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from vservo.experiments.cluster import dask_client
from vservo.experiments.compare import _message
from vservo.experiments.output import lock_folder, make_folder
from vservo.experiments.sweep.progress import SweepProgress
from vservo.experiments.sweep.spec import Sweep
from vservo.experiments.sweep.storage import _prepare_out, _resume_index, index_row
from vservo.experiments.sweep.summary import summarize_sweep
from vservo.experiments.sweep.tasks import run_task
from vservo.files import open_append, write_atomic
from vservo.simulation.results import _jsonable


@dataclass
class SweepReport:
    """What one call of :func:`run_sweep` did."""

    out: Path
    total: int
    skipped: int  # already finished before this call (resume)
    ran: int  # finished in this call
    failed: int  # failed in this call
    wall_time: float
    workers: int
    summary: dict[str, Any]


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    retry_failed: bool = False,
    progress: TextIO | None = None,
    plot: bool = True,
    max_runs: int | None = None,
    security: Any = None,
) -> SweepReport:
    """Run (or resume) a sweep into ``out``.

    Parameters
    ----------
    workers : int, optional
        Local Dask worker processes (one thread each); default one per core. ``0`` runs in
        this process without Dask (debugging).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``); ``workers`` is ignored.
        Workers need vservo installed; they return records to this process, which writes
        them (``keep_results`` needs a folder shared with the workers).
    retry_failed : bool
        Also redo runs whose status is ``failed`` (default: finished runs are never redone).
    max_runs : int, optional
        Stop after this many new runs (for tests and benchmarks).
    security : distributed.Security, optional
        Credentials for ``scheduler`` (default: Dask's configuration).
    """
    out = make_folder(out)
    with lock_folder(out):
        return _run_locked(
            sweep,
            out,
            (workers, scheduler, security),
            force,
            retry_failed,
            progress,
            plot,
            max_runs,
        )


def _run_locked(
    sweep: Sweep,
    out: Path,
    cluster: tuple[int | None, str | None, Any],
    force: bool,
    retry_failed: bool,
    progress: TextIO | None,
    plot: bool,
    max_runs: int | None,
) -> SweepReport:
    _prepare_out(sweep, out, force)
    start = time.perf_counter()
    index = _resume_index(out, sweep)
    if retry_failed:
        index = {k: r for k, r in index.items() if r.get("status") != "failed"}
    total = sweep.n_runs()
    skipped = len(index)
    bundle = {
        "variants": sweep.variants,
        "parameters": sweep.parameters,
        "seed_path": sweep.seed_path,
        "results_dir": str(out.resolve() / "results") if sweep.keep_results else None,
    }
    done_ids = set(index)
    del index  # the coordinator keeps only ids while running; rows are re-read at the end
    pending = (t for t in sweep.tasks() if t["run_id"] not in done_ids)
    if max_runs is not None:
        pending = itertools.islice(pending, max_runs)
    invalid = _invalid_variants(sweep)
    bar = SweepProgress(total, skipped, progress)
    n_workers = 0

    def dispatch(fh) -> Iterator[dict[str, Any]]:
        """The tasks to run; those of a variant the coordinator found invalid are recorded
        as failed here, never sent to a worker."""
        for task in pending:
            if task["variant"] in invalid:
                store(_failure(task, invalid[task["variant"]]), fh)
            else:
                yield task

    def store(record: dict[str, Any], fh) -> None:
        path = out / "runs" / f"{record['run_id']}.json"
        write_atomic(path, json.dumps(record) + "\n", inside=out)
        fh.write(json.dumps(index_row(record)) + "\n")
        fh.flush()
        bar.update(record)

    with open_append(out / "index.jsonl") as fh:
        if cluster[0] == 0 and cluster[1] is None:
            for task in dispatch(fh):
                store(run_task(bundle, task), fh)
        else:
            n_workers = _run_dask(bundle, dispatch(fh), cluster, lambda r: store(r, fh))
    summary = summarize_sweep(sweep, out, plot=plot)
    return SweepReport(
        out=out,
        total=total,
        skipped=skipped,
        ran=bar.new,
        failed=bar.failed,
        wall_time=time.perf_counter() - start,
        workers=n_workers,
        summary=summary,
    )


def _failure(task: dict[str, Any], message: str) -> dict[str, Any]:
    """The record of a task that failed without a result."""
    keys = ("index", "run_id", "variant", "point", "sample", "seed", "params")
    return _jsonable(
        {
            **{k: task[k] for k in keys},
            "status": "failed",
            "message": message,
            "metrics": {"success": False},
        }
    )


def _invalid_variants(sweep: Sweep) -> dict[str, str]:
    """Variants whose config (before any swept parameter acts) is invalid, validated here on
    the coordinator before anything reaches a worker, with their error messages. (A config
    naming ``type: package.module:Class`` imports that module here too.)"""
    invalid = {}
    for name, spec in sweep.variants.items():
        try:
            spec.build()
        except Exception as exc:  # recorded as the variant's failure, like run_task does
            invalid[name] = _message(exc)
    return invalid


def _run_dask(
    bundle: dict[str, Any],
    pending: Iterator[dict[str, Any]],
    cluster: tuple[int | None, str | None, Any],
    store: Callable[[dict[str, Any]], None],
) -> int:
    from distributed import as_completed

    with dask_client(*cluster) as client:
        n_workers = len(client.scheduler_info()["workers"]) or 1
        bundle_future = client.scatter(bundle, broadcast=True)
        token = os.urandom(4).hex()
        limit = 2 * n_workers + 2  # bounded in-flight futures: flat memory in the coordinator
        tasks: dict[Any, dict[str, Any]] = {}
        queue = as_completed()

        def submit() -> bool:
            task = next(pending, None)
            if task is None:
                return False
            fut = client.submit(run_task, bundle_future, task, key=f"run-{token}-{task['run_id']}")
            tasks[fut] = task
            queue.add(fut)
            return True

        for _ in range(limit):
            if not submit():
                break
        for fut in queue:
            task = tasks.pop(fut)
            try:
                record = fut.result()
            except Exception as exc:  # the worker died (killed, out of memory, ...)
                record = _failure(task, f"worker lost: {_message(exc)}")
            fut.release()
            store(record)
            submit()
        return n_workers
