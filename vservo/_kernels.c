/* Compiled kernels of vservo's built-in controllers (an optional extension).
 *
 * indirect_ibvs: one evaluation of IndirectAdaptiveIBVS (paper eq. 29-36, corrected, with
 * the closed-form u_dot) for its standard options: any number of joints, Euclidean or
 * Gamma-weighted norm projections, the printed or corrected a_z law, measured or model area
 * rate. The Python method IndirectAdaptiveIBVS._compute_reference is the specification;
 * tests/test_kernels.py checks this kernel against it to 1e-9. Arrays are passed through the
 * buffer protocol (C-contiguous float64), so no numpy headers are needed to build it.
 */
#include "_kernels.h" /* limits (MAXN, MAXP, ...) and the buffer converters */
#include <math.h>

#define CAMERA_ONLY 64  /* flags bit: the tensors are given as J and J_dot (camera_only_fill) */
#define CAMERA_ANGLE 128  /* flags bit: the paper 3R's camera-angle structure (par[20..42]) */
#define NPAR 43  /* par: 20 loop parameters, then 23 of the camera-angle structure */

/* inverse of a 3x3 row-major matrix by the adjugate; returns the rows' Hadamard ratio and
 * sets *ok = 0 when det = 0 (inv untouched) */
static double inverse3(const double *A, double *inv, int *ok) {
    double a = A[0], b = A[1], c = A[2], d = A[3], e = A[4], f = A[5], g = A[6], h = A[7],
           i = A[8];
    double c0 = e * i - f * h, c1 = f * g - d * i, c2 = d * h - e * g;
    double det = a * c0 + b * c1 + c * c2;
    double norms = sqrt((a * a + b * b + c * c) * (d * d + e * e + f * f) * (g * g + h * h + i * i));
    double ratio = norms > 0.0 ? fabs(det) / norms : 0.0;
    if (det == 0.0) {
        *ok = 0;
        return ratio;
    }
    double k = 1.0 / det;
    inv[0] = c0 * k; inv[1] = (c * h - b * i) * k; inv[2] = (b * f - c * e) * k;
    inv[3] = c1 * k; inv[4] = (a * i - c * g) * k; inv[5] = (c * d - a * f) * k;
    inv[6] = c2 * k; inv[7] = (b * g - a * h) * k; inv[8] = (a * e - b * d) * k;
    *ok = 1;
    return ratio;
}

static void matvec3(const double *M, const double *y, double *out) {
    for (int r = 0; r < 3; r++) out[r] = M[3 * r] * y[0] + M[3 * r + 1] * y[1] + M[3 * r + 2] * y[2];
}

/* projection of the update g of estimate a (size m) into the annulus lo <= |a| <= hi;
 * gamma (row stride ld, or NULL) gives the Gamma-weighted form; returns +1/-1/0 */
static int project(const double *a, double *g, int m, double lo, double hi, const double *gamma,
                   int ld) {
    double norm2 = 0.0, ag = 0.0;
    for (int k = 0; k < m; k++) {
        norm2 += a[k] * a[k];
        ag += a[k] * g[k];
    }
    int active;
    if (ag > 0.0 && norm2 >= hi * hi) active = 1;
    else if (ag < 0.0 && norm2 <= lo * lo) active = -1;
    else return 0;
    if (gamma == NULL) {
        double s = ag / norm2;
        for (int k = 0; k < m; k++) g[k] -= s * a[k];
    } else {
        double ga[MAXP], aga = 0.0;
        for (int r = 0; r < m; r++) {
            ga[r] = 0.0;
            for (int k = 0; k < m; k++) ga[r] += gamma[r * ld + k] * a[k];
            aga += a[r] * ga[r];
        }
        double s = ag / aga;
        for (int k = 0; k < m; k++) g[k] -= s * ga[k];
    }
    return active;
}

/* The camera-angle structure (vservo.controllers.camera_angle.CameraAngleSet, its
 * specification): the update g of the paper 3R's a = [a_perp (4), a_z (2)] projected, in the
 * metric W = Gamma_perp^-1, onto the tangent space of the set [c m2, c m3, s m2, s m3] with an
 * active set on the link scales' lower bounds, minus k (a_perp - its point on the set); each
 * a_z component held on the prior's side of its bound. sp = [lo2, lo3, zsign (2), zbound (2),
 * k, W (16, row-major)]. Returns the camera angle estimate [rad]. */
static double camera_angle_project(const double *a, double *g, const double *sp) {
    double P = a[0] * a[0] + a[1] * a[1], Q = a[2] * a[2] + a[3] * a[3];
    double R = a[0] * a[2] + a[1] * a[3];
    double half = 0.5 * atan2(2.0 * R, P - Q), c = cos(half), s = sin(half);
    double m2 = c * a[0] + s * a[2], m3 = c * a[1] + s * a[3];
    if (m2 + m3 < 0.0) { c = -c; s = -s; m2 = -m2; m3 = -m3; }
    const double T[4][3] = {{-s * m2, c, 0.0}, {-s * m3, 0.0, c}, {c * m2, s, 0.0},
                            {c * m3, 0.0, s}};
    const double *W = sp + 7, scale[2] = {m2, m3};
    double Wg[4], WT[4][3];
    for (int r = 0; r < 4; r++) {
        Wg[r] = 0.0;
        for (int k = 0; k < 4; k++) Wg[r] += W[4 * r + k] * g[k];
        for (int col = 0; col < 3; col++) {
            WT[r][col] = 0.0;
            for (int k = 0; k < 4; k++) WT[r][col] += W[4 * r + k] * T[k][col];
        }
    }
    int keep[3] = {1, 1, 1}, idx[3] = {0, 1, 2}, nk = 3;
    double sol[3] = {0.0, 0.0, 0.0};
    for (int it = 0; it < 3; it++) { /* active set: drop a scale pushed below its bound */
        nk = 0;
        for (int col = 0; col < 3; col++) if (keep[col]) idx[nk++] = col;
        double M[3][3], b[3];
        for (int i = 0; i < nk; i++) {
            b[i] = 0.0;
            for (int r = 0; r < 4; r++) b[i] += T[r][idx[i]] * Wg[r];
            for (int j = 0; j < nk; j++) {
                M[i][j] = 0.0;
                for (int r = 0; r < 4; r++) M[i][j] += T[r][idx[i]] * WT[r][idx[j]];
            }
        }
        for (int i = 0; i < nk; i++) { /* Gaussian elimination (M is SPD) */
            for (int j = i + 1; j < nk; j++) {
                double f = M[j][i] / M[i][i];
                for (int l = i; l < nk; l++) M[j][l] -= f * M[i][l];
                b[j] -= f * b[i];
            }
        }
        for (int i = nk - 1; i >= 0; i--) {
            double v = b[i];
            for (int l = i + 1; l < nk; l++) v -= M[i][l] * sol[l];
            sol[i] = v / M[i][i];
        }
        int dropped = 0;
        for (int i = 0; i < nk; i++) {
            int col = idx[i];
            if (col > 0 && sol[i] < 0.0 && scale[col - 1] <= sp[col - 1]) { keep[col] = 0; dropped = 1; }
        }
        if (!dropped) break;
    }
    const double on[4] = {c * m2, c * m3, s * m2, s * m3};
    for (int r = 0; r < 4; r++) {
        double v = 0.0;
        for (int i = 0; i < nk; i++) v += T[r][idx[i]] * sol[i];
        g[r] = v - sp[6] * (a[r] - on[r]);
    }
    for (int i = 0; i < 2; i++)
        if (sp[2 + i] * a[4 + i] <= sp[4 + i] && sp[2 + i] * g[4 + i] < 0.0) g[4 + i] = 0.0;
    return atan2(s, c);
}

/* one evaluation of the indirect loop (see indirect_ibvs below for the arguments); returns 1
 * when J*_hat is singular (ratio below par[15]), else 0 */
