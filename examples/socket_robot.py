"""The digital controller driving a robot in another process, over a Unix socket, at 1 kHz.

    python examples/socket_robot.py [--config paper_3r_camera_250hz.yaml] [--duration 2]
                                    [--realtime] [--in-process] [--tick-timeout 0.1]
    python examples/socket_robot.py --listen DIR/controller.sock   # the controller alone
    python examples/socket_robot.py --robot DIR/controller.sock    # the simulated robot alone

Two processes, as on a real arm: the controller (``vservo.DigitalController.from_experiment``,
the object the simulator itself steps) and the "robot", which integrates the plant one tick
at a time with the torque it receives held (RK4), reads its encoders and takes camera frames
at the config's frame rate, delivered ``latency_frames`` frames late (noise-free). With
neither ``--listen`` nor ``--robot`` this process is the controller and starts the robot as
a child. ``--realtime`` paces the robot at the control period of wall-clock time;
``--in-process`` runs both without the socket (the reference the transport must not change).
Prints the final tracking error and the round-trip time per tick (p50 / p99).

Protocol (version 1). Every message is one frame: a 28-byte little-endian header, then
``length`` bytes of float64 values::

    magic b"VSRV" | version u16 = 1 | kind u16 | length u32 | sequence u64 | time f64 [s]

    kind 1, OBSERVATION (robot -> controller), 2n + 5 values:
        q (n) [rad], θ̇ (n) [rad/s], features [x px, y px, a px²], ȧ [px²/s],
        capture time of the features [s]; ``time`` is the tick's time t_k.
    kind 2, COMMAND (controller -> robot), n values: τ [N·m] to hold until the next
        tick; ``sequence`` and ``time`` echo the observation's.
    kind 3, STOP (controller -> robot), n zeros: the session is over, apply zero torque.

The robot sends one observation, waits for its command, applies it, and so on; the session
ends when the robot closes the connection between frames. The controller rejects a frame
whose magic, version, kind or length is wrong, any bytes past a frame before its reply, a
non-finite number, a sequence that is not the previous one + 1 (the first is 0), a time that
does not increase, a capture time after the tick's time or before the previous one, and
joint positions or velocities outside the URDF's limits; it never sends a torque above the
URDF's effort limit (the controller's own saturation, ``actuation.torque_limit``, acts
before that check). Any of these, or no complete frame within ``--tick-timeout`` of the
previous reply, ends the session with **fail-safe = zero torque**: one STOP frame, then the
connection is closed and the process exits with status 1 and a one-line reason. Zero torque
rather than "hold": holding a pose takes a torque computed from the current state and a
model, and it is exactly the state that is missing or not trusted when this happens; zero
torque is what the drive's own safe-torque-off and brakes act on (an arm without brakes
falls under gravity: there the drive's own position hold must take over). The robot side
applies the same rule when its command is late, malformed or a STOP.

Authentication: the controller listens on a Unix socket created with mode 0600 in a
directory of mode 0700, so only its user (and root) can connect; the first connection takes
the session, and the socket file is removed at once, so a second client is refused.
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import stat
import struct
import subprocess
import sys
import tempfile
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vservo import DigitalController, load_experiment
from vservo.controllers.base import StopSimulation

MAGIC, VERSION = b"VSRV", 1
OBSERVATION, COMMAND, STOP = 1, 2, 3
HEADER = struct.Struct("<4sHHIQd")  # magic, version, kind, length [bytes], sequence, time [s]


class ProtocolError(Exception):
    """A frame, or a value in it, that the session rejects (module docs)."""


class FailSafe(Exception):
    """The session ended with zero torque (the reason is the message)."""


class SimulatedRobot:
    """The plant and an ideal camera of an experiment, advanced one control period at a time.

    Parameters
    ----------
    exp : Experiment
        Its ``plant``, ``camera``, ``target``, ``q0``/``v0`` and ``sensing`` (frame rate and
        latency; noise is not simulated here).
    rate : float
        Control rate [Hz]: the tick period is ``1 / rate``.
    """

    def __init__(self, exp, rate: float) -> None:
        self.exp = exp
        self.n = exp.plant.n
        self.h = 1.0 / rate
        self.data = exp.plant.new_data()
        self.beta = exp.target.beta_for(exp.camera)
        self.x = np.concatenate([exp.q0, exp.v0])
        self.k = 0
        sensing = exp.sensing
        frame_rate = sensing.frame_rate if sensing and sensing.frame_rate else rate
        self.ticks_per_frame = max(1, round(rate / frame_rate))
        self.latency_ticks = round(sensing.delay * rate) if sensing else 0
        self.frames: deque = deque()
        self.latest = None

    def observe(self) -> np.ndarray:
        """``[t, q, θ̇, p (3), ȧ, capture time]`` at the current tick."""
        n, t = self.n, self.k * self.h
        q, v = self.x[:n], self.x[n:]
        if self.k % self.ticks_per_frame == 0:
            kin = self.exp.plant.target_kinematics(q, v, self.data)
            p, a_dot = self.exp.camera.measure(kin.p, kin.p_dot, self.beta)
            self.frames.append((self.k + self.latency_ticks, t, p, a_dot))
            if self.latest is None:  # the scene before t = 0 is the one at t = 0
                self.latest = (t, p, a_dot)
        while self.frames and self.frames[0][0] <= self.k:
            self.latest = self.frames.popleft()[1:]
        t_cap, p, a_dot = self.latest
        return np.concatenate([[t], q, v, p, [a_dot, t_cap]])

    def advance(self, tau: np.ndarray) -> None:
        """One control period with ``tau`` held (classical RK4)."""
        n, h, plant, data = self.n, self.h, self.exp.plant, self.data

        def f(x):
            return np.concatenate([x[n:], plant.forward_dynamics(x[:n], x[n:], tau, data)])

        k1 = f(self.x)
        k2 = f(self.x + 0.5 * h * k1)
        k3 = f(self.x + 0.5 * h * k2)
        k4 = f(self.x + h * k3)
        self.x = self.x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        self.k += 1


@dataclass(frozen=True)
class Limits:
    """The URDF's joint limits [rad, rad/s, N·m] (±inf where it gives none)."""

    q_lo: np.ndarray
    q_hi: np.ndarray
    v_max: np.ndarray
    tau_max: np.ndarray

    @classmethod
    def of(cls, model) -> Limits:
        """From a Pinocchio model; every joint needs an effort limit."""

        def positive(values) -> np.ndarray:
            x = np.array(values, float)
            x[~(np.isfinite(x) & (x > 0))] = np.inf
            return x

        tau_max = positive(model.effortLimit)
        if np.isinf(tau_max).any():
            raise ValueError("the URDF gives no effort limit for some joint: refusing to drive it")
        lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
        if model.nq != model.nv:  # continuous joints: no position limits in these coordinates
            lo, hi = np.full(model.nv, -np.inf), np.full(model.nv, np.inf)
        return cls(lo, hi, positive(model.velocityLimit), tau_max)


