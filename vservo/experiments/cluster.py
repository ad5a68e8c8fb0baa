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
scheduler lets connect: securing it is the cluster's owner's job. A lab's TLS cluster
(``dask scheduler --protocol tls --tls-ca-file ... --tls-cert ... --tls-key ...``) is reached
with a client certificate signed by the same CA, given as Dask users give it (the
``distributed.comm.tls`` configuration: ``DASK_DISTRIBUTED__COMM__TLS__CA_FILE``,
``..._TLS__CLIENT__CERT``, ``..._TLS__CLIENT__KEY`` or a Dask YAML file) or as files
(:func:`tls_security`, ``vservo sweep --tls-ca-file/--tls-cert/--tls-key``). A scheduler that
does not answer within :data:`CONNECT_TIMEOUT`, or a TLS handshake that fails, raises
:class:`SchedulerError` with one line saying which.
"""

from __future__ import annotations

import os
import signal
import ssl
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from vservo.experiments.section import ConfigError

__all__ = ["CONNECT_TIMEOUT", "SchedulerError", "dask_client", "local_cluster", "tls_security"]

CONNECT_TIMEOUT = 5.0
"""How long [s] a client waits for an existing scheduler (Dask's own default is 30 s)."""


class SchedulerError(ConfigError):
    """An existing scheduler cannot be reached, or the TLS handshake with it failed (the CLI
    reports it in one line, exit status 2)."""


def tls_security(ca_file: str, cert: str, key: str | None = None) -> Any:
    """Client credentials from PEM files, as ``dask scheduler`` and ``dask worker`` take
    theirs (``--tls-ca-file``, ``--tls-cert``, ``--tls-key``): the CA that signed the
    cluster's certificates, this client's certificate and its key (None: in ``cert``).

    Returns
    -------
    distributed.Security
        TLS required, the peer verified against ``ca_file``.
    """
    from distributed.security import Security

    for flag, path in (("--tls-ca-file", ca_file), ("--tls-cert", cert), ("--tls-key", key)):
        if path is not None and not Path(path).is_file():
            raise SchedulerError(f"{flag} {path}: no such file")
    return Security(
        tls_ca_file=str(ca_file),
        tls_client_cert=str(cert),
        tls_client_key=None if key is None else str(key),
        require_encryption=True,
    )


def local_cluster(n_workers: int) -> Any:
    """A Dask ``LocalCluster`` of ``n_workers`` single-threaded worker processes.

    On 127.0.0.1, TLS with temporary credentials (module docs), no dashboard and no HTTP route
    on the scheduler or the workers (Dask's HTTP servers still listen, and answer 404), and no
    statistical profiler: Dask samples every worker's stack each
    10 ms for the dashboard's profile page, which measured 4-7 % of each run's wall time.
    **Ctrl-C** reaches every process of the terminal's foreground group; only this one acts
    on it (it closes the cluster and says so in one line): each worker ignores SIGINT
    (:func:`dask_setup`, run as the workers' preload), and Dask's own log records of the
    teardown that follows are not shown (``silence_logs`` at CRITICAL): they were about 100
    lines of nanny tracebacks. A run that fails, or a worker that is lost, is in its record.
    """
    import logging
    import warnings

    import dask
    from distributed import LocalCluster

    warnings.filterwarnings("ignore", message="Port .* is already in use")
    # the nannies copy the configuration at construction and hand it to their workers
    from distributed.security import Security

    preload = [*dask.config.get("distributed.worker.preload", []), __name__]
    settings = {
        "distributed.worker.profile.enabled": False,
        "distributed.worker.preload": preload,
        # no HTTP routes: the scheduler's server (8787) answered /info, /json and the logs to
        # any local user, plain HTTP beside the TLS scheduler; the workers' answered /health
        "distributed.scheduler.http.routes": [],
        "distributed.worker.http.routes": [],
    }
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

    Raises
    ------
    SchedulerError
        ``scheduler`` did not answer within :data:`CONNECT_TIMEOUT`, or refused the
        credentials (or they it).
    """
    from distributed import Client

    if scheduler is None and workers is not None and workers < 1:
        raise ValueError(f"a local Dask cluster needs workers >= 1, got {workers}")
    cluster = None
    if scheduler is not None:
        client = _connect(scheduler, security)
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


def _connect(address: str, security: Any) -> Any:
    """A client on the scheduler at ``address``, or SchedulerError saying why not."""
    from distributed import Client

    hint = "check --tls-ca-file/--tls-cert/--tls-key or Dask's distributed.comm.tls settings"
    try:
        return Client(address, security=security, timeout=CONNECT_TIMEOUT)
    except ssl.SSLError as exc:  # raised here, before any connection: the files themselves
        reason = f"unusable TLS credentials ({exc.reason or exc}); {hint}"
    except TypeError as exc:  # a tls:// address and no credentials at all
        if "ssl_context" not in str(exc):
            raise
        reason = f"a tls:// scheduler needs client credentials; {hint}"
    except RuntimeError as exc:  # TLS credentials and a tcp:// address
        if "encryption required" not in str(exc):
            raise
        reason = "TLS credentials are given, so the address must be tls://host:port"
    except OSError as exc:
        text = " ".join(str(exc).split())
        if text.startswith("Timed out"):
            reason = f"no answer within {CONNECT_TIMEOUT:g} s (is it running, at that address?)"
        else:  # refused at the handshake: mostly a certificate one side does not trust
            reason = f"the connection failed ({text.rsplit('SSLError: ', 1)[-1]}); {hint}"
    raise SchedulerError(f"Dask scheduler {address}: {reason}")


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