static int ibvs_core(const double *x, const double *Bp, const double *Bz, const double *Bpd,
                     const double *Bzd, const double *pxy, double a, double a_dot,
                     const double *pd, const double *pdd, const double *pddd, const double *v,
                     const double *par, const double *Gam, double *out, int n, int p, int q,
                     int flags, double *ratio_out, int *proj_out, double *angle_out) {
    int m = p + q;
    const double *ahat = x + 2;
    const int printed = flags & 1, model_rate = flags & 2, bperp = flags & 4, bz = flags & 8,
              weighted = flags & 16;
    double xo = x[0], yo = x[1];
    double px = pxy[0], py = pxy[1];
    double pdx = pd[0], pdy = pd[1], pda = pd[2], vdx = pdd[0], vdy = pdd[1], vda = pdd[2];
    double adx = pddd[0], ady = pddd[1], ada = pddd[2];
    double k00 = par[0], k01 = par[1], k10 = par[2], k11 = par[3], ka = par[4];
    double o00 = par[5], o01 = par[6], o10 = par[7], o11 = par[8], Ox = par[9], Oy = par[10];

    /* G = [J_perp_hat; j_z_hat] (3 x n) */
    double G[3][MAXN];
    for (int j = 0; j < n; j++) {
        double g0 = 0.0, g1 = 0.0, g2 = 0.0;
        for (int k = 0; k < p; k++) {
            g0 += ahat[k] * Bp[k * n + j];
            g1 += ahat[k] * Bp[(p + k) * n + j];
        }
        for (int k = 0; k < q; k++) g2 += ahat[p + k] * Bz[k * n + j];
        G[0][j] = g0; G[1][j] = g1; G[2][j] = g2;
    }
    double sa = sqrt(a), a32 = a * sa;
    if (model_rate) {
        double gv = 0.0;
        for (int j = 0; j < n; j++) gv += G[2][j] * v[j];
        a_dot = -2.0 * a32 * gv;
    }
    double rox = xo - Ox, roy = yo - Oy;
    /* A = S G, eq. 31 */
    double A[3][MAXN];
    for (int j = 0; j < n; j++) {
        A[0][j] = sa * G[0][j] - sa * rox * G[2][j];
        A[1][j] = sa * G[1][j] - sa * roy * G[2][j];
        A[2][j] = -2.0 * a32 * G[2][j];
    }
    double ex = px - pdx, ey = py - pdy, e_a = a - pda;
    double eox = xo - px, eoy = yo - py, exo = xo - pdx, eyo = yo - pdy;
    double nu[3] = {vdx - (k00 * exo + k01 * eyo), vdy - (k10 * exo + k11 * eyo), vda - ka * e_a};
    /* the inverse: of J*_hat (n = 3), of J*_hat J*_hat^T (n > 3), or damped: of
     * J*_hat J*_hat^T + Lambda^2 (any n; u = J*_hat^T w), the Hadamard ratio of the undamped */
    const int damped = flags & 32, pinv = damped || n > 3;
    double F[9], inv[9], w[3], u[MAXN];
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) {
            if (!pinv) F[3 * r + c] = A[r][c];
            else {
                double s = 0.0;
                for (int j = 0; j < n; j++) s += A[r][j] * A[c][j];
                F[3 * r + c] = s;
            }
        }
    int ok;
    double ratio;
    if (damped) {
        double H[9], scratch[9];
        for (int k = 0; k < 9; k++) H[k] = F[k];
        if (n == 3)
            for (int r = 0; r < 3; r++)
                for (int c = 0; c < 3; c++) H[3 * r + c] = A[r][c];
        ratio = inverse3(H, scratch, &ok);
        for (int r = 0; r < 3; r++) F[4 * r] += par[16 + r];
        double ratio_M = inverse3(F, inv, &ok);
        *ratio_out = ratio_M;
        if (!ok || !(ratio_M >= par[15])) return 1;
    } else {
        ratio = inverse3(F, inv, &ok);
        *ratio_out = ratio;
        if (!ok || !(ratio >= par[15])) return 1;
    }
    *ratio_out = ratio;
    if (!pinv) matvec3(inv, nu, u);
    else {
        matvec3(inv, nu, w);
        for (int j = 0; j < n; j++) u[j] = A[0][j] * w[0] + A[1][j] * w[1] + A[2][j] * w[2];
    }
    /* observer (29) */
    double gu[3] = {0.0, 0.0, 0.0};
    for (int j = 0; j < n; j++) {
        gu[0] += G[0][j] * u[j]; gu[1] += G[1][j] * u[j]; gu[2] += G[2][j] * u[j];
    }
    double rx = px - Ox, ry = py - Oy;
    double xo_dot = sa * (gu[0] - (rx + ex) * gu[2]) - (o00 * eox + o01 * eoy) + (k00 * ex + k01 * ey);
    double yo_dot = sa * (gu[1] - (ry + ey) * gu[2]) - (o10 * eox + o11 * eoy) + (k10 * ex + k11 * ey);
    /* adaptation (32-33): phi = [sa dx, sa dy, -scal] . Y(theta, u), g = Gamma phi */
    double dx = ex - eox, dy = ey - eoy;
    double scal = sa * (rx * dx + ry * dy) + 2.0 * a32 * e_a;
    if (printed) scal -= sa * (eox * ex + eoy * ey);
    double phi[MAXP], g[MAXP];
    for (int k = 0; k < p; k++) {
        double y0 = 0.0, y1 = 0.0;
        for (int j = 0; j < n; j++) {
            y0 += Bp[k * n + j] * u[j];
            y1 += Bp[(p + k) * n + j] * u[j];
        }
        phi[k] = sa * dx * y0 + sa * dy * y1;
    }
    for (int k = 0; k < q; k++) {
        double y2 = 0.0;
        for (int j = 0; j < n; j++) y2 += Bz[k * n + j] * u[j];
        phi[p + k] = -scal * y2;
    }
    for (int r = 0; r < m; r++) {
        double s = 0.0;
        for (int k = 0; k < m; k++) s += Gam[r * m + k] * phi[k];
        g[r] = s;
    }
    int proj_perp = 0, proj_z = 0;
    if (flags & CAMERA_ANGLE) *angle_out = camera_angle_project(ahat, g, par + 20);
    if (bperp) proj_perp = project(ahat, g, p, par[11], par[12], weighted ? Gam : NULL, m);
    if (bz) proj_z = project(ahat + p, g + p, q, par[13], par[14], weighted ? Gam + p * m + p : NULL, m);
    /* u_dot = J*^-1 (nu_dot - (d/dt J*) u): d/dt J* = S_dot G + S G_dot */
    double Gd[3][MAXN];
    for (int j = 0; j < n; j++) {
        double g0 = 0.0, g1 = 0.0, g2 = 0.0;
        for (int k = 0; k < p; k++) {
            g0 += ahat[k] * Bpd[k * n + j] + g[k] * Bp[k * n + j];
            g1 += ahat[k] * Bpd[(p + k) * n + j] + g[k] * Bp[(p + k) * n + j];
        }
        for (int k = 0; k < q; k++) g2 += ahat[p + k] * Bzd[k * n + j] + g[p + k] * Bz[k * n + j];
        Gd[0][j] = g0; Gd[1][j] = g1; Gd[2][j] = g2;
    }
    double sa_dot = 0.5 * a_dot / sa;
    double s02 = -(sa_dot * rox + sa * xo_dot), s12 = -(sa_dot * roy + sa * yo_dot);
    double Ad[3][MAXN];
    for (int j = 0; j < n; j++) {
        Ad[0][j] = sa_dot * G[0][j] + s02 * G[2][j] + sa * Gd[0][j] - sa * rox * Gd[2][j];
        Ad[1][j] = sa_dot * G[1][j] + s12 * G[2][j] + sa * Gd[1][j] - sa * roy * Gd[2][j];
        Ad[2][j] = -3.0 * sa * a_dot * G[2][j] - 2.0 * a32 * Gd[2][j];
    }
    double exo_dot = xo_dot - vdx, eyo_dot = yo_dot - vdy;
    double nu_dot[3] = {adx - (k00 * exo_dot + k01 * eyo_dot), ady - (k10 * exo_dot + k11 * eyo_dot),
                        ada - ka * (a_dot - vda)};
    double *u_dot = out + n;
    double rhs[3], sol[3];
    if (!pinv) {
        for (int r = 0; r < 3; r++) {
            double s = 0.0;
            for (int j = 0; j < n; j++) s += Ad[r][j] * u[j];
            rhs[r] = nu_dot[r] - s;
        }
        matvec3(inv, rhs, u_dot);
    } else { /* w_dot = M^-1 (nu_dot - M_dot w), M_dot w = Ad u + A Ad^T w */
        double Adtw[MAXN];
        for (int j = 0; j < n; j++) Adtw[j] = Ad[0][j] * w[0] + Ad[1][j] * w[1] + Ad[2][j] * w[2];
        for (int r = 0; r < 3; r++) {
            double s = 0.0;
            for (int j = 0; j < n; j++) s += Ad[r][j] * u[j] + A[r][j] * Adtw[j];
            rhs[r] = nu_dot[r] - s;
        }
        matvec3(inv, rhs, sol);
        for (int j = 0; j < n; j++) u_dot[j] = Adtw[j] + A[0][j] * sol[0] + A[1][j] * sol[1] + A[2][j] * sol[2];
    }
    memcpy(out, u, n * sizeof(double));
    double *x_dot = out + 2 * n;
    x_dot[0] = xo_dot;
    x_dot[1] = yo_dot;
    memcpy(x_dot + 2, g, m * sizeof(double));
    out[2 * n + 2 + m] = eox;
    out[2 * n + 3 + m] = eoy;
    proj_out[0] = proj_perp;
    proj_out[1] = proj_z;
    return 0;
}

/* The camera-only tensors (CameraOnly.tensors) from the target Jacobian J (3 x n, row-major):
 * B_perp (2, 6, n) = [[J; 0], [0; J]] and B_z = J itself (the caller points B_z at J). */
static void camera_only_fill(const double *J, int n, double *Bp) {
    memset(Bp, 0, (size_t)12 * n * sizeof(double));
    memcpy(Bp, J, (size_t)3 * n * sizeof(double));
    memcpy(Bp + 9 * n, J, (size_t)3 * n * sizeof(double));
}

/* The tensors the loop reads, from the buffers given: the full B arrays, or (flags &
 * CAMERA_ONLY) J and J_dot expanded into T (24 n doubles). Returns 0 when the sizes do not match. */
static int resolve_tensors(const Py_buffer *bbp, const Py_buffer *bbz, const Py_buffer *bbpd,
                           const Py_buffer *bbzd, int n, int p, int q, int flags, double *T,
                           const double **Bp, const double **Bz, const double **Bpd,
                           const double **Bzd) {
    Py_ssize_t d = sizeof(double);
    if (flags & CAMERA_ONLY) {
        if (p != 6 || q != 3 || bbp->len != 3 * n * d || bbpd->len != 3 * n * d) return 0;
        camera_only_fill(bbp->buf, n, T);
        camera_only_fill(bbpd->buf, n, T + 12 * n);
        *Bp = T; *Bpd = T + 12 * n; *Bz = bbp->buf; *Bzd = bbpd->buf;
        return 1;
    }
    if (bbp->len != 2 * p * n * d || bbz->len != q * n * d || bbpd->len != bbp->len ||
        bbzd->len != bbz->len)
        return 0;
    *Bp = bbp->buf; *Bz = bbz->buf; *Bpd = bbpd->buf; *Bzd = bbzd->buf;
    return 1;
}

