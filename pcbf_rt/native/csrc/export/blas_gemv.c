/* The gemv kernels of blas.c (OpenBLAS's dgemv_n_4.c and dgemv_t_4.c with their Haswell and
 * SSE2 micro-kernels), included by blas.c after its types, block sizes and scratch buffers. */
/* ------------------------------------------------------------- dgemv (N) */

/* y += alpha A x over four columns (the Haswell 4x4 kernel): two FMA pairs, then alpha. */
static void pcbf_ob_n4x4(pcbf_ob_int nb, const double *const ap[4], const double *x, double *y,
                         double alpha) {
    pcbf_ob_int i;
    for (i = 0; i < nb; i++) {
        double t4 = ap[0][i] * x[0], t5 = ap[1][i] * x[1];
        t4 = fma(ap[2][i], x[2], t4);
        t5 = fma(ap[3][i], x[3], t5);
        y[i] = fma(alpha, t4 + t5, y[i]);
    }
}

/* Two columns (the Haswell 4x2 kernel). */
static void pcbf_ob_n4x2(pcbf_ob_int nb, const double *a0, const double *a1, const double *x,
                         double *y, double alpha) {
    pcbf_ob_int i;
    for (i = 0; i < nb; i++) y[i] = fma(alpha, a0[i] * x[0] + a1[i] * x[1], y[i]);
}

/* One column (the SSE2 4x1 kernel): alpha scales x first. */
static void pcbf_ob_n4x1(pcbf_ob_int nb, const double *a0, const double *x, double *y,
                         double alpha) {
    double xa = x[0] * alpha;
    pcbf_ob_int i;
    for (i = 0; i < nb; i++) y[i] = y[i] + a0[i] * xa;
}

/* dgemv_n_4.c: y += alpha A x, A column-major m x n. */
static void pcbf_ob_gemv_n(pcbf_ob_int m, pcbf_ob_int n, double alpha, const double *a,
                           pcbf_ob_int lda, const double *x, pcbf_ob_int incx, double *y,
                           pcbf_ob_int incy) {
    pcbf_ob_int n1 = n >> 2, n2 = n & 3, m3 = m & 3, m1 = m & -4;
    pcbf_ob_int m2 = (m & (PCBF_OB_NBMAX - 1)) - m3, nb = PCBF_OB_NBMAX, i, j;
    double *y_ptr = y, *ybuf;
    if (m < 1 || n < 1) return;
    while (nb == PCBF_OB_NBMAX) {
        const double *a_ptr = a, *x_ptr = x, *ap[4];
        m1 -= nb;
        if (m1 < 0) {
            if (m2 == 0) break;
            nb = m2;
        }
        ap[0] = a_ptr;
        ap[1] = a_ptr + lda;
        ap[2] = ap[1] + lda;
        ap[3] = ap[2] + lda;
        if (incy != 1) {
            for (i = 0; i < nb; i++) pcbf_ob_ybuf[i] = 0.0;
            ybuf = pcbf_ob_ybuf;
        } else {
            ybuf = y_ptr;
        }
        if (incx == 1) {
            for (i = 0; i < n1; i++) {
                pcbf_ob_n4x4(nb, ap, x_ptr, ybuf, alpha);
                for (j = 0; j < 4; j++) ap[j] += 4 * lda;
                a_ptr += 4 * lda;
                x_ptr += 4;
            }
            if (n2 & 2) {
                pcbf_ob_n4x2(nb, ap[0], ap[1], x_ptr, ybuf, alpha);
                a_ptr += 2 * lda;
                x_ptr += 2;
            }
            if (n2 & 1) pcbf_ob_n4x1(nb, a_ptr, x_ptr, ybuf, alpha);
        } else {
            double xb[4];
            for (i = 0; i < n1; i++) {
                for (j = 0; j < 4; j++) {
                    xb[j] = x_ptr[0];
                    x_ptr += incx;
                }
                pcbf_ob_n4x4(nb, ap, xb, ybuf, alpha);
                for (j = 0; j < 4; j++) ap[j] += 4 * lda;
                a_ptr += 4 * lda;
            }
            for (i = 0; i < n2; i++) {
                xb[0] = x_ptr[0];
                x_ptr += incx;
                pcbf_ob_n4x1(nb, a_ptr, xb, ybuf, alpha);
                a_ptr += lda;
            }
        }
        a += nb;
        if (incy != 1) {
            for (i = 0; i < nb; i++) y_ptr[i * incy] += ybuf[i];
            y_ptr += nb * incy;
        } else {
            y_ptr += nb;
        }
    }
    if (m3 == 0) return;
    {
        /* the last m & 3 rows: one running sum per row (pairs of products when lda is 2 or
         * 3 and x is contiguous, as the kernel's special cases) */
        const double *a_ptr = a, *x_ptr = x;
        double t[3] = {0.0, 0.0, 0.0};
        int r;
        if (m3 == 3 && lda == 3 && incx == 1) {
            for (i = 0; i < (n & -4); i += 4) {
                for (r = 0; r < 3; r++) t[r] += a_ptr[r] * x_ptr[0] + a_ptr[3 + r] * x_ptr[1];
                for (r = 0; r < 3; r++) t[r] += a_ptr[6 + r] * x_ptr[2] + a_ptr[9 + r] * x_ptr[3];
                a_ptr += 12;
                x_ptr += 4;
            }
            for (; i < n; i++) {
                for (r = 0; r < 3; r++) t[r] += a_ptr[r] * x_ptr[0];
                a_ptr += 3;
                x_ptr++;
            }
        } else if (m3 == 2 && lda == 2 && incx == 1) {
            for (i = 0; i < (n & -4); i += 4) {
                for (r = 0; r < 2; r++) t[r] += a_ptr[r] * x_ptr[0] + a_ptr[2 + r] * x_ptr[1];
                for (r = 0; r < 2; r++) t[r] += a_ptr[4 + r] * x_ptr[2] + a_ptr[6 + r] * x_ptr[3];
                a_ptr += 8;
                x_ptr += 4;
            }
            for (; i < n; i++) {
                for (r = 0; r < 2; r++) t[r] += a_ptr[r] * x_ptr[0];
                a_ptr += 2;
                x_ptr++;
            }
        } else if (m3 == 1 && lda == 1 && incx == 1) {
            for (i = 0; i < (n & -4); i += 4)
                t[0] += a_ptr[i] * x_ptr[i] + a_ptr[i + 1] * x_ptr[i + 1] +
                        a_ptr[i + 2] * x_ptr[i + 2] + a_ptr[i + 3] * x_ptr[i + 3];
            for (; i < n; i++) t[0] += a_ptr[i] * x_ptr[i];
        } else {
            for (i = 0; i < n; i++) {
                for (r = 0; r < m3; r++) t[r] += a_ptr[r] * x_ptr[0];
                a_ptr += lda;
                x_ptr += incx;
            }
        }
        for (r = 0; r < m3; r++) {
            y_ptr[0] += alpha * t[r];
            y_ptr += incy;
        }
    }
}

