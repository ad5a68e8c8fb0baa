"""Tests of vservo.experiments.cluster: the local Dask cluster and the client context."""

from __future__ import annotations

import os
import signal

import pytest
from dask.config import get as dask_config_get

from vservo.experiments.cluster import dask_client, local_cluster


def _ignores_ctrl_c() -> bool:
    return signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_local_client_has_the_workers_asked_for_without_the_profiler() -> None:
    with dask_client(workers=2) as client:
        info = client.scheduler_info()["workers"]
        assert len(info) == 2
        assert all(w["nthreads"] == 1 for w in info.values())
        # the workers are separate processes, and Dask's 10 ms stack sampler is off in them
        pids = client.run(os.getpid)
        assert len(set(pids.values())) == 2 and os.getpid() not in pids.values()
        profiling = client.run(dask_config_get, "distributed.worker.profile.enabled")
        assert list(profiling.values()) == [False, False]
        # Ctrl-C on a terminal reaches them too: they leave it to the coordinator
        assert list(client.run(_ignores_ctrl_c).values()) == [True, True]
        assert client.submit(sum, [1, 2, 3]).result() == 6
    assert client.status == "closed"


def test_client_on_an_existing_scheduler_leaves_the_cluster_running() -> None:
    with local_cluster(1) as cluster:
        address, security = cluster.scheduler_address, cluster.security
        with dask_client(scheduler=address, security=security) as client:
            assert client.submit(pow, 2, 10).result() == 1024
        assert client.status == "closed"
        assert cluster.status.name == "running"
        assert len(cluster.scheduler_info["workers"]) == 1


def test_no_local_workers_is_an_error() -> None:
    with pytest.raises(ValueError, match="needs workers >= 1, got 0"):
        with dask_client(workers=0):
            pass


def test_a_local_cluster_admits_no_client_without_its_credentials() -> None:
    """Another local user (here: other credentials, or none) cannot submit code."""
    import socket
    from urllib.parse import urlparse

    from distributed import Client
    from distributed.security import Security

    with local_cluster(1) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:")
        with pytest.raises((OSError, TimeoutError)):
            Client(address, security=Security.temporary(), timeout=3)  # a stranger's identity
        host, port = urlparse(address).hostname, urlparse(address).port
        with socket.create_connection((host, port), timeout=3) as raw:  # no TLS at all
            raw.sendall(b"\x00" * 64)
            raw.settimeout(3)
            try:
                reply = raw.recv(64)
            except (ConnectionResetError, TimeoutError):
                reply = b""
        assert reply == b"" or reply[:1] == b"\x15"  # dropped, or a TLS alert: no Dask reply
        with Client(cluster, security=cluster.security) as client:  # the owner still can
            assert client.submit(pow, 3, 3).result() == 27


def test_a_local_cluster_serves_no_http_route() -> None:
    """Dask's HTTP servers still listen, but answer nothing: on main the scheduler's gave any
    local user /info (workers, logs), /json and /metrics in plain HTTP, the workers' /health."""
    import urllib.error
    import urllib.request

    with local_cluster(1) as cluster:
        servers = [cluster.scheduler.http_server]
        ports = [s.getsockname()[1] for server in servers for s in server._sockets.values()]
        worker_ports = [
            w["services"].get("dashboard") for w in cluster.scheduler_info["workers"].values()
        ]
        ports += [p for p in worker_ports if p]
        assert ports
        for port in ports:
            for path in ("/info/main/workers.html", "/json/identity.json", "/metrics", "/health"):
                with pytest.raises(urllib.error.HTTPError) as err:
                    urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=3)
                assert err.value.code == 404, (port, path)


def test_tls_credentials_name_a_missing_file(tmp_path) -> None:
    from vservo.experiments.cluster import SchedulerError, tls_security

    (tmp_path / "ca.pem").write_text("")
    with pytest.raises(SchedulerError, match=r"^--tls-cert .*me\.pem: no such file$"):
        tls_security(tmp_path / "ca.pem", tmp_path / "me.pem")