/* indirect_ibvs(x, B_perp, B_z, B_perp_dot, B_z_dot, p_xy, a, a_dot, p_d, p_d_dot, p_d_ddot,
 *               v, par, gamma, out, n, p, q, flags)
 *   x      (2 + p + q)    [x_o, y_o, a_perp, a_z]
 *   B_perp (2, p, n), B_z (q, n) and their rates (kinematic regressor tensors)
 *   p_xy (2), a, a_dot, p_d, p_d_dot, p_d_ddot (3 each), v (n): the loop's inputs
 *   par    (NPAR = 43)    [K_k00, K_k01, K_k10, K_k11, k_a, K_o00, K_o01, K_o10, K_o11,
 *                          O_x, O_y, perp_lo, perp_hi, z_lo, z_hi, singular_tol,
 *                          lambda_x^2, lambda_y^2, lambda_a^2 (damped), (unused),
 *                          the camera-angle structure (23, camera_angle_project)]
 *   gamma  ((p+q)^2)      block-diagonal adaptation gain
 *   out    (2n + 2 + p + q + 2), written: [u, u_dot, x_dot, e_o]
 *   flags  bit 0 printed a_z law, bit 1 model area rate, bit 2 perp bounds, bit 3 z bounds,
 *          bit 4 Gamma-weighted projection, bit 5 damped inverse, bit 6 camera-only tensors
 *          (CAMERA_ONLY: p = 6, q = 3, B_perp holds J (3, n) and B_perp_dot J_dot; the B_z
 *          arguments are ignored, and may be empty), bit 7 the camera-angle structure
 *          (CAMERA_ANGLE: p = 4, q = 2)
 * returns (singular: bool, ratio, projection_perp, projection_z, camera angle [rad] or 0)
 */
static PyObject *indirect_ibvs(PyObject *self, PyObject *args) {
    Py_buffer bx, bbp, bbz, bbpd, bbzd, bpxy, bpd, bpdd, bpddd, bv, bpar, bgam, bout;
    double a, a_dot;
    int n, p, q, flags;
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&O&ddO&O&O&O&O&O&O&iiii", KIN(bx), KIN(bbp), KIN(bbz),
                          KIN(bbpd), KIN(bbzd), KIN(bpxy), &a, &a_dot, KIN(bpd), KIN(bpdd),
                          KIN(bpddd), KIN(bv), KIN(bpar), KIN(bgam), KOUT(bout), &n, &p, &q,
                          &flags))
        return NULL;
    PyObject *result = NULL;
    int m = p < 0 || q < 0 || p > MAXP || q > MAXP ? MAXP + 1 : p + q; /* refused below */
    Py_ssize_t d = sizeof(double);
    double T[24 * MAXN];
    const double *Bp, *Bz, *Bpd, *Bzd;
    if (n < 3 || n > MAXN || p < 0 || q < 0 || p > MAXP || q > MAXP || m > MAXP ||
        bx.len != (2 + m) * d ||
        !resolve_tensors(&bbp, &bbz, &bbpd, &bbzd, n, p, q, flags, T, &Bp, &Bz, &Bpd, &Bzd) ||
        bpxy.len != 2 * d || bpd.len != 3 * d || bpdd.len != 3 * d ||
        bpddd.len != 3 * d || bv.len != n * d || bpar.len != NPAR * d ||
        ((flags & CAMERA_ANGLE) && (p != 4 || q != 2)) ||
        bgam.len != m * m * d || bout.len != (2 * n + 4 + m) * d) {
        PyErr_SetString(PyExc_ValueError, "indirect_ibvs: buffer sizes do not match n, p, q");
        goto done;
    }
    const double *x = bx.buf;
    const double *pxy = bpxy.buf, *pd = bpd.buf, *pdd = bpdd.buf, *pddd = bpddd.buf;
    const double *v = bv.buf, *par = bpar.buf, *Gam = bgam.buf;
    double *out = bout.buf;
    double ratio = 0.0, angle = 0.0;
    int proj[2] = {0, 0};
    int singular = ibvs_core(x, Bp, Bz, Bpd, Bzd, pxy, a, a_dot, pd, pdd, pddd, v, par, Gam, out,
                             n, p, q, flags, &ratio, proj, &angle);
    result = Py_BuildValue("(Odiid)", singular ? Py_True : Py_False, ratio, proj[0], proj[1],
                           angle);
done:
    RELEASE(&bx, &bbp, &bbz, &bbpd, &bbzd, &bpxy, &bpd, &bpdd, &bpddd, &bv, &bpar, &bgam, &bout);
    return result;
}

/* the paper 3R tensors (60 numbers, layout of Paper3R.tensors_reference) at q, w = v */
static void paper3r_fill(const double *q, const double *w, double m, double *o) {
    double w1 = w[0], w2 = w[1], w23 = w[1] + w[2];
    double c1 = cos(q[0]), s1 = sin(q[0]), c2 = cos(q[1]), s2 = sin(q[1]);
    double c23 = cos(q[1] + q[2]), s23 = sin(q[1] + q[2]);
    double a = s1 * c2, b = c1 * s2, c = s1 * c23, d = c1 * s23;
    double e = c1 * c2, f = s1 * s2, g = c1 * c23, h = s1 * s23;
    double ad = e * w1 - f * w2, bd = e * w2 - f * w1, cd = g * w1 - h * w23, dd = g * w23 - h * w1;
    double ed = -a * w1 - b * w2, fd = b * w1 + a * w2, gd = -c * w1 - d * w23, hd = d * w1 + c * w23;
    const double vals[60] = {
        -a, -b, 0.0, -c, -d, -d, -e, f, 0.0, -g, h, h,
        m * e, -m * f, 0.0, m * g, -m * h, -m * h, -m * a, -m * b, 0.0, -m * c, -m * d, -m * d,
        -ad, -bd, 0.0, -cd, -dd, -dd, -ed, fd, 0.0, -gd, hd, hd,
        m * ed, -m * fd, 0.0, m * gd, -m * hd, -m * hd, -m * ad, -m * bd, 0.0, -m * cd, -m * dd, -m * dd,
        0.0, m * c2, 0.0, 0.0, m * c23, m * c23,
        0.0, -m * s2 * w2, 0.0, 0.0, -m * s23 * w23, -m * s23 * w23,
    };
    memcpy(o, vals, sizeof vals);
}

/* paper3r_tensors(q, v, sign, out): the closed-form kinematic regressor tensors of the
 * paper's 3R arm, in the layout of Paper3R.tensors_reference (60 numbers: B_perp, B_perp_dot
 * (2 x 2 x 4 x 3 flattened), then B_z and B_z_dot (2 x 2 x 3)). */
static PyObject *paper3r_tensors(PyObject *self, PyObject *args) {
    Py_buffer bq, bv, bout;
    double m;
    if (!PyArg_ParseTuple(args, "O&O&dO&", KIN(bq), KIN(bv), &m, KOUT(bout))) return NULL;
    PyObject *result = NULL;
    if (bq.len != 3 * sizeof(double) || bv.len != 3 * sizeof(double) ||
        bout.len != 60 * sizeof(double)) {
        PyErr_SetString(PyExc_ValueError, "paper3r_tensors: q, v need 3 numbers, out 60");
        goto done;
    }
    paper3r_fill(bq.buf, bv.buf, m, bout.buf);
    Py_INCREF(Py_None);
    result = Py_None;
done:
    RELEASE(&bq, &bv, &bout);
    return result;
}

/* p_d, p_d_dot, p_d_ddot (out: 9) of offset + sum_k A_k sin(w_k t + phi_k) per feature, the
 * k terms being rows [feature, A, w, phi] (SumOfSines.evaluate_reference) */
static void sines_fill(double t, const double *terms, Py_ssize_t k, const double *off, double *o) {
    for (int j = 0; j < 3; j++) {
        o[j] = off[j];
        o[3 + j] = 0.0;
        o[6 + j] = 0.0;
    }
    for (Py_ssize_t i = 0; i < k; i++) {
        int j = (int)terms[4 * i];
        double amp = terms[4 * i + 1], omega = terms[4 * i + 2], arg = omega * t + terms[4 * i + 3];
        double s = amp * sin(arg);
        o[j] += s;
        o[3 + j] += amp * omega * cos(arg);
        o[6 + j] -= omega * omega * s;
    }
}

/* whether terms (k rows [feature, A, w, phi]) name only the features 0, 1 and 2: the index
 * sines_fill writes through (a NaN, a fraction or any other number is refused, not cast) */
static int sines_valid(const double *terms, Py_ssize_t k) {
    for (Py_ssize_t i = 0; i < k; i++) {
        double j = terms[4 * i];
        if (!(j == 0.0 || j == 1.0 || j == 2.0)) return 0;
    }
    return 1;
}

/* sum_of_sines(t, terms, offset, out): p_d, p_d_dot, p_d_ddot (out: 9) of
 * offset + sum_k A_k sin(w_k t + phi_k) per feature; terms: rows [feature, A, w, phi] */
static PyObject *sum_of_sines(PyObject *self, PyObject *args) {
    Py_buffer bterms, boff, bout;
    double t;
    if (!PyArg_ParseTuple(args, "dO&O&O&", &t, KIN(bterms), KIN(boff), KOUT(bout))) return NULL;
    PyObject *result = NULL;
    if (bterms.len % (4 * sizeof(double)) != 0 || boff.len != 3 * sizeof(double) ||
        bout.len != 9 * sizeof(double) || !sines_valid(bterms.buf, COUNT(bterms) / 4)) {
        PyErr_SetString(PyExc_ValueError,
                        "sum_of_sines: terms (k, 4) with features 0, 1, 2; offset (3), out (9)");
        goto done;
    }
    sines_fill(t, bterms.buf, bterms.len / (4 * (Py_ssize_t)sizeof(double)), boff.buf, bout.buf);
    Py_INCREF(Py_None);
    result = Py_None;
done:
    RELEASE(&bterms, &boff, &bout);
    return result;
}

