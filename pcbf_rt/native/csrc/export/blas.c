/* The three BLAS functions of the step (dgemm, dgemv, ddot), rounding as NumPy's OpenBLAS.
 *
 * Linked into Python the step calls NumPy's own BLAS (csrc/linalg.c), so that it rounds as the
 * Python engine; an exported filter has no NumPy, and plain loops round differently: the LMI
 * block's closed loop amplifies a last-bit difference to O(1) within a few hundred steps
 * (measured on the lmi_two_tone scenario). These functions compute each product with the
 * operations, in the order, of OpenBLAS's Haswell kernels (the ones NumPy's wheel runs on
 * AVX2 machines: kernel/x86_64/dgemv_n_4.c, dgemv_t_4.c, ddot.c with their Haswell
 * micro-kernels, dgemm_kernel_4x8_haswell.S): a vfmadd instruction is fma() here, a vaddpd
 * lane an addition, and every sum is grouped as the kernel's registers group it. They are
 * portable C (fma() is correctly rounded wherever C99 is), compiled with -ffp-contract=off so
 * that the compiler fuses nothing else. The runtime receives them as its BLAS pointers.
 *
 * Not reentrant: the strided paths use file-scope scratch (a filter steps on one thread).
 */

typedef long long pcbf_ob_int;

#define PCBF_OB_NBMAX 2048     /* rows per block of the gemv kernels (NBMAX) */
#define PCBF_OB_GEMM_Q 256     /* k-block of dgemm (DGEMM_DEFAULT_Q, Haswell) */
#define PCBF_OB_GEMM_UNROLL_M 4

static double pcbf_ob_xbuf[PCBF_OB_NBMAX], pcbf_ob_ybuf[PCBF_OB_NBMAX];

/* ------------------------------------------------------------------ ddot */

/* ddot_k: 16 FMA partial sums (4 registers x 4 lanes) over the first n & -16 elements, reduced
 * lane pairs first, then the tail added in order; strided: two interleaved sums. */
static double pcbf_ob_ddot(pcbf_ob_int n, const double *x, pcbf_ob_int incx, const double *y,
                           pcbf_ob_int incy) {
    double dot = 0.0;
    pcbf_ob_int i = 0;
    if (n <= 0) return 0.0;
    if (incx < 0) x -= (n - 1) * incx;
    if (incy < 0) y -= (n - 1) * incy;
    if (incx == 1 && incy == 1) {
        pcbf_ob_int n1 = n & -16;
        if (n1) {
            double acc[4][4] = {{0.0}}, s[4][2], u0, u1, v0, v1;
            int a, l;
            for (i = 0; i < n1; i += 16)
                for (a = 0; a < 4; a++)
                    for (l = 0; l < 4; l++)
                        acc[a][l] = fma(x[i + 4 * a + l], y[i + 4 * a + l], acc[a][l]);
            for (a = 0; a < 4; a++) {
                s[a][0] = acc[a][0] + acc[a][2];
                s[a][1] = acc[a][1] + acc[a][3];
            }
            u0 = s[0][0] + s[1][0];
            u1 = s[0][1] + s[1][1];
            v0 = s[2][0] + s[3][0];
            v1 = s[2][1] + s[3][1];
            dot = (u0 + v0) + (u1 + v1);
        }
        for (i = n1; i < n; i++) dot += y[i] * x[i];
        return dot;
    }
    {
        double t1 = 0.0, t2 = 0.0;
        pcbf_ob_int n1 = n & -4, ix = 0, iy = 0;
        for (; i < n1; i += 4) {
            double m1 = y[iy] * x[ix], m2 = y[iy + incy] * x[ix + incx];
            double m3 = y[iy + 2 * incy] * x[ix + 2 * incx];
            double m4 = y[iy + 3 * incy] * x[ix + 3 * incx];
            ix += 4 * incx;
            iy += 4 * incy;
            t1 += m1 + m3;
            t2 += m2 + m4;
        }
        for (; i < n; i++) {
            t1 += y[iy] * x[ix];
            ix += incx;
            iy += incy;
        }
        return t1 + t2;
    }
}

#include "blas_gemv.c"