/* ------------------------------------------------------------- dgemv (T) */

/* Four dot products over nb (a multiple of 4) rows (the Haswell 4x4 kernel): per column four
 * FMA lanes, element i in lane i % 4, reduced as (l0 + l2) + (l1 + l3). */
static void pcbf_ob_t4x4(pcbf_ob_int nb, const double *const ap[4], const double *x, double *y) {
    int c, l;
    for (c = 0; c < 4; c++) {
        double acc[4] = {0.0, 0.0, 0.0, 0.0};
        pcbf_ob_int i;
        for (i = 0; i < nb; i += 4)
            for (l = 0; l < 4; l++) acc[l] = fma(ap[c][i + l], x[i + l], acc[l]);
        y[c] = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    }
}

/* Two dot products (the SSE2 4x2 kernel): two lanes each, products added (no FMA). */
static void pcbf_ob_t4x2(pcbf_ob_int nb, const double *a0, const double *a1, const double *x,
                         double *y) {
    double s0[2] = {0.0, 0.0}, s1[2] = {0.0, 0.0};
    pcbf_ob_int i = 0;
    int l;
    if (nb & 2) {
        for (l = 0; l < 2; l++) {
            s0[l] += a0[l] * x[l];
            s1[l] += a1[l] * x[l];
        }
        i = 2;
    }
    for (; i < nb; i += 2)
        for (l = 0; l < 2; l++) {
            s0[l] += a0[i + l] * x[i + l];
            s1[l] += a1[i + l] * x[i + l];
        }
    y[0] = s0[0] + s0[1];
    y[1] = s1[0] + s1[1];
}

/* One dot product (the SSE2 4x1 kernel): two two-lane sums, pairs alternating. */
static void pcbf_ob_t4x1(pcbf_ob_int nb, const double *a0, const double *x, double *y) {
    double s10[2] = {0.0, 0.0}, s9[2] = {0.0, 0.0};
    pcbf_ob_int i = 0;
    int l;
    if (nb & 2) {
        for (l = 0; l < 2; l++) s10[l] += a0[l] * x[l];
        i = 2;
    }
    for (; i < nb; i += 4)
        for (l = 0; l < 2; l++) {
            s10[l] += a0[i + l] * x[i + l];
            s9[l] += a0[i + 2 + l] * x[i + 2 + l];
        }
    y[0] = (s10[0] + s9[0]) + (s10[1] + s9[1]);
}