def send_frame(conn: socket.socket, kind: int, seq: int, t: float, values: np.ndarray) -> None:
    payload = np.ascontiguousarray(values, "<f8").tobytes()
    conn.sendall(HEADER.pack(MAGIC, VERSION, kind, len(payload), seq, t) + payload)


def _recv_exact(conn: socket.socket, size: int, deadline: float, start: bool = False) -> bytes:
    """``size`` bytes before ``deadline`` (time.monotonic); b"" if the peer closed before
    the first byte of a frame (``start``)."""
    buf = bytearray()
    while len(buf) < size:
        conn.settimeout(max(deadline - time.monotonic(), 1e-6))
        try:
            chunk = conn.recv(size - len(buf))
        except TimeoutError:
            raise TimeoutError("no complete frame within the tick timeout") from None
        if not chunk:
            if start and not buf:
                return b""
            raise ProtocolError("the connection closed in the middle of a frame")
        buf += chunk
    return bytes(buf)


def recv_frame(
    conn: socket.socket, lengths: dict[int, int], timeout: float
) -> tuple[int, int, float, np.ndarray] | None:
    """The next frame ``(kind, sequence, time, values)``, checked against ``lengths`` (kind
    → payload bytes); None when the peer closed between frames."""
    deadline = time.monotonic() + timeout
    head = _recv_exact(conn, HEADER.size, deadline, start=True)
    if not head:
        return None
    magic, version, kind, length, seq, t = HEADER.unpack(head)
    if magic != MAGIC or version != VERSION:
        raise ProtocolError(f"bad header (magic {magic!r}, version {version})")
    if lengths.get(kind) != length:
        raise ProtocolError(f"kind {kind} with {length} bytes; expected {lengths}")
    values = np.frombuffer(_recv_exact(conn, length, deadline), "<f8")
    if select.select([conn], [], [], 0)[0] and conn.recv(1, socket.MSG_PEEK):
        raise ProtocolError("surplus bytes after a frame")
    if not (np.isfinite(t) and np.isfinite(values).all()):
        raise ProtocolError("a non-finite number")
    return kind, seq, t, values


