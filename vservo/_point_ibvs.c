/* The image-point loops' laws: the adaptive point IBVS law's rates at one point of its
 * known-rate path, and classical point IBVS's u = J_s^+ nu (below).
 *
 * Part of the optional extension vservo._kernels (declared in _kernels.c). The Python
 * reference, which tests/test_adaptive_point_ibvs.py holds this kernel to, is
 * AdaptivePointIBVS._rates_reference in vservo/controllers/adaptive_point_ibvs.py; the law is
 * in that module's docstring. Per point i, with y_i its image (centred), e_i = y_i - y_d,i,
 * r_i its position in the camera's mount frame and J_r,i = dr_i/dtheta (3 x n):
 *
 *   A_i = M_12 - y_i m_3^T (2 x 3),  D_i = A_i J_r,i,  c_i = m_3^T J_r,i
 *   g = sum_i D_i^T e_i + 1/2 c_i |e_i|^2,  u = -K g
 *   w (3 x 4): rows 1, 2 of M: e_ik r_dot_i; row 3: (1/2 |e_i|^2 - e_i . y_i) r_dot_i, with
 *   r_dot_i = J_r,i v; minus K_p times the projection residual's regressor (rows 1, 2:
 *   rho_ik [r_i; 1]; row 3: -(rho_i . y_i) [r_i; 1], rho_i = M_12 [r_i; 1] - y_i m_3 . [r_i; 1])
 *   M_hat_dot = Gamma w (its 11 free entries, row-major, m_34 fixed)
 *   z_hat_i = m_3 . [r_i; 1],  y_dot_i = A_i r_dot_i / z_hat_i
 */
#include "_kernels.h"
#include <math.h>

#define NFREE 11 /* the free entries of M (m_34 fixed) */

/* point_rates(K, gamma, K_p, M, r, J_r, y, y_d, v, u, M_dot, y_dot, g) -> min z_hat
 * K (n x n), gamma (11 x 11), M (12, row-major 3 x 4), r (3N), J_r (3N x n), y and y_d (2N),
 * v (n), all row-major float64; writes u (n), M_dot (11), y_dot (2N), g (n). Returns the
 * smallest estimated depth z_hat_i, NaN if one is NaN (the caller stops the run when it is
 * not > 0; y_dot is then not meaningful).
 */
PyObject *point_rates(PyObject *self, PyObject *args) {
    Py_buffer bK, bG, bM, br, bJ, by, byd, bv, bu, bMd, byv, bg;
    double K_p;
    if (!PyArg_ParseTuple(args, "O&O&dO&O&O&O&O&O&O&O&O&O&", KIN(bK), KIN(bG), &K_p, KIN(bM),
                          KIN(br), KIN(bJ), KIN(by), KIN(byd), KIN(bv), KOUT(bu), KOUT(bMd),
                          KOUT(byv), KOUT(bg)))
        return NULL;
    PyObject *result = NULL;
    const Py_ssize_t d = sizeof(double);
    Py_ssize_t n = bv.len / d, N = br.len / (3 * d);
    if (n < 1 || N < 1 || bv.len != n * d || bK.len != n * n * d ||
        bG.len != NFREE * NFREE * d || bM.len != 12 * d || br.len != 3 * N * d ||
        bJ.len != 3 * N * n * d || by.len != 2 * N * d || byd.len != 2 * N * d ||
        bu.len != n * d || bMd.len != NFREE * d || byv.len != 2 * N * d || bg.len != n * d) {
        PyErr_SetString(PyExc_ValueError, "point_rates: buffer sizes do not match");
        goto done;
    }
    const double *K = bK.buf, *G = bG.buf, *M = bM.buf, *r = br.buf, *J = bJ.buf;
    const double *y = by.buf, *yd = byd.buf, *v = bv.buf;
    double *u = bu.buf, *Md = bMd.buf, *ydot = byv.buf, *g = bg.buf;
    const double *m3 = M + 8;
    double w[12] = {0.0};
    double zmin = 0.0;
    int nan_depth = 0;
    for (Py_ssize_t j = 0; j < n; j++) g[j] = 0.0;
    for (Py_ssize_t i = 0; i < N; i++) {
        const double *Ji = J + 3 * i * n, *yi = y + 2 * i, *ri = r + 3 * i;
        double e[2] = {yi[0] - yd[2 * i], yi[1] - yd[2 * i + 1]};
        double ee = e[0] * e[0] + e[1] * e[1];
        double A[6];
        for (int k = 0; k < 2; k++)
            for (int c = 0; c < 3; c++) A[3 * k + c] = M[4 * k + c] - yi[k] * m3[c];
        /* g += D_i^T e_i + 1/2 |e_i|^2 c_i, and r_dot_i = J_r,i v */
        double rdot[3] = {0.0, 0.0, 0.0};
        for (Py_ssize_t j = 0; j < n; j++) {
            double col[3] = {Ji[j], Ji[n + j], Ji[2 * n + j]};
            double D0 = A[0] * col[0] + A[1] * col[1] + A[2] * col[2];
            double D1 = A[3] * col[0] + A[4] * col[1] + A[5] * col[2];
            double ci = m3[0] * col[0] + m3[1] * col[1] + m3[2] * col[2];
            g[j] += D0 * e[0] + D1 * e[1] + 0.5 * ci * ee;
            for (int c = 0; c < 3; c++) rdot[c] += col[c] * v[j];
        }
        double rh[4] = {ri[0], ri[1], ri[2], 1.0};
        double row3 = 0.5 * ee - (e[0] * yi[0] + e[1] * yi[1]);
        for (int c = 0; c < 3; c++) {
            w[c] += e[0] * rdot[c];
            w[4 + c] += e[1] * rdot[c];
            w[8 + c] += row3 * rdot[c];
        }
        double z = m3[0] * rh[0] + m3[1] * rh[1] + m3[2] * rh[2] + M[11];
        if (K_p != 0.0) {
            double rho0 = M[0] * rh[0] + M[1] * rh[1] + M[2] * rh[2] + M[3] - yi[0] * z;
            double rho1 = M[4] * rh[0] + M[5] * rh[1] + M[6] * rh[2] + M[7] - yi[1] * z;
            double ry = rho0 * yi[0] + rho1 * yi[1];
            for (int c = 0; c < 4; c++) {
                w[c] -= K_p * rho0 * rh[c];
                w[4 + c] -= K_p * rho1 * rh[c];
                w[8 + c] += K_p * ry * rh[c];
            }
        }
        if (z != z) nan_depth = 1;
        else if (i == 0 || z < zmin) zmin = z;
        ydot[2 * i] = (A[0] * rdot[0] + A[1] * rdot[1] + A[2] * rdot[2]) / z;
        ydot[2 * i + 1] = (A[3] * rdot[0] + A[4] * rdot[1] + A[5] * rdot[2]) / z;
    }
    for (Py_ssize_t a = 0; a < n; a++) {
        double s = 0.0;
        for (Py_ssize_t j = 0; j < n; j++) s += K[a * n + j] * g[j];
        u[a] = -s;
    }
    for (int a = 0; a < NFREE; a++) {
        double s = 0.0;
        for (int k = 0; k < NFREE; k++) s += G[a * NFREE + k] * w[k];
        Md[a] = s;
    }
    result = PyFloat_FromDouble(nan_depth ? Py_NAN : zmin);
done:
    RELEASE(&bK, &bG, &bM, &br, &bJ, &by, &byd, &bv, &bu, &bMd, &byv, &bg);
    return result;
}

