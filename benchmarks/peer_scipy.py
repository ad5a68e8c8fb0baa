"""The speed peer: the paper scenario written straightforwardly in numpy + scipy, against vservo.

    python benchmarks/peer_scipy.py [--repeats 3]

The peer is what a careful user writes without vservo: one numpy right-hand side of the whole
closed loop (Pinocchio for the plant's forward kinematics, Jacobian and ABA; the paper's
camera, observer, adaptation with the corrected a_z law and norm projection, and its
6-parameter Slotine-Li regressor, all from the equations; ``u̇`` by a central difference along
the known rates), integrated by ``scipy.integrate.solve_ivp(method="RK23", rtol=atol=1e-4)``.
Both are run as whole processes (``python -c ...`` / ``vservo run --quiet``), alternately,
and the script prints their wall times, the ratio, and each one's RMS ‖e_xy‖ over the last
10 s, which must agree to 0.01 px for the comparison to mean anything (it exits 1 otherwise).
It also prints the machine's reference operation (one numpy add of two 3-vectors).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# ----------------------------------------------------------------------------- the peer
F, BETA, L2, L3 = 581.816, 0.1, 0.26, 0.26
K_K, K_O, K_D = 2.0, 4.0, 2.0
G_PERP = np.array([0.6, 0.6, 0.2, 0.2])
G_Z = np.array([3e-6, 6e-6])
B_PERP, B_Z = (2.0, 28.28), (0.03, 0.13)
A_PERP0, A_Z0 = [-5.67, -4.35, 9.82, 7.53], [0.027, 0.021]
A_D0 = [0.166, 0.302, 0.011, 0.0114, 10.36, 0.4136]
OMEGA = np.array([[math.pi / 5, math.pi / 5, 0.1], [1.5 * math.pi / 5, 1.5 * math.pi / 5, 0.0]])
AMP = np.array([[30.0, 30.0, 3.0], [30.0, 30.0, 0.0]])
PHASE = np.array([[0.0, 1.6, 0.0], [0.0, 1.6, 0.0]])
OFFSET = np.array([210.0, -60.0, 95.0])


def reference(t):
    arg = OMEGA * t + PHASE
    return (
        OFFSET + (AMP * np.sin(arg)).sum(0),
        (AMP * OMEGA * np.cos(arg)).sum(0),
        -(AMP * OMEGA**2 * np.sin(arg)).sum(0),
    )


def regressors(q, zeta):
    """Y⊥ (2×4) and Y_z (2,) of the paper's 3R, camera above (R = R_x(π))."""
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    c23, s23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
    A2, A3 = s2 * zeta[1], s23 * (zeta[1] + zeta[2])
    B2, B3 = c2 * zeta[0], c23 * zeta[0]
    W = np.array(
        [[-c1 * A2 - s1 * B2, -c1 * A3 - s1 * B3], [-s1 * A2 + c1 * B2, -s1 * A3 + c1 * B3]]
    )
    OW = np.array([-W[1], W[0]])
    Y_perp = np.diag([1.0, -1.0]) @ np.hstack([W, OW])
    Y_z = -np.array([c2 * zeta[1], c23 * (zeta[1] + zeta[2])])
    return Y_perp, Y_z


def project(a, g, lower, upper):
    ag, n2 = a @ g, a @ a
    if (ag > 0 and n2 >= upper**2) or (ag < 0 and n2 <= lower**2):
        return g - ag / n2 * a
    return g