/* the paper 3R Slotine-Li regressor Y_d(q, v, v_r = w, a_r = b) (3 x 6, row-major) */
static void paper3r_dyn_fill(const double *q, const double *vv, const double *w, const double *b,
                             double *o) {
    double q2 = q[1], q3 = q[2], v1 = vv[0], v2 = vv[1], v3 = vv[2];
    double w1 = w[0], w2 = w[1], w3 = w[2], b1 = b[0], b2 = b[1], b3 = b[2];
    double c2 = cos(q2), s2 = sin(q2), c3 = cos(q3), s3 = sin(q3);
    double c23 = cos(q2 + q3), s23 = sin(q2 + q3);
    double s223 = s2 * c23 + c2 * s23;
    double P = v1 * w2 + v2 * w1, Q = v1 * w3 + v3 * w1, R = v1 * w1;
    double cs2 = c2 * s2, cs23 = c23 * s23, c2s23 = c2 * s23, b23 = b2 + b3;
    const double vals[18] = {
        b1, c2 * c2 * b1 - cs2 * P, c23 * c23 * b1 - cs23 * (P + Q),
        2.0 * c2 * c23 * b1 - s223 * P - c2s23 * Q, 0.0, 0.0,
        0.0, b2 + cs2 * R, b23 + cs23 * R,
        c3 * (2.0 * b2 + b3) + s223 * R - s3 * (v2 * w3 + v3 * w2 + v3 * w3), c2, c23,
        0.0, 0.0, b23 + cs23 * R, c3 * b2 + c2s23 * R + s3 * v2 * w2, 0.0, c23,
    };
    memcpy(o, vals, sizeof vals);
}

/* paper3r_dynamic(q, v, v_r, a_r, out): the paper 3R Slotine-Li regressor Y_d (3 x 6) in the
 * layout of Paper3RDynamics.regressor_reference */
static PyObject *paper3r_dynamic(PyObject *self, PyObject *args) {
    Py_buffer bq, bv, bw, bb, bout;
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&", KIN(bq), KIN(bv), KIN(bw), KIN(bb),
                          KOUT(bout)))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t d3 = 3 * sizeof(double);
    if (bq.len != d3 || bv.len != d3 || bw.len != d3 || bb.len != d3 ||
        bout.len != 18 * (Py_ssize_t)sizeof(double)) {
        PyErr_SetString(PyExc_ValueError, "paper3r_dynamic: 3-vectors in, 18 numbers out");
        goto done;
    }
    paper3r_dyn_fill(bq.buf, bv.buf, bw.buf, bb.buf, bout.buf);
    Py_INCREF(Py_None);
    result = Py_None;
done:
    RELEASE(&bq, &bv, &bw, &bb, &bout);
    return result;
}

/* tau = Y a_hat - K_D sigma, a_dot = -gamma Y^T sigma, Y: n x d (row-major) */
static void slotine_core(const double *Y, const double *ah, const double *sg, const double *K,
                         const double *G, Py_ssize_t n, Py_ssize_t d, double *tau, double *adot) {
    double phi[MAXP];
    for (Py_ssize_t i = 0; i < n; i++) {
        double s = 0.0;
        for (Py_ssize_t k = 0; k < d; k++) s += Y[i * d + k] * ah[k];
        for (Py_ssize_t j = 0; j < n; j++) s -= K[i * n + j] * sg[j];
        tau[i] = s;
    }
    for (Py_ssize_t k = 0; k < d; k++) {
        double s = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) s += sg[i] * Y[i * d + k];
        phi[k] = s;
    }
    for (Py_ssize_t r = 0; r < d; r++) {
        double s = 0.0;
        for (Py_ssize_t k = 0; k < d; k++) s += G[r * d + k] * phi[k];
        adot[r] = -s;
    }
}

/* The linear velocity of a point at arm (3, joint frame) on a joint with world rotation R
 * (column-major 9) and spatial velocity m = [v, w] (joint frame): R (v + w x arm), as
 * Pinocchio's getFrameVelocity (LOCAL_WORLD_ALIGNED) evaluates it in its wheels' Eigen
 * (two-double packets): the first two rows summed over the columns left to right, the last
 * row as a reduction, r0 + (r1 + r2). Both then give the same bits (tests/test_compiled.py). */
static void frame_velocity_lwa(const double *R, const double *m, const double *arm, double *out) {
    const double *w = m + 3;
    double c[3] = {m[0] + (w[1] * arm[2] - w[2] * arm[1]), m[1] + (w[2] * arm[0] - w[0] * arm[2]),
                   m[2] + (w[0] * arm[1] - w[1] * arm[0])};
    out[0] = R[0] * c[0] + R[3] * c[1] + R[6] * c[2];
    out[1] = R[1] * c[0] + R[4] * c[1] + R[7] * c[2];
    out[2] = R[2] * c[0] + (R[5] * c[1] + R[8] * c[2]);
}

/* cascade_kinematic(cam, beta, terms, offset, par, gamma, out, n, p, q, flags, paper_sign,
 *                   rot, motion, arm, p_b_dot,
 *                   t, xk, q, v, p_b, x_dot[, B_perp, B_z, B_perp_dot, B_z_dot])
 * The ideal cascade's kinematic side in one call (CascadeRunner's compiled right-hand side;
 * the arguments fixed over a run come first, so the caller can bind them once):
 * the target's velocity p_b_dot (written) from its parent joint's world rotation rot (9,
 * column-major: Pinocchio's oMi[j].rotation memory), the joint's spatial velocity motion
 * (6: linear, angular, in the joint frame: Pinocchio's v[j]) and the target's arm in the joint
 * frame (3), as Pinocchio's LOCAL_WORLD_ALIGNED frame velocity, p_b_dot = R (v + w x arm)
 * with the same operations in the same order (frame_velocity_lwa), or, when rot, motion and
 * arm are empty, p_b_dot as given (a camera on a robot frame: p_b and p_b_dot are then the
 * target relative to that frame, computed by the caller); then
 * the law (7) features and area rate of the target at p_b (camera cam = [R row-major (9),
 * centre (3), fa_x, fa_y, O_x, O_y], beta), the SumOfSines reference at t (terms, offset as
 * in sum_of_sines), the kinematic regressor tensors (the paper 3R closed form when
 * paper_sign != 0, the B arrays omitted, else the B arrays given, or J and J_dot with the
 * CAMERA_ONLY flag) and the indirect loop (par, gamma, flags as in indirect_ibvs).
 * out (5n + 17 + p + q): [u (n), u_dot (n), xk_dot (2 + p + q), e_o (2), p_v (3), a_dot,
 *                   p_d (3), p_d_dot (3), p_d_ddot (3), then what the dynamic loops' kernels
 *                   read: sigma = v - u (n), (v + u)/2 (n), (v - u)/2 (n)]
 * x_dot (the cascade's state rate, [q, v, kinematic state, ...]): its first n entries set to v
 * and the kinematic state's 2 + p + q after the joints' 2n to xk_dot (empty: not written)
 * returns (status, ratio, proj_perp, proj_z, camera angle [rad] or 0): status 0 ok, 1 singular
 * J*_hat, 2 the target is
 * not in front of the camera (the caller's Python path then raises the right stop).
 */
static PyObject *cascade_kinematic(PyObject *self, PyObject *args) {
    Py_buffer bx, bq, bv, bp, bpd, bcam, bterms, boff, bpar, bgam, bout, bxd, brot, bmot, barm;
    Py_buffer bbp = {0}, bbz = {0}, bbpd = {0}, bbzd = {0}; /* optional: empty when omitted */
    double t, beta, paper_sign;
    int n, p, q, flags;
    if (!PyArg_ParseTuple(args, "O&dO&O&O&O&O&iiiidO&O&O&O&dO&O&O&O&O&|O&O&O&O&", KIN(bcam), &beta,
                          KIN(bterms), KIN(boff), KIN(bpar), KIN(bgam), KOUT(bout), &n, &p, &q,
                          &flags, &paper_sign, KIN(brot), KIN(bmot), KIN(barm), KOUT(bpd), &t,
                          KIN(bx), KIN(bq), KIN(bv), KIN(bp), KOUT(bxd), KIN(bbp), KIN(bbz),
                          KIN(bbpd), KIN(bbzd)))
        return NULL;
    PyObject *result = NULL;
    int m = p < 0 || q < 0 || p > MAXP || q > MAXP ? MAXP + 1 : p + q; /* refused below */
    Py_ssize_t d = sizeof(double);
    int paper = paper_sign != 0.0;
    double T[24 * MAXN];
    const double *Bp, *Bz, *Bpd, *Bzd;
    if (n < 3 || n > MAXN || p < 0 || q < 0 || p > MAXP || q > MAXP || m > MAXP ||
        bx.len != (2 + m) * d || bq.len != n * d ||
        bv.len != n * d || bp.len != 3 * d || bpd.len != 3 * d || bcam.len != 16 * d ||
        ((brot.len || bmot.len || barm.len) &&
         (brot.len != 9 * d || bmot.len != 6 * d || barm.len != 3 * d)) ||
        bterms.len % (4 * d) != 0 || !sines_valid(bterms.buf, COUNT(bterms) / 4) ||
        boff.len != 3 * d || bpar.len != NPAR * d ||
        ((flags & CAMERA_ANGLE) && (p != 4 || q != 2)) ||
        bgam.len != m * m * d || bout.len != (5 * n + 17 + m) * d ||
        (bxd.len != 0 && bxd.len < (2 * n + 2 + m) * d) ||
        (paper && (n != 3 || p != 4 || q != 2 || (flags & CAMERA_ONLY))) ||
        (!paper &&
         !resolve_tensors(&bbp, &bbz, &bbpd, &bbzd, n, p, q, flags, T, &Bp, &Bz, &Bpd, &Bzd))) {
        PyErr_SetString(PyExc_ValueError, "cascade_kinematic: buffer sizes do not match");
        goto done;
    }
    const double *pb = bp.buf, *pbd = bpd.buf, *cam = bcam.buf;
    double *out = bout.buf;
    if (brot.len) frame_velocity_lwa(brot.buf, bmot.buf, barm.buf, bpd.buf);
    /* law (7): features and the measured area rate (Camera.measure) */
    double dx = pb[0] - cam[9], dy = pb[1] - cam[10], dz = pb[2] - cam[11];
    double zc = cam[6] * dx + cam[7] * dy + cam[8] * dz;
    if (!(zc > 0.0)) {
        result = Py_BuildValue("(idiid)", 2, 0.0, 0, 0, 0.0);
        goto done;
    }
    double inv_bz = 1.0 / (beta * zc), a = inv_bz * inv_bz;
    double a_dot = -2.0 * beta * a * inv_bz * (cam[6] * pbd[0] + cam[7] * pbd[1] + cam[8] * pbd[2]);
    double pxy[2] = {cam[12] * (cam[0] * dx + cam[1] * dy + cam[2] * dz) / zc + cam[14],
                     cam[13] * (cam[3] * dx + cam[4] * dy + cam[5] * dz) / zc + cam[15]};
    double *pv = out + 2 * n + 4 + m;
    pv[0] = pxy[0]; pv[1] = pxy[1]; pv[2] = a; pv[3] = a_dot;
    /* the reference (SumOfSines) */
    double *ref = pv + 4;
    sines_fill(t, bterms.buf, bterms.len / (4 * d), boff.buf, ref);
    /* the tensors and the loop */
    if (paper) {
        paper3r_fill(bq.buf, bv.buf, paper_sign, T);
        Bp = T; Bpd = T + 24; Bz = T + 48; Bzd = T + 54;
    }
    double ratio = 0.0, angle = 0.0;
    int proj[2] = {0, 0};
    int singular = ibvs_core(bx.buf, Bp, Bz, Bpd, Bzd, pxy, a, a_dot, ref, ref + 3, ref + 6,
                             bv.buf, bpar.buf, bgam.buf, out, n, p, q, flags, &ratio, proj, &angle);
    const double *v = bv.buf;
    double *js = out + 2 * n + 17 + m;
    for (int i = 0; i < n; i++) {
        js[i] = v[i] - out[i];
        js[n + i] = 0.5 * (v[i] + out[i]);
        js[2 * n + i] = 0.5 * (v[i] - out[i]);
    }
    if (bxd.len) {
        double *xd = bxd.buf;
        memcpy(xd, v, (size_t)n * sizeof(double));
        memcpy(xd + 2 * n, out + 2 * n, (size_t)(2 + m) * sizeof(double));
    }
    result = Py_BuildValue("(idiid)", singular, ratio, proj[0], proj[1], angle);
done:
    RELEASE(&bx, &bq, &bv, &bp, &bpd, &bcam, &bterms, &boff, &bbp, &bbz, &bbpd, &bbzd, &bpar, &bgam,
            &bout, &bxd, &brot, &bmot, &barm);
    return result;
}

