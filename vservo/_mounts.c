/* A View's kinematics: a target's points seen from a camera, both on robot frames; and the
 * sphere target's kinematics relative to a moving frame (relative_kinematics, at the end).
 *
 * Part of the optional extension vservo._kernels (declared in _kernels.c). The Python
 * reference, which tests/test_mounts.py holds this kernel to, is View.kinematics_reference in
 * vservo/model/mounts.py; the equations are in its docstring and ViewKinematics'. Everything
 * here is arithmetic on what Pinocchio's forward pass left in its data (read through views):
 *
 *   frame placements  R_f, t_f (camera frame), R_t, t_t (target frame), world;
 *   parent joints     R_j (world rotation) and m = [v; w] (spatial velocity, joint frame) of
 *                     each frame's parent joint, and the frame's arm a in that joint's frame,
 *                     so the frame's world-aligned velocity is lin = R_j (v + w x a),
 *                     omega = R_j w (Pinocchio's getFrameVelocity, LOCAL_WORLD_ALIGNED).
 *
 * Rotations arrive column-major (the memory of Pinocchio's 3 x 3 matrices), the camera's
 * rotation in its frame R_cf row-major, as vservo stores it.
 */
#include "_kernels.h"

/* column-major 3 x 3 R times x */
static void rot_mul(const double *R, const double *x, double *out) {
    for (int i = 0; i < 3; i++) out[i] = R[i] * x[0] + R[3 + i] * x[1] + R[6 + i] * x[2];
}

static void cross(const double *a, const double *b, double *out) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* a frame's world-aligned velocity (lin, omega) from its parent joint's R_j, m and its arm a */
static void frame_motion(const double *Rj, const double *m, const double *a, double *lin,
                         double *omega) {
    double w_a[3], c[3];
    cross(m + 3, a, w_a);
    for (int i = 0; i < 3; i++) c[i] = m[i] + w_a[i];
    rot_mul(Rj, c, lin);
    rot_mul(Rj, m + 3, omega);
}

/* view_kinematics(cam_rot, cam_pos, points, arm_cam, arm_tgt,
 *                 R_f, t_f, R_jc, m_c, R_t, t_t, R_jt, m_t, P, P_dot
 *                 [, J_cam, J_tgt, twist, dP_dq])
 * cam_rot (9, row-major) and cam_pos (3): the camera in its mount frame (p_cam = cam_rot
 * (r - cam_pos)); points (3N): the target's points in the target frame; arm_cam, arm_tgt (3):
 * each frame's placement translation in its parent joint's frame; R_f, t_f, R_jc, m_c and
 * R_t, t_t, R_jt, m_t as in the file's comment (rotations column-major). Writes P and P_dot
 * (3N each, row-major N x 3): the points and their velocities in the camera frame [m, m/s].
 * With the frame Jacobians J_cam, J_tgt (6 x n, LOCAL_WORLD_ALIGNED, column-major memory)
 * also the twist map T (6 x n, row-major: [v_c; w_c] = T theta_dot of the camera relative to
 * the target, camera frame) and dP_dq (3N x n, row-major: [P_i]x T_w - T_v).
 */
