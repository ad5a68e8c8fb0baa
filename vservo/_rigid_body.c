/* Slotine-Li (21)-(22) on any tree of 1-DoF joints, without forming the regressor.
 *
 * Part of the optional extension vservo._kernels (declared in _kernels.c). The torque
 * tau = Y a_hat - K_D sigma and the update a_dot = -gamma Y^T sigma need Y only through the
 * product Y pi (a spatial force per body, accumulated towards the root: a Newton-Euler pass
 * with the estimated parameters) and the products Y^T sigma (per body, its 6 x 10 body
 * regressor transposed onto the spatial motion that joint velocities sigma give it). Both are
 * O(n); Pinocchio's computeJointTorqueRegressor, twice for the polarized Slotine-Li form, builds
 * the n x 10n matrix instead. The Python reference is FullInertial.regressor (Pinocchio's
 * regressor), which tests/test_rigid_body.py holds this kernel to.
 *
 * Conventions are Pinocchio's: spatial motion [v; w] and force [f; n] in each joint's frame,
 * liMi = (R, p) the joint's placement in its parent's frame (x_parent = R x + p), the body's
 * 10 parameters [m, m c, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] about the joint frame's origin.
 * The Slotine-Li regressor is the polarized one (FullInertial's docs):
 *   Y_SL = Y(q, (v + u)/2, u_dot; gravity) - Y(q, (v - u)/2, 0; no gravity).
 *
 * The tree, packed by vservo.model.dynamic_regressors.kinematic_tree (float64):
 *   [n, g_x, g_y, g_z] then per joint i = 1..n (parents first) TREE_RECORD numbers:
 *   [parent (0: the base), kind (0 revolute, 1 prismatic), idx_v, axis (3), R0 (9, row-major),
 *   p0 (3)], with liMi = (R0, p0) * the joint's own motion about / along its unit axis.
 */
#include "_kernels.h" /* MAXJ, MAXD and the buffer converters */
#include <math.h>

#define TREE_RECORD 18 /* numbers per joint in the packed tree */

static void cross3(const double *a, const double *b, double *out) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* motion m (parent frame) seen in the child frame: [R^T (v - p x w); R^T w] */
static void motion_act_inv(const double *R, const double *p, const double *m, double *out) {
    double c[3], d[3];
    cross3(p, m + 3, c);
    for (int k = 0; k < 3; k++) d[k] = m[k] - c[k];
    for (int k = 0; k < 3; k++) {
        out[k] = R[k] * d[0] + R[3 + k] * d[1] + R[6 + k] * d[2];
        out[3 + k] = R[k] * m[3] + R[3 + k] * m[4] + R[6 + k] * m[5];
    }
}

/* force f (child frame) added to acc in the parent frame: [R f; R n + p x R f] */
static void force_act_add(const double *R, const double *p, const double *f, double *acc) {
    double Rf[3], Rn[3], c[3];
    for (int k = 0; k < 3; k++) {
        Rf[k] = R[3 * k] * f[0] + R[3 * k + 1] * f[1] + R[3 * k + 2] * f[2];
        Rn[k] = R[3 * k] * f[3] + R[3 * k + 1] * f[4] + R[3 * k + 2] * f[5];
    }
    cross3(p, Rf, c);
    for (int k = 0; k < 3; k++) {
        acc[k] += Rf[k];
        acc[3 + k] += Rn[k] + c[k];
    }
}

/* motion cross product [v; w] x [v2; w2] = [w x v2 + v x w2; w x w2], added to acc */
static void motion_cross_add(const double *m, const double *m2, double *acc) {
    double a[3], b[3], c[3];
    cross3(m + 3, m2, a);
    cross3(m, m2 + 3, b);
    cross3(m + 3, m2 + 3, c);
    for (int k = 0; k < 3; k++) {
        acc[k] += a[k] + b[k];
        acc[3 + k] += c[k];
    }
}