/* u = A^+ nu and its rate for a 3 x n Jacobian A (row-major) with rate Ad: A^-1 for n = 3,
 * A^T (A A^T)^-1 otherwise (ibvs_common.right_inverse_and_rate); returns the Hadamard ratio
 * of A (A A^T) and sets *ok = 0 when it is below tol or the matrix is singular */
static double right_inverse_and_rate(const double *A, const double *Ad, const double *nu,
                                     const double *nud, int n, double tol, double *u,
                                     double *ud, int *ok) {
    double M[9], inv[9], w[3], r[3], y[3];
    if (n == 3) {
        memcpy(M, A, sizeof M);
    } else {
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                double s = 0.0;
                for (int k = 0; k < n; k++) s += A[i * n + k] * A[j * n + k];
                M[3 * i + j] = s;
            }
    }
    int invertible;
    double ratio = inverse3(M, inv, &invertible);
    *ok = invertible && ratio >= tol;
    if (!*ok) return ratio;
    if (n == 3) {
        matvec3(inv, nu, u);
        for (int i = 0; i < 3; i++) r[i] = Ad[3 * i] * u[0] + Ad[3 * i + 1] * u[1] + Ad[3 * i + 2] * u[2];
        for (int i = 0; i < 3; i++) y[i] = nud[i] - r[i];
        matvec3(inv, y, ud);
        return ratio;
    }
    double Adw[MAXN];
    matvec3(inv, nu, w);
    for (int k = 0; k < n; k++) {
        u[k] = A[k] * w[0] + A[n + k] * w[1] + A[2 * n + k] * w[2];
        Adw[k] = Ad[k] * w[0] + Ad[n + k] * w[1] + Ad[2 * n + k] * w[2];
    }
    for (int i = 0; i < 3; i++) {
        double s = 0.0;
        for (int k = 0; k < n; k++) s += Ad[i * n + k] * u[k] + A[i * n + k] * Adw[k];
        y[i] = nud[i] - s;
    }
    matvec3(inv, y, w);
    for (int k = 0; k < n; k++) ud[k] = Adw[k] + A[k] * w[0] + A[n + k] * w[1] + A[2 * n + k] * w[2];
    return ratio;
}

/* mrac_ibvs(x, J, J_dot, p_xy, a, a_dot, p_d, p_d_dot, p_d_ddot, par, gamma1, gamma2, out, n)
 * -> (singular, ratio): the direct MRAC kinematic loop (DirectMRACIBVS.compute_reference):
 *   x     (12)   [p_f (2), theta1 (5), theta2 (4), theta_a]
 *   J, J_dot (3 x n) the target's Jacobian in the world and its rate
 *   par   (12)   [O_x, O_y, k_xy, k_a, 1/tau_f, gamma_a, P (2 x 2 row-major), s_z, singular_tol]
 *   gamma1 (5 x 5), gamma2 (4 x 4)
 *   out   (2n + 14) written: [u (n), u_dot (n), x_dot (12), e_f (2)]
 * singular: the Hadamard ratio of J (J J^T) is below singular_tol (out then incomplete) */
static PyObject *mrac_ibvs(PyObject *self, PyObject *args) {
    Py_buffer bx, bJ, bJd, bp, bpd, bpdd, bpddd, bpar, bG1, bG2, bout;
    double a, a_dot;
    int n;
    if (!PyArg_ParseTuple(args, "O&O&O&O&ddO&O&O&O&O&O&O&i", KIN(bx), KIN(bJ), KIN(bJd), KIN(bp),
                          &a, &a_dot, KIN(bpd), KIN(bpdd), KIN(bpddd), KIN(bpar), KIN(bG1),
                          KIN(bG2), KOUT(bout), &n))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t d = sizeof(double);
    if (n < 3 || n > MAXN || bx.len != 12 * d || bJ.len != 3 * n * d || bJd.len != 3 * n * d ||
        bp.len != 2 * d || bpd.len != 3 * d || bpdd.len != 3 * d || bpddd.len != 3 * d ||
        bpar.len != 12 * d || bG1.len != 25 * d || bG2.len != 16 * d ||
        bout.len != (2 * n + 14) * d) {
        PyErr_SetString(PyExc_ValueError, "mrac_ibvs: buffer sizes do not match");
        goto done;
    }
    const double *x = bx.buf, *pxy = bp.buf, *pd = bpd.buf, *vd = bpdd.buf, *ad = bpddd.buf;
    const double *par = bpar.buf, *G1 = bG1.buf, *G2 = bG2.buf;
    double *out = bout.buf, *xd = out + 2 * n;
    double fx = x[0], fy = x[1], th_a = x[11];
    const double *th1 = x + 2, *th2 = x + 7;
    double px = pxy[0], py = pxy[1];
    double Ox = par[0], Oy = par[1], k = par[2], ka = par[3], rf = par[4], ga = par[5];
    double p00 = par[6], p01 = par[7], p10 = par[8], p11 = par[9], sz = par[10], tol = par[11];
    /* filter, signals and control */
    double fxd = rf * (px - fx), fyd = rf * (py - fy);
    double nux = vd[0] - k * (fx - pd[0]), nuy = vd[1] - k * (fy - pd[1]);
    double nux_d = ad[0] - k * (fxd - vd[0]), nuy_d = ad[1] - k * (fyd - vd[1]);
    double e_a = a - pd[2];
    double nua = vd[2] - ka * e_a;
    double nua_d = ad[2] - ka * (a_dot - vd[2]);
    double g = th_a * nua / (2.0 * a);
    double cx = (fx - Ox) * g, cy = (fy - Oy) * g;
    double w2[4] = {nux, nuy, cx, cy};
    double u2 = 0.0;
    for (int i = 0; i < 4; i++) u2 += th2[i] * w2[i];
    double w1[5] = {nux, nuy, cx, cy, u2};
    double u1 = 0.0;
    for (int i = 0; i < 5; i++) u1 += th1[i] * w1[i];
    double z = -th_a * nua * pow(a, -1.5) / 2.0;
    /* adaptation (measured e_xy) and the depth law */
    double ex = px - pd[0], ey = py - pd[1];
    xd[0] = fxd; xd[1] = fyd;
    for (int r = 0; r < 5; r++) {
        double s = 0.0;
        for (int c = 0; c < 5; c++) s += G1[5 * r + c] * w1[c];
        xd[2 + r] = -ex * s;
    }
    for (int r = 0; r < 4; r++) {
        double s = 0.0;
        for (int c = 0; c < 4; c++) s += G2[4 * r + c] * w2[c];
        xd[7 + r] = -ey * s;
    }
    double th_a_dot = -ga * e_a * nua;
    xd[11] = th_a_dot;
    /* rates of the control signals (all known) */
    double g_d = (th_a_dot * nua + th_a * nua_d) / (2.0 * a) - g * a_dot / a;
    double cx_d = fxd * g + (fx - Ox) * g_d, cy_d = fyd * g + (fy - Oy) * g_d;
    double w2_d[4] = {nux_d, nuy_d, cx_d, cy_d};
    double u2_d = 0.0;
    for (int i = 0; i < 4; i++) u2_d += xd[7 + i] * w2[i] + th2[i] * w2_d[i];
    double w1_d[5] = {nux_d, nuy_d, cx_d, cy_d, u2_d};
    double u1_d = 0.0;
    for (int i = 0; i < 5; i++) u1_d += xd[2 + i] * w1[i] + th1[i] * w1_d[i];
    double z_d = -(th_a_dot * nua + th_a * nua_d) * pow(a, -1.5) / 2.0 +
                 0.75 * th_a * nua * pow(a, -2.5) * a_dot;
    /* the Cartesian command (PlanarCameraMixin._cartesian) and u = J^+ v_c */
    double ra = pow(a, -0.5), ra_dot = -0.5 * a_dot * ra / a;
    double m0 = p00 * u1 + p01 * u2, m1 = p10 * u1 + p11 * u2;
    double vc[3] = {m0 * ra, m1 * ra, sz * z};
    double vcd[3] = {(p00 * u1_d + p01 * u2_d) * ra + m0 * ra_dot,
                     (p10 * u1_d + p11 * u2_d) * ra + m1 * ra_dot, sz * z_d};
    int ok;
    double ratio = right_inverse_and_rate(bJ.buf, bJd.buf, vc, vcd, n, tol, out, out + n, &ok);
    out[2 * n + 12] = fx - px;
    out[2 * n + 13] = fy - py;
    result = Py_BuildValue("(id)", !ok, ratio);
done:
    RELEASE(&bx, &bJ, &bJd, &bp, &bpd, &bpdd, &bpddd, &bpar, &bG1, &bG2, &bout);
    return result;
}

