"""``vservo sweep --scheduler tls://...`` on a cluster started as a lab starts one: a real
``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1 with TLS from certificate
files (a CA and certificates made here), the client's credentials given as Dask users give
them (``DASK_DISTRIBUTED__COMM__TLS__*``) or as ``--tls-ca-file/--tls-cert/--tls-key``."""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

BIN = Path(sys.executable).parent
VSERVO = str(BIN / "vservo") if (BIN / "vservo").is_file() else shutil.which("vservo")
DASK = str(BIN / "dask") if (BIN / "dask").is_file() else shutil.which("dask")
SWEEP = {
    "name": "lab",
    "base": "paper_3r.yaml",
    "overrides": {"simulation": {"duration": 0.5, "integrator": "rk4", "dt": 0.001}},
    "parameters": {"pixel_noise": {"values": [0.0, 1.0], "set": "sensing.pixel_noise"}},
    "variants": {"nominal": {}},
}
TLS_ENV = ("CA_FILE", "CLIENT__CERT", "CLIENT__KEY")
SCHEDULER = ["--protocol", "tls", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
SCHEDULER += ["--scheduler-file", "scheduler.json"]
WORKER = ["--scheduler-file", "scheduler.json", "--nthreads", "1", "--no-nanny", "--no-dashboard"]


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _authority(folder: Path, stem: str) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A self-signed CA, its certificate written to ``folder/stem.pem``."""
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(stem))
        .issuer_name(_name(stem))
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .sign(key, hashes.SHA256())
    )
    (folder / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return key, cert


def _issue(ca: tuple, folder: Path, stem: str) -> None:
    """A certificate for 127.0.0.1 (server and client use) signed by ``ca``:
    ``folder/stem.pem`` and ``folder/stem.key``."""
    ca_key, ca_cert = ca
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.timezone.utc)
    usage = [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(stem))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(
            x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
            critical=False,
        )
        .add_extension(x509.ExtendedKeyUsage(usage), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    (folder / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    (folder / f"{stem}.key").write_bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
    )


def _environment() -> dict[str, str]:
    """This environment without Dask TLS settings (each process gets its own)."""
    return {k: v for k, v in os.environ.items() if not k.startswith("DASK_DISTRIBUTED__COMM")}


@pytest.fixture(scope="module")
def lab(tmp_path_factory) -> Iterator[tuple[str, Path, set[str]]]:
    """A TLS scheduler and two workers from the dask CLI; yields the address, the folder
    with the certificates and the workers' process ids."""
    folder = tmp_path_factory.mktemp("lab")
    ca = _authority(folder, "ca")
    _issue(ca, folder, "node")  # the scheduler's and the workers' certificate
    _issue(ca, folder, "user")  # the client's
    _issue(_authority(folder, "other-ca"), folder, "stranger")  # from another CA
    tls = ["--tls-ca-file", "ca.pem", "--tls-cert", "node.pem", "--tls-key", "node.key"]
    common = dict(cwd=folder, env=_environment(), start_new_session=True, stderr=subprocess.STDOUT)
    procs = []
    try:
        with open(folder / "scheduler.log", "w") as log:
            procs.append(
                subprocess.Popen(
                    [DASK, "scheduler", *SCHEDULER, *tls],
                    stdout=log,
                    **common,
                )
            )
        deadline = time.monotonic() + 60
        while not (folder / "scheduler.json").is_file() and time.monotonic() < deadline:
            assert procs[0].poll() is None, (folder / "scheduler.log").read_text()
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written whole, but not atomically
        address = json.loads((folder / "scheduler.json").read_text())["address"]
        assert address.startswith("tls://127.0.0.1:")
        for k in range(2):
            with open(folder / f"worker{k}.log", "w") as log:
                procs.append(
                    subprocess.Popen(
                        [DASK, "worker", *WORKER, "--name", f"lab-{k}", *tls],
                        stdout=log,
                        **common,
                    )
                )
        yield address, folder, {str(proc.pid) for proc in procs[1:]}
    finally:  # no graceful shutdown to wait for: the workers would retry the scheduler
        for proc in procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _sweep(folder: Path, out: str, *args: str, **env: str) -> subprocess.Popen:
    """``vservo sweep`` of the 2-run sweep file into ``folder/out`` (started, not waited)."""
    config = folder / "sweep.yaml"
    if not config.is_file():
        config.write_text(yaml.safe_dump(SWEEP, sort_keys=False))
    return subprocess.Popen(
        [VSERVO, "sweep", str(config), "--out", str(folder / out), "--quiet", "--no-plot", *args],
        cwd=folder,
        env={**_environment(), **env},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait(proc: subprocess.Popen, timeout: float = 120) -> tuple[int, str]:
    try:
        _, stderr = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, stderr


def _records(out: Path) -> dict[str, dict]:
    """Run records without the host and timings (which legitimately differ)."""
    records = {}
    for path in sorted((out / "runs").glob("*.json")):
        record = json.loads(path.read_text())
        record.pop("host")
        for key in ("wall_time", "cpu_time"):
            record["metrics"].pop(key)
        records[path.name] = record
    return records


def test_a_sweep_on_a_tls_cluster_from_the_cli_gives_the_in_process_records(lab) -> None:
    address, folder, worker_pids = lab
    flags = ["--tls-ca-file", "ca.pem", "--tls-cert", "user.pem", "--tls-key", "user.key"]
    files = zip(TLS_ENV, flags[1::2], strict=True)
    env = {f"DASK_DISTRIBUTED__COMM__TLS__{key}": path for key, path in files}
    procs = {
        "local": _sweep(folder, "local", "--workers", "0"),
        "flags": _sweep(folder, "flags", "--scheduler", address, *flags),
        "config": _sweep(folder, "config", "--scheduler", address, **env),
    }
    for name, proc in procs.items():
        status, stderr = _wait(proc)
        assert (status, stderr) == (0, ""), name
    local = _records(folder / "local")
    assert len(local) == 2 and all(r["status"] == "ok" for r in local.values())
    assert _records(folder / "flags") == local
    assert _records(folder / "config") == local
    for out in ("flags", "config"):  # the runs ran on the lab's workers
        for path in (folder / out / "runs").glob("*.json"):
            assert json.loads(path.read_text())["host"].split(":")[-1] in worker_pids


def _closed_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_a_wrong_certificate_or_no_scheduler_is_a_one_line_error(lab) -> None:
    address, folder, _ = lab
    stranger = ["--tls-cert", "stranger.pem", "--tls-key", "stranger.key"]
    user = ["--tls-cert", "user.pem", "--tls-key", "user.key"]
    nowhere = f"tls://127.0.0.1:{_closed_port()}"
    cases = {  # started together: the unreachable one waits out the connect timeout
        "stranger": (["--scheduler", address, "--tls-ca-file", "ca.pem", *stranger], "failed"),
        "distrust": (["--scheduler", address, "--tls-ca-file", "other-ca.pem", *user], "failed"),
        "none": (["--scheduler", address], "a tls:// scheduler needs client credentials"),
        "nowhere": (["--scheduler", nowhere, "--tls-ca-file", "ca.pem", *user], "no answer"),
        "tcp": (
            ["--scheduler", address.replace("tls", "tcp"), "--tls-ca-file", "ca.pem", *user],
            "must be tls://host:port",
        ),
    }
    start = time.monotonic()
    procs = {name: _sweep(folder, name, *args) for name, (args, _) in cases.items()}
    for name, proc in procs.items():
        status, stderr = _wait(proc, timeout=60)
        lines = stderr.splitlines()
        assert status == 2 and len(lines) == 1, (name, stderr)
        scheduler = cases[name][0][1]
        assert lines[0].startswith(f"vservo: error: Dask scheduler {scheduler}: "), lines
        assert cases[name][1] in lines[0], lines
    assert time.monotonic() - start < 30  # a 5 s connect timeout, with the start-up


def test_tls_files_without_a_scheduler_are_a_one_line_error(tmp_path) -> None:
    proc = _sweep(tmp_path, "out", "--workers", "1", "--tls-ca-file", "ca.pem", "--tls-cert", "x")
    status, stderr = _wait(proc, timeout=60)
    assert status == 2
    assert stderr == (
        "vservo: error: --tls-ca-file and --tls-cert (and --tls-key) go with --scheduler\n"
    )
    assert not (tmp_path / "out").exists()