/* y += da * src (add_y). */
static void pcbf_ob_add_y(pcbf_ob_int n, double da, const double *src, double *dest,
                          pcbf_ob_int incy) {
    pcbf_ob_int i;
    for (i = 0; i < n; i++) dest[i * incy] = dest[i * incy] + src[i] * da;
}

/* dgemv_t_4.c: y += alpha A^T x, A column-major m x n (y has n entries). */
static void pcbf_ob_gemv_t(pcbf_ob_int m, pcbf_ob_int n, double alpha, const double *a,
                           pcbf_ob_int lda, const double *x, pcbf_ob_int incx, double *y,
                           pcbf_ob_int incy) {
    pcbf_ob_int n0 = n / PCBF_OB_NBMAX, n1 = (n % PCBF_OB_NBMAX) >> 2, n2 = n & 3;
    pcbf_ob_int m3 = m & 3, m1 = m & -4, m2 = (m & (PCBF_OB_NBMAX - 1)) - m3;
    pcbf_ob_int nb = PCBF_OB_NBMAX, i, j;
    double *ytemp = pcbf_ob_ybuf, ybuffer[4];
    if (m < 1 || n < 1) return;
    while (nb == PCBF_OB_NBMAX) {
        double *y_ptr = y;
        const double *a_ptr = a, *xb, *ap[4];
        double *yp;
        m1 -= nb;
        if (m1 < 0) {
            if (m2 == 0) break;
            nb = m2;
        }
        if (incx == 1) {
            xb = x;
        } else {
            for (i = 0; i < nb; i++) pcbf_ob_xbuf[i] = x[i * incx];
            xb = pcbf_ob_xbuf;
        }
        ap[0] = a_ptr;
        ap[1] = a_ptr + lda;
        ap[2] = ap[1] + lda;
        ap[3] = ap[2] + lda;
        for (j = 0; j < n0; j++) {
            yp = ytemp;
            for (i = 0; i < PCBF_OB_NBMAX / 4; i++) {
                pcbf_ob_t4x4(nb, ap, xb, yp);
                for (int c = 0; c < 4; c++) ap[c] += 4 * lda;
                yp += 4;
            }
            pcbf_ob_add_y(PCBF_OB_NBMAX, alpha, ytemp, y_ptr, incy);
            y_ptr += PCBF_OB_NBMAX * incy;
            a_ptr += (PCBF_OB_NBMAX / 4) * 4 * lda;
        }
        yp = ytemp;
        for (i = 0; i < n1; i++) {
            pcbf_ob_t4x4(nb, ap, xb, yp);
            for (int c = 0; c < 4; c++) ap[c] += 4 * lda;
            yp += 4;
        }
        if (n1 > 0) {
            pcbf_ob_add_y(n1 * 4, alpha, ytemp, y_ptr, incy);
            y_ptr += n1 * incy * 4;
            a_ptr += n1 * 4 * lda;
        }
        if (n2 & 2) {
            pcbf_ob_t4x2(nb, ap[0], ap[1], xb, ybuffer);
            a_ptr += lda * 2;
            *y_ptr = fma(ybuffer[0], alpha, *y_ptr);
            y_ptr += incy;
            *y_ptr = fma(ybuffer[1], alpha, *y_ptr);
            y_ptr += incy;
        }
        if (n2 & 1) {
            pcbf_ob_t4x1(nb, a_ptr, xb, ybuffer);
            *y_ptr = fma(ybuffer[0], alpha, *y_ptr);
        }
        a += nb;
        x += nb * incx;
    }
    if (m3 == 0) return;
    {
        /* the last m & 3 rows of every column; that part of the kernel is C compiled with FMA
         * contraction, which fuses the first product of each sum (and the single product of
         * m & 3 == 1 into y itself) */
        double xt[3];
        int r;
        for (r = 0; r < m3; r++) xt[r] = x[r * incx] * alpha;
        for (j = 0; j < n; j++) {
            const double *aj = a + j * lda;
            double *yj = y + j * incy;
            if (m3 == 1) {
                *yj = fma(aj[0], xt[0], *yj);
            } else {
                double s = fma(aj[0], xt[0], aj[1] * xt[1]);
                if (m3 == 3) s = fma(aj[2], xt[2], s);
                *yj = *yj + s;
            }
        }
    }
}