/* Classical point IBVS: one evaluation of the law u = J_s^+ nu (PointIBVS._law_reference in
 * vservo/controllers/point_ibvs.py, the specification this is tested against).
 *
 * The interaction matrix of point i at image (u_i, v_i) and depth Z_i, with the believed
 * intrinsics (x = (u_i - O_x) / fa_x, y = (v_i - O_y) / fa_y, iz = 1 / Z_i):
 *     fa_x [-iz, 0,  x iz, x y,     -(1 + x^2), y ]
 *     fa_y [0,  -iz, y iz, 1 + y^2, -x y,       -x]
 * at the measured features (mode 0), the desired ones (1) or their mean (2); J_s = L T, and
 * u = V S^-1 U^T nu from a one-sided Jacobi SVD of J_s (Hestenes: rotate column pairs until
 * they are orthogonal; the singular values are the column norms), nu = s_d_dot - K (s - s_d).
 */

/* the interaction matrix's rows of one point, scaled by w, added into L (2 x 6, row-major) */
static void interaction_rows(double fx, double fy, double x, double y, double iz, double w,
                             double *L) {
    double r0[6] = {-iz, 0.0, x * iz, x * y, -(1.0 + x * x), y};
    double r1[6] = {0.0, -iz, y * iz, 1.0 + y * y, -x * y, -x};
    for (int c = 0; c < 6; c++) {
        L[c] += w * (fx * r0[c]);
        L[6 + c] += w * (fy * r1[c]);
    }
}

/* point_ibvs_law(intrinsics, K, mode, s, s_d, s_d_dot, Z, twist, u, J) -> (status, s_min, s_max)
 * intrinsics = [fa_x, fa_y, O_x, O_y]; K (m x m); s, s_d, s_d_dot (m = 2N); Z (N); twist
 * (6 x n, row-major); writes u (n) and J (m x n, row-major). status 0: done; 1: a depth not
 * > 0, or fewer features than joints (the caller's reference then raises or solves), with u
 * not written.
 */