/* cblas_dgemv (order 101 row-major / 102 column-major, trans 111 no / 112 yes). */
static void pcbf_ob_dgemv(int order, int trans, pcbf_ob_int m, pcbf_ob_int n, double alpha,
                          const double *a, pcbf_ob_int lda, const double *x, pcbf_ob_int incx,
                          double beta, double *y, pcbf_ob_int incy) {
    int t = trans == 112;
    pcbf_ob_int lenx, leny, i;
    if (order == 101) { /* row-major: the transpose, column-major */
        pcbf_ob_int tmp = m;
        m = n;
        n = tmp;
        t = !t;
    }
    lenx = t ? m : n;
    leny = t ? n : m;
    if (m == 0 || n == 0) return;
    for (i = 0; i < leny; i++) { /* y = beta y (beta 0: zeros, whatever y held) */
        double *yi = y + (incy < 0 ? (leny - 1 - i) * -incy : i * incy);
        *yi = beta == 0.0 ? 0.0 : beta * *yi;
    }
    if (alpha == 0.0) return;
    if (incx < 0) x -= (lenx - 1) * incx;
    if (incy < 0) y -= (leny - 1) * incy;
    if (t)
        pcbf_ob_gemv_t(m, n, alpha, a, lda, x, incx, y, incy);
    else
        pcbf_ob_gemv_n(m, n, alpha, a, lda, x, incx, y, incy);
}

/* ------------------------------------------------------------------ dgemm */

/* One element's sum over k in [ls, ls + kb): one FMA chain, or, for the last column of an odd
 * number of columns in a block of four rows (the kernel's 4x1 case), four chains taking k in
 * turn over the first kb & -8 terms, the rest into the first, summed (c0 + c1) + (c2 + c3). */
static double pcbf_ob_gemm_sum(const double *a, pcbf_ob_int lda, int ta, const double *b,
                               pcbf_ob_int ldb, int tb, pcbf_ob_int i, pcbf_ob_int j,
                               pcbf_ob_int ls, pcbf_ob_int kb, int split) {
    double acc[4] = {0.0, 0.0, 0.0, 0.0};
    pcbf_ob_int l, k8 = split ? kb & -8 : 0;
    for (l = 0; l < kb; l++) {
        double av = ta ? a[(ls + l) + i * lda] : a[i + (ls + l) * lda];
        double bv = tb ? b[j + (ls + l) * ldb] : b[(ls + l) + j * ldb];
        int slot = l < k8 ? (int)(l & 3) : 0;
        acc[slot] = fma(av, bv, acc[slot]);
    }
    return split ? (acc[0] + acc[1]) + (acc[2] + acc[3]) : acc[0];
}

/* cblas_dgemm: C = alpha op(A) op(B) + beta C, every element's sum as the Haswell kernel forms
 * it (pcbf_ob_gemm_sum), k split into the driver's blocks, each block's sum times alpha added
 * to C. Exact for the single-threaded sizes (M N K below OpenBLAS's threading threshold). */
static void pcbf_ob_dgemm(int order, int transa, int transb, pcbf_ob_int m, pcbf_ob_int n,
                          pcbf_ob_int k, double alpha, const double *a, pcbf_ob_int lda,
                          const double *b, pcbf_ob_int ldb, double beta, double *c,
                          pcbf_ob_int ldc) {
    pcbf_ob_int i, j, ls, min_l;
    int ta = transa == 112, tb = transb == 112;
    if (order == 101) { /* row-major: C^T = op(B)^T op(A)^T, column-major */
        const double *tp = a;
        pcbf_ob_int tn = m, tl = lda;
        int tt = ta;
        a = b;
        b = tp;
        lda = ldb;
        ldb = tl;
        m = n;
        n = tn;
        ta = tb;
        tb = tt;
    }
    if (m == 0 || n == 0) return;
    for (j = 0; j < n; j++)
        for (i = 0; i < m; i++) c[i + j * ldc] = beta == 0.0 ? 0.0 : beta * c[i + j * ldc];
    if (alpha == 0.0 || k == 0) return;
    for (ls = 0; ls < k; ls += min_l) {
        min_l = k - ls;
        if (min_l >= 2 * PCBF_OB_GEMM_Q)
            min_l = PCBF_OB_GEMM_Q;
        else if (min_l > PCBF_OB_GEMM_Q)
            min_l = ((min_l / 2 + PCBF_OB_GEMM_UNROLL_M - 1) / PCBF_OB_GEMM_UNROLL_M) *
                    PCBF_OB_GEMM_UNROLL_M;
        for (j = 0; j < n; j++)
            for (i = 0; i < m; i++) {
                int split = (n & 1) && j == n - 1 && i < (m & -4);
                double s = pcbf_ob_gemm_sum(a, lda, ta, b, ldb, tb, i, j, ls, min_l, split);
                c[i + j * ldc] = c[i + j * ldc] + alpha * s;
            }
    }
}