/* S(s) of the sphere's interaction model (calibrated_ibvs._S), row-major 3 x 3 */
static void sphere_S(double sx, double sy, double sa, double Ox, double Oy, double *S) {
    double r = pow(sa, 0.5);
    S[0] = r; S[1] = 0.0; S[2] = -r * (sx - Ox);
    S[3] = 0.0; S[4] = r; S[5] = -r * (sy - Oy);
    S[6] = 0.0; S[7] = 0.0; S[8] = -2.0 * sa * r;
}

/* its rate along (vx, vy, va) (calibrated_ibvs._S_dot) */
static void sphere_S_dot(double sx, double sy, double sa, double vx, double vy, double va,
                         double Ox, double Oy, double *Sd) {
    double r = pow(sa, 0.5), rd = 0.5 * va / r;
    Sd[0] = rd; Sd[1] = 0.0; Sd[2] = -(rd * (sx - Ox) + r * vx);
    Sd[3] = 0.0; Sd[4] = rd; Sd[5] = -(rd * (sy - Oy) + r * vy);
    Sd[6] = 0.0; Sd[7] = 0.0; Sd[8] = -3.0 * r * va;
}

/* out (3 x n) = A (3 x 3) B (3 x n), both row-major */
static void mat3n(const double *A, const double *B, int n, double *out) {
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < n; k++)
            out[i * n + k] = A[3 * i] * B[k] + A[3 * i + 1] * B[n + k] + A[3 * i + 2] * B[2 * n + k];
}

/* calibrated_ibvs(J, J_dot, v, p_xy, a, a_dot, p_d, p_d_dot, p_d_ddot, M, K, par, mode, out, n)
 * -> (singular, ratio): classical IBVS with a believed camera (CalibratedIBVS.
 * compute_reference): M (3 x 3) = beta [K_perp; K_z] of the belief, K (3 x 3) the tracking
 * gain, par = [O_x, O_y, singular_tol], mode 0 current, 1 desired, 2 mean interaction;
 * out (2n) written: [u, u_dot]. singular: the Hadamard ratio of L (L L^T) below singular_tol */
static PyObject *calibrated_ibvs(PyObject *self, PyObject *args) {
    Py_buffer bJ, bJd, bv, bp, bpd, bpdd, bpddd, bM, bK, bpar, bout;
    double a, a_dot;
    int mode, n;
    if (!PyArg_ParseTuple(args, "O&O&O&O&ddO&O&O&O&O&O&iO&i", KIN(bJ), KIN(bJd), KIN(bv), KIN(bp),
                          &a, &a_dot, KIN(bpd), KIN(bpdd), KIN(bpddd), KIN(bM), KIN(bK), KIN(bpar),
                          &mode, KOUT(bout), &n))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t d = sizeof(double);
    if (n < 3 || n > MAXN || bJ.len != 3 * n * d || bJd.len != 3 * n * d || bv.len != n * d ||
        bp.len != 2 * d || bpd.len != 3 * d || bpdd.len != 3 * d || bpddd.len != 3 * d ||
        bM.len != 9 * d || bK.len != 9 * d || bpar.len != 3 * d || mode < 0 || mode > 2 ||
        bout.len != 2 * n * d) {
        PyErr_SetString(PyExc_ValueError, "calibrated_ibvs: buffer sizes do not match");
        goto done;
    }
    const double *v = bv.buf, *pxy = bp.buf, *pd = bpd.buf, *vd = bpdd.buf, *ad = bpddd.buf;
    const double *K = bK.buf, *par = bpar.buf;
    double Ox = par[0], Oy = par[1], px = pxy[0], py = pxy[1];
    double MJ[3 * MAXN], MJd[3 * MAXN], L[3 * MAXN], Ld[3 * MAXN], T[3 * MAXN];
    mat3n(bM.buf, bJ.buf, n, MJ);
    mat3n(bM.buf, bJd.buf, n, MJd);
    double Sc[9], S[9], Sdot[9], Sd[9], Sd_dot[9], w[3];
    sphere_S(px, py, a, Ox, Oy, Sc);
    for (int i = 0; i < 3; i++) {  /* the modelled image velocity S_c MJ v */
        double s = 0.0;
        for (int k = 0; k < n; k++) s += MJ[i * n + k] * v[k];
        w[i] = s;
    }
    double vx = Sc[0] * w[0] + Sc[1] * w[1] + Sc[2] * w[2];
    double vy = Sc[3] * w[0] + Sc[4] * w[1] + Sc[5] * w[2];
    if (mode == 0) {
        memcpy(S, Sc, sizeof S);
        sphere_S_dot(px, py, a, vx, vy, a_dot, Ox, Oy, Sdot);
    } else {
        sphere_S(pd[0], pd[1], pd[2], Ox, Oy, Sd);
        sphere_S_dot(pd[0], pd[1], pd[2], vd[0], vd[1], vd[2], Ox, Oy, Sd_dot);
        if (mode == 1) {
            memcpy(S, Sd, sizeof S);
            memcpy(Sdot, Sd_dot, sizeof Sdot);
        } else {
            double Sc_dot[9];
            sphere_S_dot(px, py, a, vx, vy, a_dot, Ox, Oy, Sc_dot);
            for (int i = 0; i < 9; i++) {
                S[i] = 0.5 * (Sc[i] + Sd[i]);
                Sdot[i] = 0.5 * (Sc_dot[i] + Sd_dot[i]);
            }
        }
    }
    mat3n(S, MJ, n, L);
    mat3n(Sdot, MJ, n, Ld);
    mat3n(S, MJd, n, T);
    for (int i = 0; i < 3 * n; i++) Ld[i] += T[i];
    double e[3] = {px - pd[0], py - pd[1], a - pd[2]};
    double r[3] = {vx - vd[0], vy - vd[1], a_dot - vd[2]}, nu[3], nud[3];
    for (int i = 0; i < 3; i++) {
        nu[i] = vd[i] - (K[3 * i] * e[0] + K[3 * i + 1] * e[1] + K[3 * i + 2] * e[2]);
        nud[i] = ad[i] - (K[3 * i] * r[0] + K[3 * i + 1] * r[1] + K[3 * i + 2] * r[2]);
    }
    int ok;
    double *out = bout.buf;
    double ratio = right_inverse_and_rate(L, Ld, nu, nud, n, par[2], out, out + n, &ok);
    result = Py_BuildValue("(id)", !ok, ratio);
done:
    RELEASE(&bJ, &bJd, &bv, &bp, &bpd, &bpdd, &bpddd, &bM, &bK, &bpar, &bout);
    return result;
}

/* all_finite(a, b) -> bool: whether every entry of the float64 buffers a and b is finite
 * (vservo.kernels.all_finite: the per-step and per-tick checks of states and commands) */
static PyObject *all_finite(PyObject *self, PyObject *args) {
    Py_buffer ba, bb;
    if (!PyArg_ParseTuple(args, "O&O&", KIN(ba), KIN(bb))) return NULL;
    PyObject *result = NULL;
    Py_ssize_t d = sizeof(double);
    if (ba.len % d != 0 || bb.len % d != 0) {
        PyErr_SetString(PyExc_ValueError, "all_finite: buffer sizes do not match");
        goto done;
    }
    const double *a = ba.buf, *b = bb.buf;
    int ok = 1;
    for (Py_ssize_t i = 0; ok && i < ba.len / d; i++) ok = isfinite(a[i]);
    for (Py_ssize_t i = 0; ok && i < bb.len / d; i++) ok = isfinite(b[i]);
    result = PyBool_FromLong(ok);
done:
    RELEASE(&ba, &bb);
    return result;
}

/* in_view(x, p_b, cam, bounds) -> bool: true when every x_i is finite and the target centre
 * p_b is strictly inside what Camera.visibility accepts (z_c > 0 and, when bounds (4: x_min,
 * x_max, y_min, y_max) is not empty, the centroid strictly inside them), with Camera's own
 * arithmetic (cam as in cascade_kinematic). False means "let the Python check decide" (it
 * raises the stop with its reason, or accepts a centroid exactly on the border). */
