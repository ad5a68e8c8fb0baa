/* The adaptive point IBVS law's rates at one point of the known-rate path.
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
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#define MAXPTS 64
#define MAXN 64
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
    if (!PyArg_ParseTuple(args, "y*y*dy*y*y*y*y*y*w*w*w*w*", &bK, &bG, &K_p, &bM, &br, &bJ, &by,
                          &byd, &bv, &bu, &bMd, &byv, &bg))
        return NULL;
    PyObject *result = NULL;
    const Py_ssize_t d = sizeof(double);
    Py_ssize_t n = bv.len / d, N = br.len / (3 * d);
    if (n < 1 || n > MAXN || N < 1 || N > MAXPTS || bv.len != n * d || bK.len != n * n * d ||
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
    PyBuffer_Release(&bK); PyBuffer_Release(&bG); PyBuffer_Release(&bM); PyBuffer_Release(&br);
    PyBuffer_Release(&bJ); PyBuffer_Release(&by); PyBuffer_Release(&byd); PyBuffer_Release(&bv);
    PyBuffer_Release(&bu); PyBuffer_Release(&bMd); PyBuffer_Release(&byv); PyBuffer_Release(&bg);
    return result;
}
