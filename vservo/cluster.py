"""Dask clusters for ``vservo sweep`` and ``vservo compare``.

:func:`dask_client` gives a client either on an existing scheduler (``--scheduler ADDRESS``:
a lab's cluster, an HPC job's scheduler) or on a fresh local cluster (:func:`local_cluster`)
that lives as long as the ``with`` block. Workers need vservo installed and must reach any
folder they write results into.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["dask_client", "local_cluster"]


def local_cluster(n_workers: int) -> Any:
    """A Dask ``LocalCluster`` of ``n_workers`` single-threaded worker processes.

    No dashboard, and no statistical profiler: Dask samples every worker's stack each
    10 ms for the dashboard's profile page, which measured 4-7 % of each run's wall time.
    """
    import logging
    import warnings

    import dask
    from distributed import LocalCluster

    warnings.filterwarnings("ignore", message="Port .* is already in use")
    # the nannies copy the configuration at construction and hand it to their workers
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        return LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A ``distributed.Client``, closed (with its local cluster) when the block ends.

    Parameters
    ----------
    workers : int, optional
        Local worker processes; default one per core. Ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing scheduler (``tcp://host:8786``).
    """
    from distributed import Client

    if scheduler is None and workers is not None and workers < 1:
        raise ValueError(f"a local Dask cluster needs workers >= 1, got {workers}")
    cluster = None
    if scheduler is not None:
        client = Client(scheduler)
    else:
        cluster = local_cluster(workers or os.cpu_count() or 1)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
