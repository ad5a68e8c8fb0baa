"""The digital controller driving a robot in another process, over a local socket, at 1 kHz.

    python examples/socket_robot.py [--config paper_3r_camera_250hz.yaml] [--duration 2]
                                    [--realtime] [--in-process]

Two processes, as on a real arm: this one runs the controller
(``vservo.DigitalController.from_experiment``, the object the simulator itself steps); a
child process (``--serve PORT``) is the "robot": it integrates the plant one tick at a time
with the torque it receives held (RK4), reads its encoders and takes camera frames at the
config's frame rate, delivered ``latency_frames`` frames late (noise-free). Each tick the
robot sends ``[t, q, θ̇, features, area rate, capture time]`` and waits for ``τ``; the
controller answers with ``step(...)``. Messages are raw float64 over TCP on 127.0.0.1 with
Nagle off.

``--realtime`` paces the robot at the control period of wall-clock time (as hardware
would); without it the two run as fast as they can. ``--in-process`` runs the same robot
and controller without the socket (the reference the transport must not change).
Prints the final tracking error and the controller's round-trip time per tick (p50 / p99).
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from collections import deque

import numpy as np

from vservo import DigitalController, load_experiment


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


def _recv_exact(conn: socket.socket, size: int) -> bytes:
    buf = bytearray()
    while len(buf) < size:
        chunk = conn.recv(size - len(buf))
        if not chunk:
            raise ConnectionError("the other side closed the connection")
        buf += chunk
    return bytes(buf)


def serve(port: int, config: str, rate: float, ticks: int, realtime: bool) -> None:
    """The robot process: connect, then per tick send the observation and wait for τ."""
    robot = SimulatedRobot(load_experiment(config), rate)
    n = robot.n
    with socket.create_connection(("127.0.0.1", port)) as conn:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        start = time.perf_counter()
        for k in range(ticks):
            if realtime:
                while time.perf_counter() - start < k * robot.h:
                    pass
            conn.sendall(robot.observe().tobytes())
            tau = np.frombuffer(_recv_exact(conn, 8 * n), dtype=float)
            robot.advance(tau)
        conn.sendall(robot.observe().tobytes())  # the final state, for the report


def control(ctrl: DigitalController, obs: np.ndarray, n: int) -> np.ndarray:
    """One tick of the controller on an observation (see :meth:`SimulatedRobot.observe`)."""
    t, q, v = obs[0], obs[1 : 1 + n], obs[1 + n : 1 + 2 * n]
    p, a_dot, t_cap = obs[1 + 2 * n : 4 + 2 * n], obs[4 + 2 * n], obs[5 + 2 * n]
    return ctrl.step(t, q, v, p, a_dot, t_cap).tau


def run(config: str, duration: float, realtime: bool, in_process: bool) -> dict:
    """Run the loop; returns the joint trajectory, the final error and per-tick times [µs]."""
    exp = load_experiment(config)
    rate = (exp.clock.rate if exp.clock else None) or 1000.0
    ctrl = DigitalController.from_experiment(exp, rate=rate)
    n = exp.plant.n
    ticks = round(duration * rate)
    qs, costs = [], []
    size = 8 * (2 * n + 6)
    if in_process:
        robot = SimulatedRobot(exp, rate)
        for _ in range(ticks):
            obs = robot.observe()
            qs.append(obs[1 : 1 + n])
            start = time.perf_counter()
            tau = control(ctrl, obs, n)
            costs.append(time.perf_counter() - start)
            robot.advance(tau)
        final = robot.observe()
    else:
        with socket.create_server(("127.0.0.1", 0)) as server:
            port = server.getsockname()[1]
            child = subprocess.Popen(
                [sys.executable, __file__, "--serve", str(port), "--config", config]
                + ["--rate", str(rate), "--ticks", str(ticks)]
                + (["--realtime"] if realtime else [])
            )
            server.settimeout(60.0)
            conn, _ = server.accept()
            with conn:
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                last = time.perf_counter()
                for _ in range(ticks):
                    obs = np.frombuffer(_recv_exact(conn, size), dtype=float)
                    now = time.perf_counter()
                    costs.append(now - last)  # one round trip: robot tick + transport + step
                    qs.append(obs[1 : 1 + n].copy())
                    tau = control(ctrl, obs, n)
                    conn.sendall(np.ascontiguousarray(tau, float).tobytes())
                    last = time.perf_counter()
                final = np.frombuffer(_recv_exact(conn, size), dtype=float)
            if child.wait(timeout=60) != 0:
                raise RuntimeError(f"the robot process failed (exit {child.returncode})")
    t_end = final[0]
    p = final[1 + 2 * n : 4 + 2 * n]
    p_d = exp.reference(t_end)[0]
    return {
        "q": np.array(qs),
        "t_end": t_end,
        "e_xy": float(np.linalg.norm(p[:2] - p_d[:2])),
        "e_a": float(abs(p[2] - p_d[2])),
        "p50_us": float(np.percentile(np.array(costs[1:]) * 1e6, 50)),
        "p99_us": float(np.percentile(np.array(costs[1:]) * 1e6, 99)),
        "rate": rate,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="paper_3r_camera_250hz.yaml")
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--realtime", action="store_true")
    parser.add_argument("--in-process", action="store_true")
    parser.add_argument("--serve", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--rate", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--ticks", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve is not None:
        serve(args.serve, args.config, args.rate, args.ticks, args.realtime)
        return
    out = run(args.config, args.duration, args.realtime, args.in_process)
    how = "in one process" if args.in_process else "robot in another process, TCP 127.0.0.1"
    print(f"{args.config}: {out['t_end']:.3f} s at {out['rate']:g} Hz ({how})")
    print(f"final |e_xy| = {out['e_xy']:.3f} px, |e_a| = {out['e_a']:.3f} px²")
    what = "controller step" if args.in_process else "round trip per tick"
    print(f"{what}: p50 {out['p50_us']:.0f} µs, p99 {out['p99_us']:.0f} µs")


if __name__ == "__main__":
    main()
