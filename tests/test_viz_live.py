"""The live viewer: a loopback-only meshcat server that is gone after SIGTERM (or a killed parent).

Runs ``python -m vservo.cli replay RESULT --viz`` in a subprocess, checks with psutil that its
meshcat server listens on 127.0.0.1 only, loads the live page in headless chromium (waiting
for the meshes, pitfall 6), then sends SIGTERM and checks that no server process or port is
left. A missing chromium fails (see test_viz_html.py).
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from test_viz_html import JS_COUNT_MESHES, browser_context  # noqa: F401  (fixture)

from vservo.experiments.experiment import load_experiment

STARTUP = 60.0  # s, generous for a loaded CI machine


@pytest.fixture(scope="module")
def saved_paper(tmp_path_factory) -> Path:
    exp = load_experiment()
    exp.duration = 1.0
    return exp.run().save(tmp_path_factory.mktemp("live") / "run")


def start_viewer(folder: Path, *extra: str) -> tuple[subprocess.Popen, str]:
    """Start the CLI viewer; returns (process, web URL) once the URL is printed."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "vservo.cli", "replay", str(folder), "--viz", *extra],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    fd = proc.stderr.fileno()
    deadline, text = time.monotonic() + STARTUP, b""
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.5)
        if ready:
            chunk = os.read(fd, 4096)
            if not chunk:
                break
            text += chunk
            for line in text.decode("utf-8", "replace").splitlines():
                if "viewer at " in line:
                    return proc, line.split("viewer at ", 1)[1].split()[0]
        elif proc.poll() is not None:
            break
    proc.kill()
    pytest.fail(f"the viewer printed no URL: {text.decode('utf-8', 'replace')}")


def server_of(proc: subprocess.Popen) -> psutil.Process:
    children = [
        c
        for c in psutil.Process(proc.pid).children(recursive=True)
        if "vservo.viz.server" in " ".join(c.cmdline())
    ]
    assert len(children) == 1, children
    return children[0]


def listening(pid: int) -> list:
    return [
        c
        for c in psutil.Process(pid).net_connections(kind="inet")
        if c.status == psutil.CONN_LISTEN
    ]


def port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def released(port: int, timeout: float) -> bool:
    """The port stops accepting connections within ``timeout`` [s].

    A zombie thread-group leader can still have live threads holding sockets for a moment,
    so a process that looks gone is not yet proof that its ports are closed.
    """
    deadline = time.monotonic() + timeout
    while port_open(port):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def gone(pid: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.1)
    return False


def test_live_viewer_binds_loopback_renders_and_dies_on_sigterm(saved_paper, browser_context):  # noqa: F811
    proc, url = start_viewer(saved_paper, "--speed", "4")
    try:
        assert url.startswith("http://127.0.0.1:")
        server = server_of(proc)
        sockets = listening(server.pid)
        ports = {c.laddr.port for c in sockets}
        web_port = int(url.split(":")[2].split("/")[0])
        assert web_port in ports and len(ports) == 2  # web + zmq
        assert {c.laddr.ip for c in sockets} == {"127.0.0.1"}, sockets
        page = browser_context.new_page()
        try:
            page.goto(url)
            page.wait_for_function(f"({JS_COUNT_MESHES})() >= 10", timeout=30_000)
        finally:
            page.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=15) == 0
        assert gone(server.pid, 5.0), "the meshcat server outlived SIGTERM"
        for port in ports:
            assert released(port, 3.0), f"port {port} still open after SIGTERM"
    finally:
        if proc.poll() is None:
            proc.kill()


def test_server_exits_when_its_parent_is_killed(saved_paper):
    proc, _ = start_viewer(saved_paper)
    try:
        server = server_of(proc)
        ports = {c.laddr.port for c in listening(server.pid)}
        proc.kill()  # SIGKILL: no finally runs in the client
        proc.wait(timeout=5)
        assert gone(server.pid, 5.0), "the meshcat server outlived its killed parent"
        for port in ports:
            assert released(port, 3.0), f"port {port} still open after the parent was killed"
    finally:
        if proc.poll() is None:
            proc.kill()
