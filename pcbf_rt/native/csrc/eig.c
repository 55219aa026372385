/* Symmetric eigen-decompositions for the LMI eigen-cuts and the guard (docs/lmi.md).
 *
 * 2x2: the closed forms of pcbf_rt/constraints/lmi_small.py (same formulas, same order).
 * r x r: cyclic Jacobi rotations to machine precision, eigenvalues ascending, eigenvectors
 * as the columns of V (row-major r x r). An eigen-cut uses vec(xi xi^T), which does not
 * depend on the sign of xi.
 */

/* lmi_small.proj2: eigenvalues and the projector parameters (p, q) of [[a, b], [b, d]]. */
static void pcbf_proj2(double m11, double m12, double m22, double *lo, double *hi, double *p,
                       double *q) {
    double mean = 0.5 * (m11 + m22), half = 0.5 * (m11 - m22);
    double rad = pcbf_hypot(half, m12);
    if (rad > 0.0) {
        *lo = mean - rad;
        *hi = mean + rad;
        *p = 0.5 * (half / rad);
        *q = 0.5 * (m12 / rad);
    } else {
        *lo = *hi = mean;
        *p = copysign(0.5, half);
        *q = 0.0;
    }
}

/* lmi_small.lam_min2. */
static double pcbf_lam_min2(double a, double b, double d) {
    return 0.5 * (a + d) - pcbf_hypot(0.5 * (a - d), b);
}

/* Jacobi eigen-decomposition of the symmetric r x r matrix M (row-major, only read).
 * w: eigenvalues ascending (r); V: eigenvectors as columns (r x r); work: r*r scratch. */
static void pcbf_sym_eig(int r, const double *M, double *w, double *V, double *work) {
    double *a = work;
    int i, j, k, sweep;
    if (r == 2) {
        double lo, hi, c, s, half = 0.5 * (M[0] - M[3]);
        double theta = 0.5 * atan2(M[1], half);
        double mean = 0.5 * (M[0] + M[3]), rad = pcbf_hypot(half, M[1]);
        lo = mean - rad;
        hi = mean + rad;
        c = cos(theta);
        s = sin(theta);
        w[0] = lo;
        w[1] = hi;
        V[0] = -s; V[2] = c;  /* xi_min = (-s, c) */
        V[1] = c;  V[3] = s;  /* xi_max = (c, s) */
        return;
    }
    for (i = 0; i < r; i++)
        for (j = 0; j < r; j++) {
            a[i * r + j] = 0.5 * (M[i * r + j] + M[j * r + i]);
            V[i * r + j] = i == j ? 1.0 : 0.0;
        }
    for (sweep = 0; sweep < 100; sweep++) {
        double off = 0.0, diag = 0.0;
        for (i = 0; i < r; i++) {
            diag += a[i * r + i] * a[i * r + i];
            for (j = i + 1; j < r; j++) off += a[i * r + j] * a[i * r + j];
        }
        if (off <= 1e-34 * diag || off == 0.0) break;
        for (i = 0; i < r - 1; i++)
            for (j = i + 1; j < r; j++) {
                double apq = a[i * r + j], app, aqq, tau, t, c, s;
                if (apq == 0.0) continue;
                app = a[i * r + i];
                aqq = a[j * r + j];
                tau = (aqq - app) / (2.0 * apq);
                t = (tau >= 0.0 ? 1.0 : -1.0) / (fabs(tau) + sqrt(1.0 + tau * tau));
                c = 1.0 / sqrt(1.0 + t * t);
                s = t * c;
                for (k = 0; k < r; k++) { /* columns i, j */
                    double aki = a[k * r + i], akj = a[k * r + j];
                    a[k * r + i] = c * aki - s * akj;
                    a[k * r + j] = s * aki + c * akj;
                }
                for (k = 0; k < r; k++) { /* rows i, j */
                    double aik = a[i * r + k], ajk = a[j * r + k];
                    a[i * r + k] = c * aik - s * ajk;
                    a[j * r + k] = s * aik + c * ajk;
                }
                for (k = 0; k < r; k++) {
                    double vki = V[k * r + i], vkj = V[k * r + j];
                    V[k * r + i] = c * vki - s * vkj;
                    V[k * r + j] = s * vki + c * vkj;
                }
            }
    }
    for (i = 0; i < r; i++) w[i] = a[i * r + i];
    for (i = 1; i < r; i++) { /* insertion sort, ascending, columns of V alike */
        for (j = i; j > 0 && w[j - 1] > w[j]; j--) {
            double tmp = w[j];
            w[j] = w[j - 1];
            w[j - 1] = tmp;
            for (k = 0; k < r; k++) {
                tmp = V[k * r + j];
                V[k * r + j] = V[k * r + j - 1];
                V[k * r + j - 1] = tmp;
            }
        }
    }
}

/* Smallest eigenvalue of a symmetric r x r matrix (-inf if it is not finite). */
static double pcbf_lam_min(int r, const double *M, double *w, double *V, double *work) {
    int i;
    for (i = 0; i < r * r; i++)
        if (!isfinite(M[i])) return -PCBF_INF;
    if (r == 1) return M[0];
    if (r == 2) return pcbf_lam_min2(M[0], M[1], M[3]);
    pcbf_sym_eig(r, M, w, V, work);
    return w[0];
}
