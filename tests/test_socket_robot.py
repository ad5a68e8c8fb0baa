"""examples/socket_robot.py as a controller server (a real subprocess, ``--listen``) and a
robot client written here from the protocol in its docstring: one session per socket, a
private socket, a per-tick fail-safe, and every malformed or out-of-range frame rejected
without an absurd torque ever being sent."""

from __future__ import annotations

import importlib.util
import socket
import stat
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vservo import DigitalController, load_experiment

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "examples" / "socket_robot.py"
CONFIG = "paper_3r_camera_250hz.yaml"
HEADER = struct.Struct("<4sHHIQd")  # the docstring's header
OBSERVATION, COMMAND, STOP = 1, 2, 3
N = 3  # the paper 3R
TAU_MAX = 200.0  # robots/paper_3r.urdf effort limit [N·m]


def _example():
    spec = importlib.util.spec_from_file_location("socket_robot", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _frame(kind: int, seq: int, t: float, values, magic=b"VSRV", version=1) -> bytes:
    payload = np.asarray(values, "<f8").tobytes()
    return HEADER.pack(magic, version, kind, len(payload), seq, t) + payload


class Client:
    """The robot side of the protocol, written from the docstring."""

    def __init__(self, path: Path) -> None:
        self.conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.conn.settimeout(20.0)
        self.conn.connect(str(path))

    def _exact(self, size: int) -> bytes:
        buf = b""
        while len(buf) < size:
            try:
                chunk = self.conn.recv(size - len(buf))
            except ConnectionResetError:
                chunk = b""
            if not chunk:
                return buf
            buf += chunk
        return buf

    def reply(self) -> tuple[int, int, float, np.ndarray] | None:
        """The next frame from the controller, or None at the end of the stream."""
        head = self._exact(HEADER.size)
        if not head:
            return None
        magic, version, kind, length, seq, t = HEADER.unpack(head)
        assert (magic, version) == (b"VSRV", 1)
        return kind, seq, t, np.frombuffer(self._exact(length), "<f8")

    def tick(self, seq: int, obs: np.ndarray) -> np.ndarray:
        """Send ``[t, q, v, p, ȧ, capture time]`` as tick ``seq``; the command it answers."""
        self.conn.sendall(_frame(OBSERVATION, seq, obs[0], obs[1:]))
        kind, seq_back, t_back, tau = self.reply()
        assert (kind, seq_back, t_back) == (COMMAND, seq, obs[0])
        return tau


def _start(tmp_path: Path, tick_timeout: float = 0.5) -> tuple[subprocess.Popen, Path]:
    """The example as a controller server, once it listens."""
    path = tmp_path / "private" / "ctl.sock"
    args = ["--listen", str(path), "--config", CONFIG, "--tick-timeout", str(tick_timeout)]
    proc = subprocess.Popen(
        [sys.executable, str(SCRIPT), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    line = proc.stdout.readline()
    if line != f"listening on {path}\n":
        proc.kill()
        pytest.fail(f"the controller did not start: {line!r} {proc.communicate()[1]}")
    return proc, path


def _finish(proc: subprocess.Popen) -> tuple[int, str, str]:
    try:
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, stdout, stderr


@pytest.fixture()
def reference():
    """The robot simulation and the controller the test compares with."""
    exp = load_experiment(CONFIG)
    return _example().SimulatedRobot(exp, 1000.0), DigitalController.from_experiment(exp, 1000.0)


def _reference_tau(ctrl: DigitalController, obs: np.ndarray) -> np.ndarray:
    t, q, v, p = obs[0], obs[1:4], obs[4:7], obs[7:10]
    return ctrl.step(t, q, v, p, obs[10], obs[11]).tau


def test_a_session_gives_the_digital_controllers_commands_and_admits_no_second_client(
    tmp_path, reference
):
    sim, ctrl = reference
    proc, path = _start(tmp_path)
    try:
        assert stat.S_IMODE(path.stat().st_mode) == 0o600  # only its user can connect
        assert stat.S_IMODE(path.parent.stat().st_mode) == 0o700
        robot = Client(path)
        for k in range(40):
            if k == 5:  # the session is taken: the socket is gone, a stranger is refused
                with pytest.raises((FileNotFoundError, ConnectionRefusedError)):
                    Client(path)
            obs = sim.observe()
            tau = robot.tick(k, obs)
            np.testing.assert_array_equal(tau, _reference_tau(ctrl, obs))
            sim.advance(tau)
        robot.conn.close()  # between frames: the end of the session
    finally:
        status, stdout, stderr = _finish(proc)
    assert status == 0, stderr
    assert stdout.splitlines()[-1] == "session over: 40 ticks"
    assert not path.exists()


def test_a_silent_robot_gets_zero_torque_within_the_tick_timeout(tmp_path, reference):
    sim, _ = reference
    proc, path = _start(tmp_path, tick_timeout=0.5)
    try:
        robot = Client(path)
        for k in range(3):
            robot.tick(k, sim.observe())
            sim.advance(np.zeros(N))
        start = time.monotonic()
        kind, seq, _, tau = robot.reply()  # the robot says nothing more
        waited = time.monotonic() - start
        assert robot.reply() is None  # then the controller closes
    finally:
        status, _, stderr = _finish(proc)
    assert (kind, seq) == (STOP, 3)
    np.testing.assert_array_equal(tau, np.zeros(N))
    assert 0.4 < waited < 3.0
    assert status == 1
    assert stderr.splitlines() == [
        "socket_robot: fail-safe (zero torque): no complete frame within the tick timeout"
    ]


def _bad(obs: np.ndarray, seq: int) -> tuple[bytes, str]:
    """Hostile variants of a good observation ``obs`` at tick ``seq`` (after ticks 0, 1, 2),
    with the reason the controller must give."""
    t, x = obs[0], obs[1:]

    def edit(index: int, value: float) -> np.ndarray:
        y = x.copy()
        y[index] = value
        return y

    return {
        "surplus bytes": (_frame(OBSERVATION, seq, t, x) + b"\x00" * 8, "surplus bytes"),
        "bad magic": (_frame(OBSERVATION, seq, t, x, magic=b"VSRX"), "bad header"),
        "bad version": (_frame(OBSERVATION, seq, t, x, version=2), "bad header"),
        "command kind": (_frame(COMMAND, seq, t, x), "kind 2"),
        "joint count": (_frame(OBSERVATION, seq, t, np.zeros(2 * 2 + 5)), "72 bytes"),
        "truncated": (_frame(OBSERVATION, seq, t, x)[:-8], "closed in the middle"),
        "NaN": (_frame(OBSERVATION, seq, t, edit(1, np.nan)), "non-finite"),
        "infinite time": (_frame(OBSERVATION, seq, np.inf, x), "non-finite"),
        "position": (_frame(OBSERVATION, seq, t, edit(0, 3.5)), "URDF's limits"),
        "velocity": (_frame(OBSERVATION, seq, t, edit(N + 1, -11.0)), "URDF's limits"),
        "sequence back": (_frame(OBSERVATION, seq - 2, t, x), f"sequence {seq - 2} after 2"),
        "sequence skip": (_frame(OBSERVATION, seq + 1, t, x), f"sequence {seq + 1} after 2"),
        "time back": (_frame(OBSERVATION, seq, t - 0.002, x), "does not increase"),
        "future frame": (_frame(OBSERVATION, seq, t, edit(-1, t + 0.001)), "capture time"),
        "torque": (_frame(OBSERVATION, seq, t, edit(2 * N, 1e4)), "over the URDF's limit"),
    }


CASES = list(_bad(np.arange(12.0), 3))


@pytest.mark.parametrize("case", CASES)
def test_a_hostile_frame_is_rejected_and_only_zero_torque_follows(tmp_path, reference, case):
    sim, ctrl = reference
    proc, path = _start(tmp_path, tick_timeout=2.0)
    replies = []
    try:
        robot = Client(path)
        for k in range(3):
            obs = sim.observe()
            tau = robot.tick(k, obs)
            np.testing.assert_array_equal(tau, _reference_tau(ctrl, obs))
            sim.advance(tau)
        data, reason = _bad(sim.observe(), 3)[case]
        robot.conn.sendall(data)
        if case == "truncated":
            robot.conn.shutdown(socket.SHUT_WR)
        while (reply := robot.reply()) is not None:
            replies.append(reply)
    finally:
        status, _, stderr = _finish(proc)
    assert [(kind, seq) for kind, seq, _, _ in replies] == [(STOP, 3)], replies
    np.testing.assert_array_equal(replies[0][3], np.zeros(N))
    assert status == 1
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("socket_robot: fail-safe (zero torque): ")
    assert reason in lines[0], lines[0]


def test_the_socket_must_be_private(tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir(mode=0o755)
    shared.chmod(0o755)
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--listen", str(shared / "ctl.sock")],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        f"socket_robot: error: {shared} must be yours with mode 0o700, not 0o755 (chmod 700)"
    ]
    assert not (shared / "ctl.sock").exists()
