"""Dask clusters for ``vservo sweep`` and ``vservo compare``.

:func:`dask_client` gives a client either on an existing scheduler (``--scheduler ADDRESS``:
a lab's cluster, an HPC job's scheduler) or on a fresh local cluster (:func:`local_cluster`)
that lives as long as the ``with`` block. Workers need vservo installed and must reach any
folder they write results into.

**Who can use a local cluster.** A Dask scheduler runs whatever code a connected client
submits, so a plain TCP scheduler on 127.0.0.1 is open to every user of the machine. A local
cluster therefore speaks TLS with credentials made for it alone
(``distributed.Security.temporary()``: a fresh CA and key pair held in this process's memory,
mutual authentication required) and has no dashboard; a client without those credentials —
another user, another process — cannot connect. ``--scheduler ADDRESS`` trusts whatever that
scheduler lets connect: securing it is the cluster's owner's job (Dask's TLS configuration).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["dask_client", "local_cluster"]


def local_cluster(n_workers: int) -> Any:
    """A Dask ``LocalCluster`` of ``n_workers`` single-threaded worker processes.

    On 127.0.0.1, TLS with temporary credentials (module docs), no dashboard, and no
    statistical profiler: Dask samples every worker's stack each
    10 ms for the dashboard's profile page, which measured 4-7 % of each run's wall time.
    **Ctrl-C** reaches every process of the terminal's foreground group; only this one acts
    on it (it closes the cluster and says so in one line): each worker ignores SIGINT
    (:func:`dask_setup`, run as the workers' preload), and Dask's own log records of the
    teardown that follows are not shown (``silence_logs`` at CRITICAL). Before, the workers
    printed about 100 lines of nanny tracebacks (``KeyboardInterrupt``, ``CancelledError``,
    ``CommClosedError``). A run that fails, or a worker that is lost, is in that run's record.
    """
    import logging
    import warnings

    import dask
    from distributed import LocalCluster

    warnings.filterwarnings("ignore", message="Port .* is already in use")
    # the nannies copy the configuration at construction and hand it to their workers
    from distributed.security import Security

    preload = [*dask.config.get("distributed.worker.preload", []), __name__]
    settings = {"distributed.worker.profile.enabled": False, "distributed.worker.preload": preload}
    with dask.config.set(settings):
        return LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.CRITICAL,
            protocol="tls",
            security=Security.temporary(),
            host="127.0.0.1",
        )


def dask_setup(worker: Any) -> None:
    """Dask's preload hook, run in each local worker process at its start: ignore SIGINT
    (:func:`local_cluster`); the coordinator stops the workers when it is interrupted."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def dask_client(
    workers: int | None = None, scheduler: str | None = None, security: Any = None
) -> Iterator[Any]:
    """A ``distributed.Client``, closed (with its local cluster) when the block ends.

    Parameters
    ----------
    workers : int, optional
        Local worker processes; default one per core. Ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing scheduler (``tcp://host:8786``, ``tls://...``).
    security : distributed.Security, optional
        Credentials for ``scheduler`` (default: Dask's configuration).
    """
    from distributed import Client

    if scheduler is None and workers is not None and workers < 1:
        raise ValueError(f"a local Dask cluster needs workers >= 1, got {workers}")
    cluster = None
    if scheduler is not None:
        client = Client(scheduler, security=security)
    else:
        cluster = local_cluster(workers or os.cpu_count() or 1)
        client = Client(cluster, security=cluster.security)
    try:
        yield client
    finally:
        with _quiet_teardown():
            client.close()
            if cluster is not None:
                cluster.close()


@contextmanager
def _quiet_teardown() -> Iterator[None]:
    """Closing a cluster races heartbeats against closed streams, and distributed logs the
    resulting ``CommClosedError`` tracebacks at ERROR level: noise after a run that
    succeeded. Silence distributed's loggers while closing."""
    import logging

    loggers = [logging.getLogger(name) for name in ("distributed", "tornado")]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)