/* one pass of one body, added with weight w (+1 or -1) to its force f (6) and to phi (10):
 * f += w Yb(v, a) pi and phi += w Yb(v, a)^T psi, with Yb the 6 x 10 body regressor,
 * Yb pi = I a + v x* (I v) for the parameters pi = [m, h = m c, I_o]; with a~ = a_lin + w x v_lin:
 *   f_lin = m a~ + alpha x h + w x (w x h),   n = I_o alpha + w x (I_o w) + h x a~
 * and its gradient in pi of psi . f:
 *   m: psi_lin . a~,   h: psi_lin x alpha + (psi_lin . w) w - |w|^2 psi_lin + a~ x psi_ang,
 *   I_o: the symmetric products of (psi_ang, alpha) and (psi_ang x w, w) */
static void body_pass(const double *v, const double *a, const double *pi, const double *psi,
                      double w, double *f, double *phi) {
    const double *om = v + 3, *al = a + 3, *h = pi + 1, *I = pi + 4, *pl = psi, *pa = psi + 3;
    double at[3], t[3], ah[3], wh[3], wwh[3], Ia[3], Iw[3], wIw[3], ha[3];
    cross3(om, v, t);
    for (int k = 0; k < 3; k++) at[k] = a[k] + t[k];
    /* I_o as [[I0, I1, I3], [I1, I2, I4], [I3, I4, I5]] */
    Ia[0] = I[0] * al[0] + I[1] * al[1] + I[3] * al[2];
    Ia[1] = I[1] * al[0] + I[2] * al[1] + I[4] * al[2];
    Ia[2] = I[3] * al[0] + I[4] * al[1] + I[5] * al[2];
    Iw[0] = I[0] * om[0] + I[1] * om[1] + I[3] * om[2];
    Iw[1] = I[1] * om[0] + I[2] * om[1] + I[4] * om[2];
    Iw[2] = I[3] * om[0] + I[4] * om[1] + I[5] * om[2];
    cross3(al, h, ah);
    cross3(om, h, wh);
    cross3(om, wh, wwh);
    cross3(om, Iw, wIw);
    cross3(h, at, ha);
    for (int k = 0; k < 3; k++) {
        f[k] += w * (pi[0] * at[k] + ah[k] + wwh[k]);
        f[3 + k] += w * (Ia[k] + wIw[k] + ha[k]);
    }
    double pw = pl[0] * om[0] + pl[1] * om[1] + pl[2] * om[2];
    double ww = om[0] * om[0] + om[1] * om[1] + om[2] * om[2];
    double pxa[3], axp[3], x[3];
    cross3(pl, al, pxa);
    cross3(at, pa, axp);
    phi[0] += w * (pl[0] * at[0] + pl[1] * at[1] + pl[2] * at[2]);
    for (int k = 0; k < 3; k++) phi[1 + k] += w * (pxa[k] + pw * om[k] - ww * pl[k] + axp[k]);
    cross3(pa, om, x);
    phi[4] += w * (pa[0] * al[0] + x[0] * om[0]);
    phi[5] += w * (pa[0] * al[1] + pa[1] * al[0] + x[0] * om[1] + x[1] * om[0]);
    phi[6] += w * (pa[1] * al[1] + x[1] * om[1]);
    phi[7] += w * (pa[0] * al[2] + pa[2] * al[0] + x[0] * om[2] + x[2] * om[0]);
    phi[8] += w * (pa[1] * al[2] + pa[2] * al[1] + x[1] * om[2] + x[2] * om[1]);
    phi[9] += w * (pa[2] * al[2] + x[2] * om[2]);
}

/* out = -gamma phi for gamma d x d (row-major), or its diagonal when `diagonal` */
static void gamma_product(const double *G, int diagonal, const double *phi, Py_ssize_t d, double *out) {
    if (diagonal) {
        for (Py_ssize_t r = 0; r < d; r++) out[r] = -(G[r] * phi[r]);
        return;
    }
    for (Py_ssize_t r = 0; r < d; r++) {
        double s = 0.0;
        for (Py_ssize_t k = 0; k < d; k++) s += G[r * d + k] * phi[k];
        out[r] = -s;
    }
}

/* slotine_li_tree(tree, columns, u, u_dot, K_D, gamma, tau, sigma, q, v, a_hat, a_dot):
 * sigma = v - u (written), tau = Y a_hat - K_D sigma and a_dot = -gamma Y^T sigma with Y the
 * polarized Slotine-Li regressor of the packed tree, its columns `columns` (int64, ascending:
 * the base parameters' selection; empty: all 10 n); gamma d x d, or its diagonal (d numbers);
 * the arguments a caller can bind once come first */
