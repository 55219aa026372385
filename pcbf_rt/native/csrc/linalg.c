/* Small linear algebra that rounds exactly as the Python engine does.
 *
 * The LMI block's closed loop amplifies a last-bit difference to 1e-4 within a few thousand
 * steps (measured: a 1e-13 change of x0 moves u by 5e-5 on the paper's LMI example at
 * dt = 0.001), so the two engines agree to 1e-9 only if they round identically:
 *  - hypot: Python's math.hypot is correctly rounded (glibc's hypot is not, in ~1e-3 of
 *    cases); pcbf_hypot is correctly rounded too (error-free transformations, then the
 *    nearer of the two neighbours of sqrt);
 *  - products: NumPy's matmul and dot call its bundled BLAS; linked into Python the step
 *    calls the same BLAS functions with the arguments NumPy's dispatch would pass
 *    (numpy/_core/src/umath/matmul.c.src: dot, gemv, gemm by the operands' shapes), and
 *    exported it computes them with plain loops in the same dispatch.
 */

typedef int64_t pcbf_blasint;
typedef void (*pcbf_dgemm_t)(int, int, int, pcbf_blasint, pcbf_blasint, pcbf_blasint, double,
                             const double *, pcbf_blasint, const double *, pcbf_blasint, double,
                             double *, pcbf_blasint);
typedef void (*pcbf_dgemv_t)(int, int, pcbf_blasint, pcbf_blasint, double, const double *,
                             pcbf_blasint, const double *, pcbf_blasint, double, double *,
                             pcbf_blasint);
typedef double (*pcbf_ddot_t)(pcbf_blasint, const double *, pcbf_blasint, const double *,
                              pcbf_blasint);

enum { CBLAS_ROW = 101, CBLAS_COL = 102, CBLAS_NOTRANS = 111, CBLAS_TRANS = 112 };

static pcbf_dgemm_t pcbf_dgemm = NULL;
static pcbf_dgemv_t pcbf_dgemv = NULL;
static pcbf_ddot_t pcbf_ddot = NULL;

/* ------------------------------------------------------------------ hypot */

static void two_sum(double a, double b, double *s, double *e) {
    double t;
    *s = a + b;
    t = *s - a;
    *e = (a - (*s - t)) + (b - t);
}

static void split(double a, double *hi, double *lo) {
    double c = 134217729.0 * a; /* 2^27 + 1 */
    *hi = c - (c - a);
    *lo = a - *hi;
}

static void two_prod(double a, double b, double *p, double *e) {
    double ah, al, bh, bl;
    *p = a * b;
    split(a, &ah, &al);
    split(b, &bh, &bl);
    *e = ((ah * bh - *p) + ah * bl + al * bh) + al * bl;
}

/* sqrt(x^2 + y^2), correctly rounded (as Python's math.hypot). */
static double pcbf_hypot(double x, double y) {
    double a = fabs(x), b = fabs(y), t, scale, p, pe, q, qe, s, se, h, hh, hhe, r, up, down;
    int e;
    if (isinf(a) || isinf(b)) return PCBF_INF;
    if (a != a || b != b) return NAN;
    if (a < b) {
        t = a;
        a = b;
        b = t;
    }
    if (b == 0.0) return a;
    frexp(a, &e);
    if (e < -1000) { /* 2^-e would overflow: scale up first (exact) */
        double s1 = ldexp(1.0, 600);
        return pcbf_hypot(a * s1, b * s1) / s1;
    }
    scale = ldexp(1.0, -e); /* exact */
    a *= scale;
    b *= scale; /* a in [0.5, 1): exact */
    two_prod(a, a, &p, &pe);
    two_prod(b, b, &q, &qe);
    two_sum(p, q, &s, &se);
    h = sqrt(s);
    /* r = (a^2 + b^2) - h^2, to ~2^-106 relative */
    two_prod(h, h, &hh, &hhe);
    r = ((s - hh) - hhe) + (se + (pe + qe));
    up = nextafter(h, PCBF_INF) - h;
    down = h - nextafter(h, 0.0);
    /* round to the nearer of h and its neighbours: compare with the midpoints */
    if (r > h * up + 0.25 * up * up) {
        h += up;
    } else if (r < -(h * down - 0.25 * down * down)) {
        h -= down;
    }
    return h / scale;
}

/* --------------------------------------------------------------- products */

/* DOUBLE_dot: 0 + sum_i x_i y_i, through ddot when linked. */
static double np_dot(int n, const double *x, int incx, const double *y, int incy) {
    double sum = 0.0;
    int i;
    if (pcbf_ddot) return sum + pcbf_ddot(n, x, incx, y, incy);
    for (i = 0; i < n; i++) sum += x[i * incx] * y[i * incy];
    return sum;
}

/* gemv as NumPy's DOUBLE_gemv calls it: y = A x with A m x n (strides in elements). */
static void np_gemv(const double *A, int a_m, int a_n, const double *x, int incx, double *y,
                    int incy, int m, int n) {
    int i, j;
    if (pcbf_dgemv) {
        if (a_n == 1 && a_m >= n) /* C-contiguous rows */
            pcbf_dgemv(CBLAS_COL, CBLAS_TRANS, n, m, 1.0, A, a_m, x, incx, 0.0, y, incy);
        else /* Fortran order */
            pcbf_dgemv(CBLAS_ROW, CBLAS_TRANS, n, m, 1.0, A, a_n, x, incx, 0.0, y, incy);
        return;
    }
    for (i = 0; i < m; i++) {
        double acc = 0.0;
        for (j = 0; j < n; j++) acc += A[i * a_m + j * a_n] * x[j * incx];
        y[i * incy] = acc;
    }
}

/* NumPy's matmul of A (m x n) and B (n x p) into O (m x p), every operand given by its
 * element strides (rs, cs); a vector operand has p = 1 (or m = 1) and stride 1. */
static void np_matmul(int m, int n, int p, const double *A, int a_rs, int a_cs,
                      const double *B, int b_rs, int b_cs, double *O, int o_rs, int o_cs) {
    int i, j, k;
    if (m == 0 || n == 0 || p == 0) return;
    if (m == 1 && p == 1) { /* scalar out: dot */
        O[0] = np_dot(n, A, a_cs, B, b_rs);
        return;
    }
    if (n == 1 || (m > 1 && p > 1 && !pcbf_dgemm)) { /* no BLAS: NumPy's inner loop */
        for (i = 0; i < m; i++)
            for (j = 0; j < p; j++) {
                double acc = 0.0;
                for (k = 0; k < n; k++) acc += A[i * a_rs + k * a_cs] * B[k * b_rs + j * b_cs];
                O[i * o_rs + j * o_cs] = acc;
            }
        return;
    }
    if (m == 1) { /* vector @ matrix: gemv on B's transpose */
        np_gemv(B, b_cs, b_rs, A, a_cs, O, o_cs, p, n);
        return;
    }
    if (p == 1) { /* matrix @ vector */
        np_gemv(A, a_rs, a_cs, B, b_rs, O, o_rs, m, n);
        return;
    }
    /* matrix @ matrix, every operand C-contiguous by rows (the only case the step has) */
    pcbf_dgemm(CBLAS_ROW, CBLAS_NOTRANS, CBLAS_NOTRANS, m, p, n, 1.0, A, a_rs, B, b_rs, 0.0, O,
               o_rs);
}