PyObject *point_ibvs_law(PyObject *self, PyObject *args) {
    Py_buffer bi, bK, bs, bsd, bsdd, bZ, bT, bu, bJ;
    int mode;
    if (!PyArg_ParseTuple(args, "O&O&iO&O&O&O&O&O&O&", KIN(bi), KIN(bK), &mode, KIN(bs), KIN(bsd),
                          KIN(bsdd), KIN(bZ), KIN(bT), KOUT(bu), KOUT(bJ)))
        return NULL;
    PyObject *result = NULL;
    const Py_ssize_t d = sizeof(double);
    Py_ssize_t m = bs.len / d, N = bZ.len / d, n = bu.len / d;
    if (bi.len != 4 * d || m != 2 * N || N < 1 || m > MAXM || n < 1 || n > MAXN ||
        bK.len != m * m * d || bsd.len != m * d || bsdd.len != m * d || bT.len != 6 * n * d ||
        bJ.len != m * n * d || mode < 0 || mode > 2) {
        PyErr_SetString(PyExc_ValueError, "point_ibvs_law: buffer sizes do not match");
        goto done;
    }
    const double *in = bi.buf, *K = bK.buf, *s = bs.buf, *sd = bsd.buf, *sdd = bsdd.buf;
    const double *Z = bZ.buf, *T = bT.buf;
    double *u = bu.buf, *J = bJ.buf;
    int ok = m >= n;
    for (Py_ssize_t i = 0; i < N; i++) ok = ok && Z[i] > 0.0;
    if (!ok) {
        result = Py_BuildValue("(idd)", 1, 0.0, 0.0);
        goto done;
    }
    const double fx = in[0], fy = in[1], ox = in[2], oy = in[3];
    for (Py_ssize_t i = 0; i < N; i++) {
        double L[12] = {0.0}, iz = 1.0 / Z[i];
        const double *at[2] = {s + 2 * i, sd + 2 * i};
        for (int k = 0; k < 2; k++) {
            if ((mode == 0 && k == 1) || (mode == 1 && k == 0)) continue;
            double x = (at[k][0] - ox) / fx, y = (at[k][1] - oy) / fy;
            interaction_rows(fx, fy, x, y, iz, mode == 2 ? 0.5 : 1.0, L);
        }
        for (int r = 0; r < 2; r++)
            for (Py_ssize_t j = 0; j < n; j++) {
                double acc = 0.0;
                for (int c = 0; c < 6; c++) acc += L[6 * r + c] * T[c * n + j];
                J[(2 * i + r) * n + j] = acc;
            }
    }
    /* one-sided Jacobi SVD of A = J (m x n, m >= n): A V = U S */
    double A[MAXM * MAXN], V[MAXN * MAXN];
    memcpy(A, J, (size_t)(m * n) * sizeof(double));
    for (Py_ssize_t a = 0; a < n; a++)
        for (Py_ssize_t b2 = 0; b2 < n; b2++) V[a * n + b2] = a == b2 ? 1.0 : 0.0;
    for (int sweep = 0; sweep < 60; sweep++) {
        int rotated = 0;
        for (Py_ssize_t p = 0; p < n - 1; p++)
            for (Py_ssize_t q = p + 1; q < n; q++) {
                double al = 0.0, be = 0.0, ga = 0.0;
                for (Py_ssize_t r = 0; r < m; r++) {
                    double x = A[r * n + p], y = A[r * n + q];
                    al += x * x; be += y * y; ga += x * y;
                }
                if (ga == 0.0 || fabs(ga) <= 1e-15 * sqrt(al * be)) continue;
                rotated = 1;
                double zeta = (be - al) / (2.0 * ga);
                double t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                double c = 1.0 / sqrt(1.0 + t * t), sn = c * t;
                for (Py_ssize_t r = 0; r < m; r++) {
                    double x = A[r * n + p], y = A[r * n + q];
                    A[r * n + p] = c * x - sn * y;
                    A[r * n + q] = sn * x + c * y;
                }
                for (Py_ssize_t r = 0; r < n; r++) {
                    double x = V[r * n + p], y = V[r * n + q];
                    V[r * n + p] = c * x - sn * y;
                    V[r * n + q] = sn * x + c * y;
                }
            }
        if (!rotated) break;
    }
    double nu[MAXM], smin = 0.0, smax = 0.0, sig2[MAXN];
    for (Py_ssize_t a = 0; a < m; a++) {
        double acc = 0.0;
        for (Py_ssize_t b2 = 0; b2 < m; b2++) acc += K[a * m + b2] * (s[b2] - sd[b2]);
        nu[a] = sdd[a] - acc;
    }
    for (Py_ssize_t j = 0; j < n; j++) {
        double acc = 0.0;
        for (Py_ssize_t r = 0; r < m; r++) acc += A[r * n + j] * A[r * n + j];
        sig2[j] = acc;
        double sv = sqrt(acc);
        if (j == 0 || sv < smin) smin = sv;
        if (j == 0 || sv > smax) smax = sv;
    }
    for (Py_ssize_t a = 0; a < n; a++) u[a] = 0.0;
    if (smin > 0.0) /* u = sum_j V_j (A_j . nu) / sigma_j^2 */
        for (Py_ssize_t j = 0; j < n; j++) {
            double acc = 0.0;
            for (Py_ssize_t r = 0; r < m; r++) acc += A[r * n + j] * nu[r];
            acc /= sig2[j];
            for (Py_ssize_t a = 0; a < n; a++) u[a] += V[a * n + j] * acc;
        }
    result = Py_BuildValue("(idd)", 0, smin, smax);
done:
    RELEASE(&bi, &bK, &bs, &bsd, &bsdd, &bZ, &bT, &bu, &bJ);
    return result;
}