PyObject *view_kinematics(PyObject *self, PyObject *args) {
    Py_buffer b[15] = {{0}};
    Py_buffer bj[4] = {{0}};
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&O&O&O&O&O&O&O&O&O&O&|O&O&O&O&", KIN(b[0]), KIN(b[1]),
                          KIN(b[2]), KIN(b[3]), KIN(b[4]), KIN(b[5]), KIN(b[6]), KIN(b[7]),
                          KIN(b[8]), KIN(b[9]), KIN(b[10]), KIN(b[11]), KIN(b[12]), KOUT(b[13]),
                          KOUT(b[14]), KIN(bj[0]), KIN(bj[1]), KOUT(bj[2]), KOUT(bj[3])))
        return NULL;
    PyObject *result = NULL;
    const Py_ssize_t d = sizeof(double);
    const Py_ssize_t sizes[13] = {9, 3, -1, 3, 3, 9, 3, 9, 6, 9, 3, 9, 6};
    Py_ssize_t N = b[2].len / (3 * d), nv = bj[0].len / (6 * d);
    int ok = N >= 1 && b[2].len == 3 * N * d && b[13].len == 3 * N * d &&
             b[14].len == 3 * N * d;
    for (int k = 0; k < 13; k++)
        if (sizes[k] > 0 && b[k].len != sizes[k] * d) ok = 0;
    int jac = bj[0].len > 0;
    if (jac || bj[1].len || bj[2].len || bj[3].len)
        ok = ok && nv >= 1 && bj[0].len == 6 * nv * d && bj[1].len == 6 * nv * d &&
             bj[2].len == 6 * nv * d && bj[3].len == 3 * N * nv * d;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "view_kinematics: buffer sizes do not match");
        goto done;
    }
    const double *Rcf = b[0].buf, *pcf = b[1].buf, *pts = b[2].buf;
    const double *Rf = b[5].buf, *tf = b[6].buf, *Rt = b[9].buf, *tt = b[10].buf;
    double *P = b[13].buf, *Pd = b[14].buf;
    /* the camera: R_c = R_cf R_f^T (world -> camera), centre c = t_f + R_f p_cf */
    double Rc[9], arm_c[3], c[3], lin_c[3], w_c[3], c_dot[3], tmp[3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            Rc[3 * i + j] = Rcf[3 * i] * Rf[j] + Rcf[3 * i + 1] * Rf[3 + j] + Rcf[3 * i + 2] * Rf[6 + j];
    rot_mul(Rf, pcf, arm_c);
    for (int i = 0; i < 3; i++) c[i] = tf[i] + arm_c[i];
    frame_motion(b[7].buf, b[8].buf, b[3].buf, lin_c, w_c);
    cross(w_c, arm_c, tmp);
    for (int i = 0; i < 3; i++) c_dot[i] = lin_c[i] + tmp[i];
    double lin_t[3], w_t[3];
    frame_motion(b[11].buf, b[12].buf, b[4].buf, lin_t, w_t);
    for (Py_ssize_t k = 0; k < N; k++) {
        double arm_t[3], dd[3], rel[3], wd[3];
        rot_mul(Rt, pts + 3 * k, arm_t);
        cross(w_t, arm_t, tmp);
        for (int i = 0; i < 3; i++) {
            dd[i] = tt[i] + arm_t[i] - c[i];
            rel[i] = lin_t[i] + tmp[i] - c_dot[i];
        }
        cross(w_c, dd, wd);
        for (int i = 0; i < 3; i++) rel[i] -= wd[i];
        for (int i = 0; i < 3; i++) {
            P[3 * k + i] = Rc[3 * i] * dd[0] + Rc[3 * i + 1] * dd[1] + Rc[3 * i + 2] * dd[2];
            Pd[3 * k + i] = Rc[3 * i] * rel[0] + Rc[3 * i + 1] * rel[1] + Rc[3 * i + 2] * rel[2];
        }
    }
    if (jac) {
        const double *Jc = bj[0].buf, *Jt = bj[1].buf;
        double *T = bj[2].buf, *G = bj[3].buf;
        double e[3];
        for (int i = 0; i < 3; i++) e[i] = tt[i] - c[i];
        for (Py_ssize_t col = 0; col < nv; col++) {
            const double *jc = Jc + 6 * col, *jt = Jt + 6 * col; /* [lin (3), ang (3)] */
            double a1[3], a2[3], lin[3], ang[3], tv[3], tw[3];
            cross(arm_c, jc + 3, a1);
            cross(e, jt + 3, a2);
            for (int i = 0; i < 3; i++) {
                lin[i] = jc[i] - a1[i] - jt[i] - a2[i];
                ang[i] = jc[3 + i] - jt[3 + i];
            }
            for (int i = 0; i < 3; i++) {
                tv[i] = Rc[3 * i] * lin[0] + Rc[3 * i + 1] * lin[1] + Rc[3 * i + 2] * lin[2];
                tw[i] = Rc[3 * i] * ang[0] + Rc[3 * i + 1] * ang[1] + Rc[3 * i + 2] * ang[2];
                T[i * nv + col] = tv[i];
                T[(3 + i) * nv + col] = tw[i];
            }
            for (Py_ssize_t k = 0; k < N; k++) {
                double pw[3];
                cross(P + 3 * k, tw, pw);
                for (int i = 0; i < 3; i++) G[(3 * k + i) * nv + col] = pw[i] - tv[i];
            }
        }
    }
    result = Py_None;
    Py_INCREF(result);
done:
    for (int k = 0; k < 15; k++) PyBuffer_Release(&b[k]);
    for (int k = 0; k < 4; k++) PyBuffer_Release(&bj[k]);
    return result;
}

/* relative_kinematics(R_F, o_F, R_jF, m_F, arm_F, p_t, R_jt, m_t, arm_t, r, r_dot
 *                     [, J_F, J_t, J_r [, Jd_F, Jd_t, Jd_r]])
 * The target point p_t relative to a moving frame F (Robot._relative_kinematics_reference in
 * vservo/model/robot.py, the specification this is tested against): with d = p_t - o_F,
 * d_dot = p_t_dot - v_F,
 *   r = R_F^T d,   r_dot = R_F^T (d_dot - w_F x d),
 *   A = J_t - J_vF + [d]x J_wF,   J_r = R_F^T A,
 *   A_dot = J_t_dot - J_vF_dot + [d_dot]x J_wF + [d]x J_wF_dot,   J_r_dot = R_F^T (A_dot - [w_F]x A).
 * R_F, o_F: F's placement; R_jF, m_F, arm_F and R_jt, m_t, arm_t: each frame's parent joint
 * (world rotation, spatial velocity) and its arm, as in view_kinematics; p_t: the target
 * frame's origin. J_F, J_t (6 x n) and their rates: LOCAL_WORLD_ALIGNED frame Jacobians,
 * column-major memory. Writes r, r_dot (3) and J_r, J_r_dot (3 x n, row-major) when given.
 */