class ControllerSession:
    """The controller's side of one session: every observation checked, then stepped.

    Parameters
    ----------
    ctrl : DigitalController
    limits : Limits
    """

    def __init__(self, ctrl: DigitalController, limits: Limits) -> None:
        self.ctrl, self.limits, self.n = ctrl, limits, limits.tau_max.size
        self.seq, self.t, self.p_time = -1, -np.inf, -np.inf

    def command(self, seq: int, t: float, x: np.ndarray) -> np.ndarray:
        """τ [N·m] for the observation ``x`` of tick ``seq`` at ``t`` [s]; raises
        ProtocolError for anything the module docs reject."""
        n, lim = self.n, self.limits
        q, v, p, a_dot, p_time = x[:n], x[n : 2 * n], x[2 * n : 2 * n + 3], x[-2], x[-1]
        if seq != self.seq + 1:
            raise ProtocolError(f"sequence {seq} after {self.seq}")
        if not t > self.t:
            raise ProtocolError(f"time {t!r} s does not increase (previous {self.t!r} s)")
        if not self.p_time <= p_time <= t:
            raise ProtocolError(f"capture time {p_time!r} s outside [{self.p_time!r}, {t!r}] s")
        if np.any(q < lim.q_lo) or np.any(q > lim.q_hi) or np.any(np.abs(v) > lim.v_max):
            raise ProtocolError("joint position or velocity outside the URDF's limits")
        try:
            tau = self.ctrl.step(t, q, v, p, a_dot, p_time).tau
        except StopSimulation as exc:
            raise ProtocolError(f"the controller stopped: {exc}") from None
        if not np.all(np.abs(tau) <= lim.tau_max):
            raise ProtocolError(f"torque {np.round(tau, 3).tolist()} N·m over the URDF's limit")
        self.seq, self.t, self.p_time = seq, t, p_time
        return tau


def listen(path: Path) -> socket.socket:
    """A listening Unix socket at ``path`` (mode 0600) in a directory of mode 0700 (made if
    missing); raises ValueError if the directory is open to others or ``path`` exists."""
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    info = path.parent.stat()
    if info.st_uid != os.getuid() or stat.S_IMODE(info.st_mode) != 0o700:
        mode = oct(stat.S_IMODE(info.st_mode))
        raise ValueError(f"{path.parent} must be yours with mode 0o700, not {mode} (chmod 700)")
    if path.exists() or path.is_symlink():
        raise ValueError(f"{path} exists: another controller, or a stale socket to remove")
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    umask = os.umask(0o177)
    try:
        listener.bind(str(path))
    finally:
        os.umask(umask)
    listener.listen(1)
    return listener