PyObject *slotine_li_tree(PyObject *self, PyObject *args) {
    Py_buffer bt, bc, bu, bud, bK, bG, btau, bs, bq, bv, ba, bad;
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&O&O&O&O&O&O&O&", KIN(bt), KINDEX(bc), KIN(bu), KIN(bud),
                          KIN(bK), KIN(bG), KOUT(btau), KOUT(bs), KIN(bq), KIN(bv), KIN(ba),
                          KOUT(bad)))
        return NULL;
    PyObject *result = NULL;
    const Py_ssize_t dd = sizeof(double), ll = sizeof(long long);
    const double *tree = bt.buf;
    /* the joint count, checked before the cast (a NaN or a huge number is refused) */
    Py_ssize_t n = bt.len >= 4 * dd && tree[0] >= 1 && tree[0] <= MAXJ ? (Py_ssize_t)tree[0] : -1;
    Py_ssize_t d = ba.len / dd;
    Py_ssize_t nc = bc.len / ll, D = 10 * n;
    const long long *cols = bc.buf;
    int ok = n >= 1 && n <= MAXJ && bt.len == (4 + TREE_RECORD * n) * dd &&
             bc.len % ll == 0 && d >= 1 && d <= MAXD && (nc == 0 ? d == D : nc == d) &&
             bu.len == n * dd && bud.len == n * dd && bK.len == n * n * dd &&
             (bG.len == d * d * dd || bG.len == d * dd) && btau.len == n * dd && bs.len == n * dd &&
             bq.len == n * dd && bv.len == n * dd && ba.len == d * dd && bad.len == d * dd;
    for (Py_ssize_t k = 0; ok && k < nc; k++)
        ok = cols[k] >= (k ? cols[k - 1] + 1 : 0) && cols[k] < D;
    for (Py_ssize_t i = 1; ok && i <= n; i++) {
        const double *rec = tree + 4 + TREE_RECORD * (i - 1);
        ok = rec[0] >= 0 && rec[0] < i && (rec[1] == 0 || rec[1] == 1) && rec[2] >= 0 &&
             rec[2] < n;
    }
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "slotine_li_tree: buffer sizes or tree do not match");
        goto done;
    }
    const double *u = bu.buf, *ud = bud.buf, *K = bK.buf, *G = bG.buf, *q = bq.buf,
                 *vel = bv.buf, *ah = ba.buf;
    double *tau = btau.buf, *sg = bs.buf, *adot = bad.buf;
    /* index 0 is the base: at rest, accelerating by -g in the gravity pass */
    double Rs[MAXJ + 1][9], ps[MAXJ + 1][3], S[MAXJ + 1][6];
    double vg[MAXJ + 1][6], ag[MAXJ + 1][6], v0[MAXJ + 1][6], a0[MAXJ + 1][6];
    double psi[MAXJ + 1][6], F[MAXJ + 1][6], pi[10 * MAXJ], phi[10 * MAXJ];
    memset(vg[0], 0, sizeof vg[0]);
    memset(v0[0], 0, sizeof v0[0]);
    memset(a0[0], 0, sizeof a0[0]);
    memset(psi[0], 0, sizeof psi[0]);
    memset(ag[0], 0, sizeof ag[0]);
    for (int k = 0; k < 3; k++) ag[0][k] = -tree[1 + k];
    for (Py_ssize_t k = 0; k < n; k++) sg[k] = vel[k] - u[k];
    if (nc) {
        memset(pi, 0, D * sizeof(double));
        for (Py_ssize_t k = 0; k < d; k++) pi[cols[k]] = ah[k];
    } else {
        memcpy(pi, ah, D * sizeof(double));
    }
    for (Py_ssize_t i = 1; i <= n; i++) {
        const double *rec = tree + 4 + TREE_RECORD * (i - 1), *axis = rec + 3, *R0 = rec + 6,
                     *p0 = rec + 15;
        Py_ssize_t par = (Py_ssize_t)rec[0], iv = (Py_ssize_t)rec[2];
        double *R = Rs[i], *p = ps[i], *Si = S[i];
        memset(Si, 0, 6 * sizeof(double));
        if (rec[1] == 0) { /* revolute: R = R0 Rot(axis, q), by Rodrigues */
            double c = cos(q[iv]), s = sin(q[iv]), t = 1.0 - c, J[9];
            const double x = axis[0], y = axis[1], z = axis[2];
            J[0] = c + t * x * x; J[1] = t * x * y - s * z; J[2] = t * x * z + s * y;
            J[3] = t * x * y + s * z; J[4] = c + t * y * y; J[5] = t * y * z - s * x;
            J[6] = t * x * z - s * y; J[7] = t * y * z + s * x; J[8] = c + t * z * z;
            for (int r = 0; r < 3; r++)
                for (int k = 0; k < 3; k++)
                    R[3 * r + k] = R0[3 * r] * J[k] + R0[3 * r + 1] * J[3 + k] +
                                   R0[3 * r + 2] * J[6 + k];
            memcpy(p, p0, 3 * sizeof(double));
            memcpy(Si + 3, axis, 3 * sizeof(double));
        } else { /* prismatic: p = p0 + R0 axis q */
            memcpy(R, R0, 9 * sizeof(double));
            for (int r = 0; r < 3; r++)
                p[r] = p0[r] + (R0[3 * r] * axis[0] + R0[3 * r + 1] * axis[1] +
                                R0[3 * r + 2] * axis[2]) * q[iv];
            memcpy(Si, axis, 3 * sizeof(double));
        }
        const double ws = 0.5 * (vel[iv] + u[iv]), wd = 0.5 * (vel[iv] - u[iv]);
        double Sw[6];
        motion_act_inv(R, p, vg[par], vg[i]);
        motion_act_inv(R, p, ag[par], ag[i]);
        motion_act_inv(R, p, v0[par], v0[i]);
        motion_act_inv(R, p, a0[par], a0[i]);
        motion_act_inv(R, p, psi[par], psi[i]);
        for (int k = 0; k < 6; k++) {
            vg[i][k] += Si[k] * ws;
            v0[i][k] += Si[k] * wd;
            ag[i][k] += Si[k] * ud[iv];
            psi[i][k] += Si[k] * sg[iv];
        }
        for (int k = 0; k < 6; k++) Sw[k] = Si[k] * ws;
        motion_cross_add(vg[i], Sw, ag[i]);
        for (int k = 0; k < 6; k++) Sw[k] = Si[k] * wd;
        motion_cross_add(v0[i], Sw, a0[i]);
        /* the body's polarized regressor: its force with pi, its transpose onto psi */
        double *phib = phi + 10 * (i - 1);
        memset(F[i], 0, sizeof F[i]);
        memset(phib, 0, 10 * sizeof(double));
        body_pass(vg[i], ag[i], pi + 10 * (i - 1), psi[i], 1.0, F[i], phib);
        body_pass(v0[i], a0[i], pi + 10 * (i - 1), psi[i], -1.0, F[i], phib);
    }
    for (Py_ssize_t i = n; i >= 1; i--) { /* the forces towards the root, their torques */
        const double *rec = tree + 4 + TREE_RECORD * (i - 1);
        Py_ssize_t par = (Py_ssize_t)rec[0], iv = (Py_ssize_t)rec[2];
        double t = 0.0;
        for (int k = 0; k < 6; k++) t += S[i][k] * F[i][k];
        tau[iv] = t;
        if (par > 0) force_act_add(Rs[i], ps[i], F[i], F[par]);
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        double s = tau[i];
        for (Py_ssize_t j = 0; j < n; j++) s -= K[i * n + j] * sg[j];
        tau[i] = s;
    }
    if (nc)
        for (Py_ssize_t k = 0; k < d; k++) phi[k] = phi[cols[k]]; /* cols ascending */
    gamma_product(G, bG.len == d * dd, phi, d, adot);
    Py_INCREF(Py_None);
    result = Py_None;
done:
    RELEASE(&bt, &bc, &bu, &bud, &bK, &bG, &btau, &bs, &bq, &bv, &ba, &bad);
    return result;
}