static PyObject *in_view(PyObject *self, PyObject *args) {
    Py_buffer bx, bp, bcam, bb;
    if (!PyArg_ParseTuple(args, "O&O&O&O&", KIN(bx), KIN(bp), KIN(bcam), KIN(bb))) return NULL;
    PyObject *result = NULL;
    Py_ssize_t d = sizeof(double);
    if (bx.len % d != 0 || bp.len != 3 * d || bcam.len != 16 * d ||
        (bb.len != 0 && bb.len != 4 * d)) {
        PyErr_SetString(PyExc_ValueError, "in_view: buffer sizes do not match");
        goto done;
    }
    const double *x = bx.buf, *p = bp.buf, *cam = bcam.buf, *b = bb.buf;
    int ok = 1;
    for (Py_ssize_t i = 0; ok && i < bx.len / d; i++) ok = isfinite(x[i]);
    double dx = p[0] - cam[9], dy = p[1] - cam[10], dz = p[2] - cam[11];
    double X = cam[0] * dx + cam[1] * dy + cam[2] * dz;
    double Y = cam[3] * dx + cam[4] * dy + cam[5] * dz;
    double Z = cam[6] * dx + cam[7] * dy + cam[8] * dz;
    ok = ok && Z > 0.0;
    if (ok && bb.len) {
        double xc = cam[12] * X / Z + cam[14], yc = cam[13] * Y / Z + cam[15];
        ok = b[0] < xc && xc < b[1] && b[2] < yc && yc < b[3];
    }
    result = PyBool_FromLong(ok);
done:
    RELEASE(&bx, &bp, &bcam, &bb);
    return result;
}

/* slotine_li(columns, sigma, K_D, gamma, tau, Y_g, Y_0, a_hat, a_dot): Slotine-Li (21)-(22),
 * tau = Y a_hat - K_D sigma and a_dot = -gamma Y^T sigma, on the regressor
 * Y = (Y_g - Y_0)[:, columns] without forming it: FullInertial's two-call polarization passes
 * both terms (n x D row-major) and BaseParameters its columns (d int64 indices in [0, D));
 * any other regressor passes Y as Y_g, an empty Y_0 (no correction) and empty columns (all);
 * the arguments a caller can bind once come first */
static PyObject *slotine_li(PyObject *self, PyObject *args) {
    Py_buffer bg, b0, bc, ba, bs, bK, bG, bt, bad;
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&O&O&O&O&", KINDEX(bc), KIN(bs), KIN(bK), KIN(bG),
                          KOUT(bt), KIN(bg), KIN(b0), KIN(ba), KOUT(bad)))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t dd = sizeof(double), n = bs.len / dd, d = ba.len / dd;
    Py_ssize_t D = n > 0 ? bg.len / (n * dd) : 0, nc = bc.len / (Py_ssize_t)sizeof(long long);
    const long long *cols = bc.buf;
    int ok = n >= 1 && d >= 1 && d <= MAXP && bg.len == n * D * dd &&
             (b0.len == bg.len || b0.len == 0) &&
             bK.len == n * n * dd && bG.len == d * d * dd && bt.len == n * dd &&
             bad.len == d * dd && bc.len % (Py_ssize_t)sizeof(long long) == 0 &&
             (nc == 0 ? D == d : nc == d);
    for (Py_ssize_t k = 0; ok && k < nc; k++) ok = cols[k] >= 0 && cols[k] < D;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "slotine_li: buffer sizes do not match");
        goto done;
    }
    const double *Yg = bg.buf, *Y0 = b0.len ? b0.buf : NULL, *ah = ba.buf, *sg = bs.buf,
                 *K = bK.buf, *G = bG.buf;
    double *tau = bt.buf, *adot = bad.buf, phi[MAXP];
    for (Py_ssize_t k = 0; k < d; k++) phi[k] = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *rg = Yg + i * D, *r0 = Y0 ? Y0 + i * D : NULL;
        double s = 0.0;
        for (Py_ssize_t k = 0; k < d; k++) {
            Py_ssize_t c = nc ? (Py_ssize_t)cols[k] : k;
            double y = r0 ? rg[c] - r0[c] : rg[c];
            s += y * ah[k];
            phi[k] += sg[i] * y;
        }
        for (Py_ssize_t j = 0; j < n; j++) s -= K[i * n + j] * sg[j];
        tau[i] = s;
    }
    for (Py_ssize_t r = 0; r < d; r++) {
        double s = 0.0;
        for (Py_ssize_t k = 0; k < d; k++) s += G[r * d + k] * phi[k];
        adot[r] = -s;
    }
    Py_INCREF(Py_None);
    result = Py_None;
done:
    RELEASE(&bg, &b0, &bc, &ba, &bs, &bK, &bG, &bt, &bad);
    return result;
}

/* slotine_li_paper3r(u, u_dot, K_D, gamma, tau, sigma, q, v, a_hat, a_dot): the paper 3R
 * regressor and Slotine-Li (21)-(22) in one call, sigma = v - u (written); the arguments a
 * caller can bind once come first */
static PyObject *slotine_li_paper3r(PyObject *self, PyObject *args) {
    Py_buffer bq, bv, bu, bud, ba, bK, bG, bt, bad, bs;
    if (!PyArg_ParseTuple(args, "O&O&O&O&O&O&O&O&O&O&", KIN(bu), KIN(bud), KIN(bK), KIN(bG),
                          KOUT(bt), KOUT(bs), KIN(bq), KIN(bv), KIN(ba), KOUT(bad)))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t d3 = 3 * sizeof(double), d6 = 6 * sizeof(double);
    if (bq.len != d3 || bv.len != d3 || bu.len != d3 || bud.len != d3 || ba.len != d6 ||
        bK.len != 3 * d3 || bG.len != 6 * d6 || bt.len != d3 || bad.len != d6 || bs.len != d3) {
        PyErr_SetString(PyExc_ValueError, "slotine_li_paper3r: buffer sizes do not match");
        goto done;
    }
    double Y[18], *sg = bs.buf;
    const double *v = bv.buf, *u = bu.buf;
    for (int i = 0; i < 3; i++) sg[i] = v[i] - u[i];
    paper3r_dyn_fill(bq.buf, v, u, bud.buf, Y);
    slotine_core(Y, ba.buf, sg, bK.buf, bG.buf, 3, 6, bt.buf, bad.buf);
    Py_INCREF(Py_None);
    result = Py_None;
done:
    RELEASE(&bq, &bv, &bu, &bud, &ba, &bK, &bG, &bt, &bad, &bs);
    return result;
}

/* ------------------------------------------------------------------ the embedded RK loop
 * erk_integrate(f, on_sample, on_step, empty, as_f64, t, x0, k0, t_end, samples, k, c, a, b, e,
 *               order, rtol, atol, h, h_max, h_min, stats) -> (status, t, h)
 *
 * The accepted-step loop of vservo.simulation.integrators.EmbeddedRK (its Python loop,
 * EmbeddedRK._loop_reference, is the specification; tests/test_integrators.py checks the two
 * against each other): FSAL tableau (c, a row-major s x s, b, e), PI step control, error norm
 * sqrt(mean((e_i / (atol + rtol max(|x0_i|, |x1_i|)))^2)), cubic Hermite output at the sample
 * times from index k. f(t, x), on_step(t, x) and on_sample(t, x) are Python callables given
 * fresh float64 arrays made by empty(n); an exception they raise propagates; f's result goes
 * through as_f64 when it is not a float64 C-contiguous buffer. stats (float64
 * [steps, rejected, evaluations]) is updated as the loop goes, so it survives an exception.
 * status: 0 reached t_end, 1 step size underflow, 2 non-finite derivative (at the returned t). */