def serve(
    listener: socket.socket,
    ctrl: DigitalController,
    limits: Limits,
    tick_timeout: float,
    connect_timeout: float = 60.0,
) -> tuple[list[np.ndarray], list[float]]:
    """Take the first robot to connect, then answer its observations until it closes.

    Returns every observation ``[t, q, θ̇, p, ȧ, capture time]`` and when it arrived
    [s, ``time.perf_counter``]; raises FailSafe (after sending STOP) on a rejected frame or a
    timeout.
    """
    path = listener.getsockname()
    listener.settimeout(connect_timeout)
    try:
        conn, _ = listener.accept()
    except TimeoutError:
        raise FailSafe(f"no robot connected within {connect_timeout:g} s") from None
    finally:
        listener.close()
        os.unlink(path)  # the session is taken: a second client finds no socket
    session, n = ControllerSession(ctrl, limits), limits.tau_max.size
    observations, arrivals = [], []
    with conn:
        try:
            while frame := recv_frame(conn, {OBSERVATION: 8 * (2 * n + 5)}, tick_timeout):
                arrivals.append(time.perf_counter())
                _, seq, t, x = frame
                tau = session.command(seq, t, x)
                observations.append(np.concatenate([[t], x]))
                send_frame(conn, COMMAND, seq, t, tau)
        except (ProtocolError, TimeoutError, OSError) as exc:
            try:
                send_frame(conn, STOP, session.seq + 1, max(session.t, 0.0), np.zeros(n))
            except OSError:
                pass
            raise FailSafe(str(exc)) from None
    return observations, arrivals


def robot(path: str, config: str, duration: float, realtime: bool, timeout: float) -> None:
    """The robot process: per tick send the observation and apply the command it answers
    (``duration`` [s] of ticks, then one last observation for the report)."""
    exp = load_experiment(config)
    rate = (exp.clock.rate if exp.clock else None) or 1000.0
    sim, limits = SimulatedRobot(exp, rate), Limits.of(exp.plant.model)
    n, ticks = sim.n, round(duration * rate)
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn:
        conn.connect(path)
        start = time.perf_counter()
        for k in range(ticks + 1):
            if realtime:
                while time.perf_counter() - start < k * sim.h:
                    pass
            obs = sim.observe()
            send_frame(conn, OBSERVATION, k, obs[0], obs[1:])
            try:
                reply = recv_frame(conn, {COMMAND: 8 * n, STOP: 8 * n}, timeout)
            except (ProtocolError, TimeoutError) as exc:
                raise FailSafe(f"robot: {exc}") from None
            if reply is None or reply[0] == STOP:
                raise FailSafe("robot: the controller stopped the session")
            _, seq, t, tau = reply
            if seq != k or t != obs[0] or np.any(np.abs(tau) > limits.tau_max):
                raise FailSafe(f"robot: command {seq} at {t} s rejected")
            if k < ticks:
                sim.advance(tau)


def control(ctrl: DigitalController, obs: np.ndarray, n: int) -> np.ndarray:
    """One tick of the controller on an observation (see :meth:`SimulatedRobot.observe`)."""
    t, q, v = obs[0], obs[1 : 1 + n], obs[1 + n : 1 + 2 * n]
    p, a_dot, t_cap = obs[1 + 2 * n : 4 + 2 * n], obs[4 + 2 * n], obs[5 + 2 * n]
    return ctrl.step(t, q, v, p, a_dot, t_cap).tau