PyObject *relative_kinematics(PyObject *self, PyObject *args) {
    Py_buffer b[11] = {{0}};
    Py_buffer bj[6] = {{0}};
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&O&O&O&O&O&O&|O&O&O&O&O&O&", KIN(b[0]), KIN(b[1]),
                          KIN(b[2]), KIN(b[3]), KIN(b[4]), KIN(b[5]), KIN(b[6]), KIN(b[7]),
                          KIN(b[8]), KOUT(b[9]), KOUT(b[10]), KIN(bj[0]), KIN(bj[1]), KOUT(bj[2]),
                          KIN(bj[3]), KIN(bj[4]), KOUT(bj[5])))
        return NULL;
    PyObject *result = NULL;
    const Py_ssize_t d = sizeof(double);
    const Py_ssize_t sizes[11] = {9, 3, 9, 6, 3, 3, 9, 6, 3, 3, 3};
    int ok = 1;
    for (int k = 0; k < 11; k++)
        if (b[k].len != sizes[k] * d) ok = 0;
    Py_ssize_t nv = bj[0].len / (6 * d);
    int jac = bj[0].len > 0, jdot = bj[3].len > 0;
    if (jac)
        ok = ok && nv >= 1 && bj[0].len == 6 * nv * d && bj[1].len == 6 * nv * d &&
             bj[2].len == 3 * nv * d;
    if (jdot)
        ok = ok && jac && bj[3].len == 6 * nv * d && bj[4].len == 6 * nv * d &&
             bj[5].len == 3 * nv * d;
    if (!ok || (!jac && (bj[1].len || bj[2].len))) {
        PyErr_SetString(PyExc_ValueError, "relative_kinematics: buffer sizes do not match");
        goto done;
    }
    const double *R = b[0].buf, *oF = b[1].buf, *pt = b[5].buf;
    double *r = b[9].buf, *rd = b[10].buf;
    double vF[3], wF[3], pd[3], wt[3], dd[3], ddot[3], tmp[3];
    frame_motion(b[2].buf, b[3].buf, b[4].buf, vF, wF);
    frame_motion(b[6].buf, b[7].buf, b[8].buf, pd, wt);
    for (int i = 0; i < 3; i++) {
        dd[i] = pt[i] - oF[i];
        ddot[i] = pd[i] - vF[i];
    }
    cross(wF, dd, tmp);
    for (int i = 0; i < 3; i++) tmp[i] = ddot[i] - tmp[i];
    for (int i = 0; i < 3; i++) { /* R^T x: the columns of R (column-major) dotted with x */
        r[i] = R[3 * i] * dd[0] + R[3 * i + 1] * dd[1] + R[3 * i + 2] * dd[2];
        rd[i] = R[3 * i] * tmp[0] + R[3 * i + 1] * tmp[1] + R[3 * i + 2] * tmp[2];
    }
    if (jac) {
        const double *JF = bj[0].buf, *Jt = bj[1].buf;
        const double *JFd = jdot ? bj[3].buf : NULL, *Jtd = jdot ? bj[4].buf : NULL;
        double *Jr = bj[2].buf, *Jrd = jdot ? bj[5].buf : NULL;
        for (Py_ssize_t col = 0; col < nv; col++) {
            const double *jf = JF + 6 * col, *jt = Jt + 6 * col;
            double A[3], c1[3];
            cross(dd, jf + 3, c1);
            for (int i = 0; i < 3; i++) A[i] = jt[i] - jf[i] + c1[i];
            for (int i = 0; i < 3; i++)
                Jr[i * nv + col] = R[3 * i] * A[0] + R[3 * i + 1] * A[1] + R[3 * i + 2] * A[2];
            if (jdot) {
                const double *jfd = JFd + 6 * col, *jtd = Jtd + 6 * col;
                double Ad[3], c2[3], c3[3], c4[3];
                cross(ddot, jf + 3, c2);
                cross(dd, jfd + 3, c3);
                cross(wF, A, c4);
                for (int i = 0; i < 3; i++) Ad[i] = jtd[i] - jfd[i] + c2[i] + c3[i] - c4[i];
                for (int i = 0; i < 3; i++)
                    Jrd[i * nv + col] =
                        R[3 * i] * Ad[0] + R[3 * i + 1] * Ad[1] + R[3 * i + 2] * Ad[2];
            }
        }
    }
    result = Py_None;
    Py_INCREF(result);
done:
    for (int k = 0; k < 11; k++) PyBuffer_Release(&b[k]);
    for (int k = 0; k < 6; k++) PyBuffer_Release(&bj[k]);
    return result;
}
