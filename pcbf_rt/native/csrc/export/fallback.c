/* The slack policy in C (exported filters; in Python pcbf_rt/fallback.py runs it with
 * pcbf_rt/relax.py).
 *
 * When the PCBF-QP of a step cannot be solved, the exact-penalty l1 relaxation is solved:
 * one slack s_i >= 0 per soft row (lo_i <= a_i z + s_i), cost 1/2 z'Pz + q'z + w sum s_i +
 * 1/2 eps |s|^2 with w = 1e5 (100 w on the parameter constraints' rows) and eps = 1 (the
 * matrices come from relax.SlackQP, written into the filter's data by the export). It is
 * solved cold on its own DAQP workspace, set up at init (workspace.c keeps it allocated), with
 * the fallback's budgets; its answer's z replaces the main QP's, and the step reports status
 * "relaxed" with the total slack.
 */

typedef struct {
    pcbf_daqp B;       /* the relaxation's DAQP (csrc/solve.c), cold on every solve */
    int nz, nrows, ns; /* the main QP's variables and rows; slacks */
    double *H, *f, *A, *lo, *hi, *z, *lam;
    int *sense0;
    const double *main_q, *main_A, *main_lo, *main_hi; /* the main QP */
} pcbf_fb;

/* Bind the relaxation to its buffers (initial values already in them) and set DAQP up. */
static int pcbf_fb_open(pcbf_fb *F, int iter_limit, double primal_tol, double verify_tol) {
    pcbf_daqp *B = &F->B;
    memset(B, 0, sizeof(*B));
    pcbf_ws_api(&B->api);
    B->nz = F->nz + F->ns;
    B->nrows = F->nrows + F->ns;
    B->sense0 = F->sense0;
    B->lam = F->lam;
    B->H = F->H;
    B->f = F->f;
    B->A = F->A;
    B->hi = F->hi;
    B->lo = F->lo;
    B->z = F->z;
    B->iter_limit = iter_limit;
    B->primal_tol = primal_tol;
    B->time_limit = 0.0; /* the last line of defence runs without a time budget */
    B->verify_tol = verify_tol;
    return daqp_open(B);
}

/* SlackQP.sync: the main QP's current q, rows and bounds into the relaxation. */
static void pcbf_fb_sync(pcbf_fb *F) {
    int i, c, nzx = F->nz + F->ns;
    for (c = 0; c < F->nz; c++) F->f[c] = F->main_q[c];
    for (i = 0; i < F->nrows; i++) {
        for (c = 0; c < F->nz; c++) F->A[i * nzx + c] = F->main_A[i * F->nz + c];
        F->lo[i] = F->main_lo[i];
        F->hi[i] = F->main_hi[i];
    }
}

/* Solve the relaxation cold; on success its z into z_main, the total slack and its DAQP
 * iterations out, 0 returned; -1 if it failed too. */
static int pcbf_fb_solve(pcbf_fb *F, double *z_main, double *slack, int *iterations) {
    int c, status;
    double total = 0.0;
    pcbf_fb_sync(F);
    F->B.stale = 1; /* cold: relaxed steps are rare, and warm DAQP was seen wrong on it */
    status = daqp_run(&F->B, 1);
    *iterations = F->B.iterations;
    if (status != QP_SOLVED) return -1;
    for (c = 0; c < F->nz; c++) z_main[c] = F->z[c];
    for (c = 0; c < F->ns; c++) total += fmax(F->z[F->nz + c], 0.0);
    *slack = total;
    return 0;
}

static void pcbf_fb_close(pcbf_fb *F) {
    daqp_close(&F->B);
    pcbf_ws_release((uintptr_t)&F->B.work);
    free(F->H);
    free(F->sense0);
}