def kinematic_law(t, q, v, p_xy, a, a_dot, p_xyo, a_perp, a_z):
    """u and the observer/adaptation rates (corrected a_z law, Euclidean projection)."""
    p_d, p_d_dot, _ = reference(t)
    cols = [regressors(q, e) for e in np.eye(3)]
    J_perp = np.column_stack([Yp @ a_perp for Yp, _ in cols])
    j_z = np.array([Yz @ a_z for _, Yz in cols])
    sa = math.sqrt(a)
    J = np.vstack([sa * (J_perp - np.outer(p_xyo, j_z)), -2 * a * sa * j_z])
    nu = p_d_dot - K_K * (np.append(p_xyo, a) - p_d)
    u = np.linalg.solve(J, nu)
    e_xy, e_a, e_o = p_xy - p_d[:2], a - p_d[2], p_xyo - p_xy
    Yp_u, Yz_u = regressors(q, u)
    p_xyo_dot = sa * (Yp_u @ a_perp - (p_xy + e_xy) * (Yz_u @ a_z)) - K_O * e_o + K_K * e_xy
    g_perp = G_PERP * (sa * (Yp_u.T @ (e_xy - e_o)))
    g_z = -G_Z * (Yz_u * (sa * (p_xy @ (e_xy - e_o)) + 2 * a * sa * e_a))
    return u, p_xyo_dot, project(a_perp, g_perp, *B_PERP), project(a_z, g_z, *B_Z)


def slotine_li_regressor(q, v, w, b):
    """The paper's 6-parameter Y_d(q, v, v_r = w, a_r = b) with the Christoffel C."""
    c2, s2, c3, s3 = math.cos(q[1]), math.sin(q[1]), math.cos(q[2]), math.sin(q[2])
    c23, s23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
    s223 = math.sin(2 * q[1] + q[2])
    P, Q, R = v[0] * w[1] + v[1] * w[0], v[0] * w[2] + v[2] * w[0], v[0] * w[0]
    return np.array(
        [
            [b[0], c2 * c2 * b[0] - c2 * s2 * P, c23 * c23 * b[0] - c23 * s23 * (P + Q),
             2 * c2 * c23 * b[0] - s223 * P - c2 * s23 * Q, 0.0, 0.0],
            [0.0, b[1] + c2 * s2 * R, b[1] + b[2] + c23 * s23 * R,
             c3 * (2 * b[1] + b[2]) + s223 * R - s3 * (v[1] * w[2] + v[2] * w[1] + v[2] * w[2]),
             c2, c23],
            [0.0, 0.0, b[1] + b[2] + c23 * s23 * R, c3 * b[1] + c2 * s23 * R + s3 * v[1] * w[1],
             0.0, c23],
        ]
    )  # fmt: skip