static PyObject *new_array(PyObject *empty, PyObject *size, const double *src, Py_ssize_t n) {
    PyObject *arr = PyObject_CallOneArg(empty, size);
    if (arr == NULL) return NULL;
    Py_buffer b;
    if (PyObject_GetBuffer(arr, &b, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) {
        Py_DECREF(arr);
        return NULL;
    }
    if (b.len != (Py_ssize_t)(n * sizeof(double))) {
        PyBuffer_Release(&b);
        Py_DECREF(arr);
        PyErr_SetString(PyExc_ValueError, "erk_integrate: empty(n) gave a wrong buffer");
        return NULL;
    }
    memcpy(b.buf, src, n * sizeof(double));
    PyBuffer_Release(&b);
    return arr;
}

/* calls fn(t, x) with a fresh array holding x; returns its result (new reference) */
static PyObject *call_tx(PyObject *fn, PyObject *empty, PyObject *size, double t, const double *x,
                         Py_ssize_t n) {
    PyObject *arr = new_array(empty, size, x, n);
    if (arr == NULL) return NULL;
    PyObject *tt = PyFloat_FromDouble(t);
    if (tt == NULL) {
        Py_DECREF(arr);
        return NULL;
    }
    PyObject *args[2] = {tt, arr};
    PyObject *r = PyObject_Vectorcall(fn, args, 2, NULL);
    Py_DECREF(tt);
    Py_DECREF(arr);
    return r;
}

/* dst = f(t, x) (n); a result that is not a float64 C-contiguous buffer goes through
 * as_f64 (numpy.ascontiguousarray(., float)) first; 0 on success */
static int eval_f(PyObject *f, PyObject *empty, PyObject *as_f64, PyObject *size, double t,
                  const double *x, Py_ssize_t n, double *dst) {
    PyObject *r = call_tx(f, empty, size, t, x, n);
    if (r == NULL) return -1;
    for (int attempt = 0; attempt < 2; attempt++) {
        Py_buffer b;
        int ok = 0;
        if (PyObject_GetBuffer(r, &b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) == 0) {
            ok = b.len == (Py_ssize_t)(n * sizeof(double)) && b.format != NULL &&
                 strcmp(b.format, "d") == 0;
            if (ok) memcpy(dst, b.buf, n * sizeof(double));
            PyBuffer_Release(&b);
        } else {
            PyErr_Clear();
        }
        if (ok) {
            Py_DECREF(r);
            return 0;
        }
        if (attempt == 0) {
            PyObject *conv = PyObject_CallOneArg(as_f64, r);
            Py_DECREF(r);
            if (conv == NULL) return -1;
            r = conv;
        }
    }
    Py_DECREF(r);
    PyErr_SetString(PyExc_ValueError, "erk_integrate: f returned an array of the wrong size");
    return -1;
}

static PyObject *erk_integrate(PyObject *self, PyObject *args) {
    PyObject *f, *on_sample, *on_step, *empty, *as_f64;
    double t, t_end, rtol, atol, h, h_max, h_min;
    Py_ssize_t k;
    int order;
    Py_buffer bx, bk0, bs, bc, ba, bb, be, bst;
    if (!PyArg_ParseTuple(args, "OOOOOdO&O&dO&nO&O&O&O&idddddO&", &f, &on_sample, &on_step, &empty,
                          &as_f64, &t, KIN(bx), KIN(bk0), &t_end, KIN(bs), &k, KIN(bc), KIN(ba),
                          KIN(bb), KIN(be), &order, &rtol, &atol, &h, &h_max, &h_min, KOUT(bst)))
        return NULL;
    Py_ssize_t n = bx.len / sizeof(double), ns = bs.len / sizeof(double);
    int s = (int)(bc.len / sizeof(double));
    PyObject *result = NULL, *size = NULL;
    double *work = NULL;
    /* the sizes, the sample index and the numbers that bound the loop (a NaN or infinite
     * time, a step or a smallest step not > 0 would never end it; a NaN first step, from a
     * non-finite derivative, ends it as an underflow or a non-finite derivative) */
    if (n < 1 || bk0.len != bx.len || s < 2 || s > MAXS ||
        ba.len != (Py_ssize_t)(s * s * sizeof(double)) || bb.len != bc.len ||
        be.len != bc.len || bst.len != 3 * sizeof(double) || order < 1 || k < 0 || k > ns ||
        !isfinite(t) || !isfinite(t_end) || h <= 0.0 || !(h_max > 0.0) ||
        !(h_min > 0.0) || !isfinite(h_min) || !(rtol >= 0.0) || !(atol >= 0.0)) {
        PyErr_SetString(PyExc_ValueError,
                        "erk_integrate: buffer sizes, sample index or step sizes do not match");
        goto done;
    }
    const double *samples = bs.buf, *c = bc.buf, *a = ba.buf, *bw = bb.buf, *ew = be.buf;
    double *stats = bst.buf;
    size = PyLong_FromSsize_t(n);
    work = PyMem_Malloc((size_t)(s + 4) * n * sizeof(double));
    if (size == NULL || work == NULL) {
        if (work == NULL) PyErr_NoMemory();
        goto done;
    }
    double *K = work, *x = work + s * n, *x1 = x + n, *xs = x1 + n, *xh = xs + n;
    memcpy(x, bx.buf, n * sizeof(double));
    memcpy(K, bk0.buf, n * sizeof(double));
    double alpha = 0.7 / order, beta = 0.4 / order, err_prev = 1e-4;
    int rejected_last = 0, status = 0;
    while (t < t_end) {
        int last = t + h >= t_end * (1 - 1e-15) - 1e-15;
        if (last) h = t_end - t;
        for (int i = 1; i < s; i++) {
            for (Py_ssize_t j = 0; j < n; j++) {
                double acc = 0.0;
                for (int l = 0; l < i; l++) acc += a[i * s + l] * K[l * n + j];
                xs[j] = x[j] + h * acc;
            }
            if (eval_f(f, empty, as_f64, size, t + c[i] * h, xs, n, K + i * n) < 0) goto done;
            stats[2] += 1.0;
        }
        double sum = 0.0;
        int finite_k = 1;
        for (Py_ssize_t j = 0; j < n; j++) {
            double acc = 0.0, eacc = 0.0;
            for (int l = 0; l < s; l++) {
                acc += bw[l] * K[l * n + j];
                eacc += ew[l] * K[l * n + j];
            }
            x1[j] = x[j] + h * acc;
            double m0 = fabs(x[j]), m1 = fabs(x1[j]);
            double q = h * eacc / (atol + rtol * (m0 > m1 ? m0 : m1));
            sum += q * q;
        }
        double err = sqrt(sum / n);
        if (!isfinite(err)) {
            for (Py_ssize_t j = 0; j < s * n; j++)
                if (!isfinite(K[j])) finite_k = 0;
            if (!finite_k) {
                status = 2;
                break;
            }
            err = 1e3;
        }
        if (err <= 1.0) {
            double t1 = last ? t_end : t + h;
            if (!(t1 > t)) { /* h below the resolution of t: no step would advance it */
                status = 1;
                break;
            }
            stats[0] += 1.0;
            PyObject *r = call_tx(on_step, empty, size, t1, x1, n);
            if (r == NULL) goto done;
            Py_DECREF(r);
            const double *f0 = K, *f1 = K + (s - 1) * n;
            double hh = t1 - t;
            while (k < ns && samples[k] <= t1 * (1 + 1e-14)) {
                double ts = samples[k];
                const double *out = x1;
                if (ts < t1) {
                    double u = (ts - t) / hh, u2 = u * u, u3 = u2 * u;
                    double h00 = 2 * u3 - 3 * u2 + 1, h10 = (u3 - 2 * u2 + u) * hh,
                           h01 = -2 * u3 + 3 * u2, h11 = (u3 - u2) * hh;
                    for (Py_ssize_t j = 0; j < n; j++)
                        xh[j] = h00 * x[j] + h10 * f0[j] + h01 * x1[j] + h11 * f1[j];
                    out = xh;
                }
                r = call_tx(on_sample, empty, size, ts, out, n);
                if (r == NULL) goto done;
                Py_DECREF(r);
                k++;
            }
            t = t1;
            memcpy(x, x1, n * sizeof(double));
            memcpy(K, f1, n * sizeof(double));
            double fac = err > 0 ? 0.9 * pow(err, -alpha) * pow(err_prev, beta) : 5.0;
            fac = fac < 0.2 ? 0.2 : (fac > 5.0 ? 5.0 : fac);
            if (rejected_last && fac > 1.0) fac = 1.0;
            h = h * fac < h_max ? h * fac : h_max;
            err_prev = err > 1e-4 ? err : 1e-4;
            rejected_last = 0;
        } else {
            stats[1] += 1.0;
            double fac = 0.9 * pow(err, -1.0 / order);
            h *= fac > 0.2 ? fac : 0.2;
            rejected_last = 1;
        }
        if (!(h >= h_min) && t < t_end) { /* a NaN step too */
            status = 1;
            break;
        }
    }
    result = Py_BuildValue("idd", status, t, h);
done:
    Py_XDECREF(size);
    PyMem_Free(work);
    RELEASE(&bx, &bk0, &bs, &bc, &ba, &bb, &be, &bst);
    return result;
}

/* in _rigid_body.c */
PyObject *slotine_li_tree(PyObject *self, PyObject *args);
/* in _mounts.c */
PyObject *view_kinematics(PyObject *self, PyObject *args);
PyObject *relative_kinematics(PyObject *self, PyObject *args);
/* in _point_ibvs.c */
PyObject *point_rates(PyObject *self, PyObject *args);
PyObject *point_ibvs_law(PyObject *self, PyObject *args);

static PyMethodDef methods[] = {
    {"point_rates", point_rates, METH_VARARGS,
     "The adaptive point IBVS law's rates; see _point_ibvs.c."},
    {"point_ibvs_law", point_ibvs_law, METH_VARARGS,
     "Classical point IBVS, u = J_s^+ nu; see _point_ibvs.c."},
    {"view_kinematics", view_kinematics, METH_VARARGS,
     "A View's points and their rates in the camera frame; see _mounts.c."},
    {"relative_kinematics", relative_kinematics, METH_VARARGS,
     "The target relative to a moving frame, with J and J_dot; see _mounts.c."},
    {"slotine_li_tree", slotine_li_tree, METH_VARARGS,
     "Slotine-Li on a tree of 1-DoF joints, no regressor formed; see _rigid_body.c."},
    {"erk_integrate", erk_integrate, METH_VARARGS,
     "The accepted-step loop of EmbeddedRK; see the C source."},
    {"slotine_li_paper3r", slotine_li_paper3r, METH_VARARGS,
     "The paper 3R Slotine-Li regressor and update in one call; see the C source."},
    {"calibrated_ibvs", calibrated_ibvs, METH_VARARGS,
     "Classical IBVS with a believed camera; see the C source."},
    {"mrac_ibvs", mrac_ibvs, METH_VARARGS, "The direct MRAC kinematic loop; see the C source."},
    {"all_finite", all_finite, METH_VARARGS, "Whether two float64 buffers are finite."},
    {"in_view", in_view, METH_VARARGS, "The runner's per-step check, fast path; see the C source."},
    {"cascade_kinematic", cascade_kinematic, METH_VARARGS,
     "The ideal cascade's kinematic side in one call; see the C source."},
    {"sum_of_sines", sum_of_sines, METH_VARARGS, "A SumOfSines reference; see the C source."},
    {"paper3r_dynamic", paper3r_dynamic, METH_VARARGS,
     "The paper 3R Slotine-Li regressor (3 x 6); see the C source."},
    {"slotine_li", slotine_li, METH_VARARGS, "The Slotine-Li torque and update; see the C source."},
    {"paper3r_tensors", paper3r_tensors, METH_VARARGS,
     "The paper 3R kinematic regressor tensors (60 numbers); see the C source."},
    {"indirect_ibvs", indirect_ibvs, METH_VARARGS,
     "One evaluation of IndirectAdaptiveIBVS (standard options); see the C source."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels",
                                    "Compiled kernels of vservo's built-in controllers.", -1,
                                    methods};

/* the module, with LIMITS: the sizes beyond which the kernels refuse their arguments
 * (vservo.kernels.fits; the callers run the numpy references there) */
PyMODINIT_FUNC PyInit__kernels(void) {
    PyObject *mod = PyModule_Create(&module);
    if (mod == NULL) return NULL;
    PyObject *limits = Py_BuildValue("{sisisisisisi}", "joints", MAXN, "parameters", MAXP,
                                     "tree_joints", MAXJ, "tree_parameters", MAXD,
                                     "point_features", MAXM, "stages", MAXS);
    if (limits == NULL || PyModule_AddObject(mod, "LIMITS", limits) < 0) {
        Py_XDECREF(limits);
        Py_DECREF(mod);
        return NULL;
    }
    return mod;
}