def run(
    config: str, duration: float, realtime: bool, in_process: bool, tick_timeout: float = 0.1
) -> dict:
    """Run the loop; returns the joint trajectory, the final error and per-tick times [µs]:
    the controller's step alone in one process, else one round trip (step, transport and
    the robot's tick)."""
    exp = load_experiment(config)
    rate = (exp.clock.rate if exp.clock else None) or 1000.0
    ctrl = DigitalController.from_experiment(exp, rate=rate)
    n = exp.plant.n
    if in_process:
        sim = SimulatedRobot(exp, rate)
        observations, costs = [], []
        for _ in range(round(duration * rate) + 1):
            observations.append(sim.observe())
            start = time.perf_counter()
            tau = control(ctrl, observations[-1], n)
            costs.append(time.perf_counter() - start)
            sim.advance(tau)
    else:
        with tempfile.TemporaryDirectory(prefix="vservo-") as private:  # mode 0700
            path = Path(private) / "controller.sock"
            listener = listen(path)
            child = subprocess.Popen(
                [sys.executable, __file__, "--robot", str(path), "--config", config]
                + ["--duration", str(duration), "--tick-timeout", str(tick_timeout)]
                + (["--realtime"] if realtime else [])
            )
            try:
                observations, arrivals = serve(
                    listener, ctrl, Limits.of(exp.plant.model), tick_timeout
                )
            finally:
                child.wait(timeout=60)
            if child.returncode != 0:
                raise FailSafe(f"the robot process failed (exit {child.returncode})")
        costs = np.diff(arrivals).tolist()
    final = observations[-1]
    t_end = final[0]
    p = final[1 + 2 * n : 4 + 2 * n]
    p_d = exp.reference(t_end)[0]
    micros = np.array(costs[1:]) * 1e6
    return {
        "q": np.array([obs[1 : 1 + n] for obs in observations[:-1]]),
        "t_end": t_end,
        "e_xy": float(np.linalg.norm(p[:2] - p_d[:2])),
        "e_a": float(abs(p[2] - p_d[2])),
        "p50_us": float(np.percentile(micros, 50)),
        "p99_us": float(np.percentile(micros, 99)),
        "rate": rate,
    }


def _listen_only(path: str, config: str, tick_timeout: float) -> None:
    """``--listen``: the controller alone, for one robot session."""
    exp = load_experiment(config)
    rate = (exp.clock.rate if exp.clock else None) or 1000.0
    ctrl = DigitalController.from_experiment(exp, rate=rate)
    listener = listen(Path(path))
    print(f"listening on {path}", flush=True)
    observations, _ = serve(listener, ctrl, Limits.of(exp.plant.model), tick_timeout)
    print(f"session over: {len(observations)} ticks", flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="paper_3r_camera_250hz.yaml")
    parser.add_argument("--duration", type=float, default=2.0, help="[s] of robot ticks")
    parser.add_argument("--realtime", action="store_true")
    parser.add_argument("--in-process", action="store_true")
    parser.add_argument(
        "--tick-timeout", type=float, default=0.1, help="[s] to wait for a frame (fail-safe)"
    )
    role = parser.add_mutually_exclusive_group()
    role.add_argument("--listen", metavar="SOCKET", help="run the controller alone")
    role.add_argument("--robot", metavar="SOCKET", help="run the simulated robot alone")
    args = parser.parse_args()
    try:
        if args.listen:
            _listen_only(args.listen, args.config, args.tick_timeout)
        elif args.robot:
            robot(args.robot, args.config, args.duration, args.realtime, args.tick_timeout)
        else:
            out = run(args.config, args.duration, args.realtime, args.in_process, args.tick_timeout)
            how = "in one process" if args.in_process else "robot in another process, Unix socket"
            print(f"{args.config}: {out['t_end']:.3f} s at {out['rate']:g} Hz ({how})")
            print(f"final |e_xy| = {out['e_xy']:.3f} px, |e_a| = {out['e_a']:.3f} px²")
            what = "controller step" if args.in_process else "round trip per tick"
            print(f"{what}: p50 {out['p50_us']:.0f} µs, p99 {out['p99_us']:.0f} µs")
    except ValueError as exc:  # a socket path that is not private, a URDF without limits
        print(f"socket_robot: error: {exc}", file=sys.stderr)
        return 2
    except (FailSafe, OSError) as exc:
        print(f"socket_robot: fail-safe (zero torque): {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