def peer_run() -> dict:
    """Integrate the paper scenario (30 s); return the RMS errors over the last 10 s."""
    import pinocchio as pin
    from scipy.integrate import solve_ivp

    urdf = Path(__file__).resolve().parents[1] / "robots" / "paper_3r.urdf"
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    frame = model.getFrameId("target")
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def measure(q, v):
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        p = data.oMf[frame].translation
        J = pin.computeFrameJacobian(model, data, q, frame, lwa)[:3]
        X, Y, Z = p[0], -p[1], 1.0 - p[2]  # R = R_x(π), camera 1 m above the shoulder
        Z_dot = -(J @ v)[2]
        a = (BETA * Z) ** -2  # eq. (7); its rate is the measured area rate (Remark 4)
        return np.array([F * X / Z, F * Y / Z]), a, -2.0 * a * Z_dot / Z

    def rhs(t, x):
        q, v, p_xyo, a_perp, a_z, a_d = x[:3], x[3:6], x[6:8], x[8:12], x[12:14], x[14:]
        p_xy, a, a_dot = measure(q, v)
        u, p_xyo_dot, a_perp_dot, a_z_dot = kinematic_law(
            t, q, v, p_xy, a, a_dot, p_xyo, a_perp, a_z
        )
        h = 1e-6  # u̇ by a central difference along the known rates (no image velocity)
        plus = kinematic_law(t + h, q + h * v, v, p_xy, a + h * a_dot, a_dot, p_xyo + h *
                             p_xyo_dot, a_perp + h * a_perp_dot, a_z + h * a_z_dot)[0]  # fmt: skip
        minus = kinematic_law(t - h, q - h * v, v, p_xy, a - h * a_dot, a_dot, p_xyo - h *
                              p_xyo_dot, a_perp - h * a_perp_dot, a_z - h * a_z_dot)[0]  # fmt: skip
        u_dot = (plus - minus) / (2 * h)
        sigma = v - u
        Y = slotine_li_regressor(q, v, u, u_dot)
        tau = Y @ a_d - K_D * sigma
        q_ddot = pin.aba(model, data, q, v, tau)
        return np.concatenate([v, q_ddot, p_xyo_dot, a_perp_dot, a_z_dot, -(Y.T @ sigma)])

    q0 = np.array([0.0, -math.pi / 4, math.pi / 2])
    x0 = np.concatenate([q0, np.zeros(3), [210.0, 0.0], A_PERP0, A_Z0, A_D0])
    t_eval = np.arange(3001) * 0.01
    sol = solve_ivp(rhs, (0.0, 30.0), x0, method="RK23", rtol=1e-4, atol=1e-4, t_eval=t_eval)
    late = t_eval >= 20.0 - 1e-9
    e_xy, e_a = [], []
    for k in np.flatnonzero(late):
        q, v = sol.y[:3, k], sol.y[3:6, k]
        p_xy, a, _ = measure(q, v)
        p_d = reference(t_eval[k])[0]
        e_xy.append(np.linalg.norm(p_xy - p_d[:2]))
        e_a.append(a - p_d[2])
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    return {"rms_exy": rms(e_xy), "rms_ea": rms(e_a), "rhs_evaluations": int(sol.nfev)}


# ----------------------------------------------------------------------------- the benchmark
def _timed(cmd: list[str]) -> tuple[float, str]:
    start = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return time.perf_counter() - start, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    from vservo.reports.bench import (
        reference_op_us,  # here: the peer's own process never imports vservo
    )

    ref = reference_op_us()
    print(f"reference operation: one numpy add of two 3-vectors = {ref:.2f} µs")
    here = Path(__file__).resolve()
    peer_cmd = [sys.executable, "-c", f"import json, runpy; m = runpy.run_path({str(here)!r}); "
                "print(json.dumps(m['peer_run']()))"]  # fmt: skip
    vservo = str(Path(sys.executable).with_name("vservo"))
    peers, ours = [], []
    for _ in range(args.repeats):
        dt, out = _timed(peer_cmd)
        peers.append(dt)
        peer = json.loads(out.strip().splitlines()[-1])
        with tempfile.TemporaryDirectory() as folder:
            dt, _ = _timed([vservo, "run", "paper_3r.yaml", "--quiet", "--force", "--out", folder])
            ours.append(dt)
            mine = json.loads((Path(folder) / "summary.json").read_text())
    p, v = statistics.median(peers), statistics.median(ours)
    print(f"peer  (numpy rhs + solve_ivp RK23, 1e-4): {p:.2f} s whole process (median of "
          f"{args.repeats}), {peer['rhs_evaluations']} rhs evaluations, "
          f"RMS ‖e_xy‖ {peer['rms_exy']:.4f} px, |e_a| {peer['rms_ea']:.4f} px²")  # fmt: skip
    print(f"vservo (vservo run --quiet, shipped adaptive): {v:.2f} s whole process, "
          f"{mine['rhs_evaluations']} rhs evaluations, RMS ‖e_xy‖ {mine['rms_exy_window']:.4f} "
          f"px, |e_a| {mine['rms_ea_window']:.4f} px²")  # fmt: skip
    print(f"ratio peer / vservo: {p / v:.2f}x")
    if abs(peer["rms_exy"] - mine["rms_exy_window"]) > 0.01:
        print("the two disagree by more than 0.01 px: the comparison is void")
        sys.exit(1)


if __name__ == "__main__":
    main()
