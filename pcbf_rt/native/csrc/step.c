/* One filter call in C: the evaluation, the LMI block, the warm solve with its refinement and
 * cut rounds, verification, the guard and the margin carry (pcbf_rt/filter.py's __call__,
 * pcbf_rt/stepsolve.py). Argument checks, the record and the rare paths (naming a bad number,
 * raising, the fallback solve) stay in Python: the step returns STEP_BAD_NUMBERS,
 * STEP_UNSAFE_RAISE or STEP_FALLBACK for them and Python calls pcbf_cont / pcbf_finish.
 */
#include <time.h>

/* Where the Python side's buffers go (pcbf_rt/native/engine.py builds this array). */
enum {
    P_INP = 0, P_A, P_LO, P_HI, P_Q, P_H, P_REC, P_LMI, P_STATS, P_D, P_E, P_G, P_KNEXT,
    P_RNEXT, P_XNEXT, P_J, P_REPORTS, P_OUT, P_POOL_OWNER, P_CLOCK, P_DAQP_UPDATE,
    P_DAQP_SOLVE, P_DAQP_FIRST_VIOLATING, P_DAQP_SETUP, P_DAQP_ALLOC_SETTINGS,
    P_DAQP_DEFAULT_SETTINGS, P_DAQP_FREE_WORKSPACE, P_DAQP_FREE_LDP, P_BLAS_DGEMM,
    P_BLAS_DGEMV, P_BLAS_DDOT, P_FN_ROWS, P_FN_ROWS_WORK, P_FN_NEXT, P_FN_NEXT_WORK,
    P_FN_CUT, P_FN_CUT_WORK, P_W_BOUNDS, P_COUNT
};
enum {
    PR_SAFE_TOL = 0, PR_SE_TOL, PR_GUARD_TAU, PR_GUARD_SAFE_TOL, PR_LMI_TOL, PR_VERIFY_TOL,
    PR_PRIMAL_TOL, PR_TIME_LIMIT, PR_ITER_LIMIT, PR_MAX_ROUNDS, PR_POLICY_RAISE,
    PR_GUARD_ENABLED, PR_COUNT
};

#ifndef PCBF_PREFIX
#define PCBF_PREFIX pcbf_rt_
#endif
#define PCBF_CAT2(a, b) a##b
#define PCBF_CAT(a, b) PCBF_CAT2(a, b)
#define PCBF_API(name) PCBF_CAT(PCBF_PREFIX, name)

typedef struct {
    pcbf_cfg c;
    int *cfg_mem;
    pcbf_casadi_fn fn_rows, fn_next, fn_cut;
    double *inp, *out, *stats, *reports, *rec;
    const double **arg;
    double **res_rows, **res_next, **res_cut;
    pcbf_casadi_int *iw;
    double *w;
    double (*clock)(void);
    pcbf_daqp B;
    pcbf_guard G;
    pcbf_lmi L;
    pcbf_se S;
    double safe_tol;
    const double *w_lo, *w_hi; /* the measured inputs' declared bounds */
    int policy_raise, max_rounds;
    /* the step in progress */
    double t0;
    int fresh, solves, iterations, qp_status;
    struct timespec c0;
} pcbf_state;

static double pcbf_now(pcbf_state *st) {
    struct timespec ts;
    if (st->clock) return st->clock();
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void eval_rows(pcbf_state *st) { st->fn_rows(st->arg, st->res_rows, st->iw, st->w, 0); }
static void eval_next(void *ctx) {
    pcbf_state *st = (pcbf_state *)ctx;
    st->fn_next(st->arg, st->res_next, st->iw, st->w, 0);
}
static void eval_cut(void *ctx) {
    pcbf_state *st = (pcbf_state *)ctx;
    st->fn_cut(st->arg, st->res_cut, st->iw, st->w, 0);
}

static int pcbf_refining(const pcbf_state *st) { return st->c.nlmi > 0 || st->c.nchecked > 0; }

/* Backend.solve, and once more without carried margins if it failed under them. */
static int solve_once(pcbf_state *st, int verify) {
    int status = daqp_run(&st->B, verify);
    st->iterations += st->B.iterations;
    if (status != QP_SOLVED && st->c.nchecked > 0 && se_drop(&st->S)) {
        status = daqp_run(&st->B, verify);
        st->iterations += st->B.iterations;
        st->solves++;
    }
    return status;
}

/* StepSolver.solve up to the fallback: the status of the main QP. */
static int solve_loop(pcbf_state *st) {
    int status, round, changed;
    double *kdot = st->inp + st->c.off_z + st->c.nu;
    st->t0 = pcbf_now(st);
    st->fresh = 0;
    st->solves = 1;
    st->iterations = 0;
    if (st->c.nchecked > 0) se_begin(&st->S, eval_next, eval_cut, st);
    status = solve_once(st, !pcbf_refining(st));
    if (status == QP_SOLVED && pcbf_refining(st)) {
        for (round = 0; round < st->max_rounds; round++) {
            changed = st->c.nlmi > 0 ? lmi_refine(&st->L, kdot) : 0;
            if (!changed && st->c.nchecked > 0) {
                eval_next(st);
                st->fresh = 1;
                changed = se_tighten(&st->S, eval_cut, st);
            }
            if (!changed) break;
            st->fresh = 0;
            st->solves++;
            status = solve_once(st, 0);
            if (status != QP_SOLVED) break;
        }
        if (status == QP_SOLVED) status = daqp_verify(&st->B);
    }
    return status;
}

/* After the solve: the one-step outputs at the kept answer, the guard, reports, the carry. */
static void post_solve(pcbf_state *st, int kept) {
    double *o = st->out, scale = 1.0;
    int k_ok;
    o[OUT_SOLVE_TIME] = pcbf_now(st) - st->t0;
    if (!st->fresh) eval_next(st);
    k_ok = guard_step(&st->G, eval_next, st, &scale);
    if (st->c.nlmi > 0) lmi_report(&st->L, st->reports, st->inp + st->c.off_z + st->c.nu);
    o[OUT_GUARD_SCALE] = scale;
    o[OUT_K_OK] = k_ok;
    o[OUT_SOLVES] = st->solves;
    o[OUT_ITERATIONS] = st->iterations;
    o[OUT_QP_STATUS] = st->qp_status;
    o[OUT_MISSED] = st->qp_status == QP_MAX_ITER || st->qp_status == QP_TIME_LIMIT;
    o[OUT_COLD_RETRIES] = st->B.cold_retries;
    o[OUT_SHORT_ROW] = -1;
    o[OUT_ROUNDS] = 0;
    if (st->c.nchecked > 0) {
        o[OUT_ROUNDS] = st->S.rounds;
        if (kept && st->S.rounds) {
            double v;
            o[OUT_SHORT_ROW] = se_shortfall(&st->S, &v);
            o[OUT_SHORT_VALUE] = v;
        }
        se_carry(&st->S, kept);
    }
    o[OUT_FLAG] = !(o[OUT_SAFE] > 0.0 && k_ok) || o[OUT_SHORT_ROW] >= 0.0;
}

/* From the margin test on (after the rows; after naming a bad number). */
static int step_solve(pcbf_state *st) {
    double margin = st->stats[0], *o = st->out, h = PCBF_INF;
    int b, j;
    for (b = 0; b < st->c.nbig; b++) {
        double lam = pcbf_lam_min(st->c.big_r[b], st->L.Rv + st->c.big_off[b], st->G.w,
                                  st->G.V, st->G.work);
        if (lam < margin) margin = lam;
    }
    for (j = 0; j < st->c.np; j++)
        if (st->rec[j] < h || j == 0) h = st->rec[j];
    o[OUT_H] = h;
    o[OUT_MARGIN] = margin;
    o[OUT_SAFE] = margin >= -st->safe_tol;
    if (!(margin >= -st->safe_tol) && st->policy_raise) return STEP_UNSAFE_RAISE;
    if (st->c.nlmi > 0) lmi_fill(&st->L);
    st->qp_status = solve_loop(st);
    o[OUT_ERR_KIND] = st->B.err_kind;
    o[OUT_ERR_FLAG] = st->B.err_flag;
    o[OUT_ERR_ROW] = st->B.err_row;
    o[OUT_ERR_VALUE] = st->B.err_value;
    if (st->qp_status != QP_SOLVED) return STEP_FALLBACK;
    o[OUT_ERR_KIND] = ERR_NONE;
    post_solve(st, 1);
    return STEP_DONE;
}

static void pcbf_step_ns(pcbf_state *st) {
    struct timespec c1;
    clock_gettime(CLOCK_MONOTONIC, &c1);
    st->out[OUT_STEP_NS] = (double)(c1.tv_sec - st->c0.tv_sec) * 1e9 +
                           (double)(c1.tv_nsec - st->c0.tv_nsec);
}

/* ------------------------------------------------------------------------ entry points */

/* One call: the rows, then the rest unless a number is not finite (STEP_BAD_NUMBERS). */
PCBF_EXPORT int PCBF_API(step)(void *handle) {
    pcbf_state *st = (pcbf_state *)handle;
    const double *v;
    double sum = 0.0;
    int code, i;
    clock_gettime(CLOCK_MONOTONIC, &st->c0);
    for (i = 0, v = st->inp + st->c.off_x; i < st->c.nx; i++) sum += v[i] - v[i];
    for (i = 0, v = st->inp + st->c.off_uref; i < st->c.nu; i++) sum += v[i] - v[i];
    for (i = 0, v = st->inp + st->c.off_w; i < st->c.nw; i++) {
        sum += v[i] - v[i];
        if (!(st->w_lo[i] <= v[i] && v[i] <= st->w_hi[i])) return STEP_BAD_INPUT;
    }
    if (sum != 0.0) return STEP_BAD_INPUT; /* NaN or inf somewhere (v - v is NaN) */
    if (st->c.nchecked > 0) memcpy(st->S.s, st->S.s_next, (size_t)st->c.ns * sizeof(double));
    eval_rows(st);
    if (st->stats[1] - st->stats[1] != 0.0) return STEP_BAD_NUMBERS;
    code = step_solve(st);
    pcbf_step_ns(st);
    return code;
}

/* Continue a step after STEP_BAD_NUMBERS found nothing to name. */
PCBF_EXPORT int PCBF_API(cont)(void *handle) {
    pcbf_state *st = (pcbf_state *)handle;
    int code = step_solve(st);
    pcbf_step_ns(st);
    return code;
}

/* Finish a step whose answer the Python fallback wrote into z (STEP_FALLBACK). */
PCBF_EXPORT void PCBF_API(finish)(void *handle, int extra_iterations) {
    pcbf_state *st = (pcbf_state *)handle;
    st->iterations += extra_iterations;
    st->solves++;
    st->fresh = 0;
    post_solve(st, 0);
    pcbf_step_ns(st);
}

/* Python's entry: step, with STEP_DONE split by OUT_FLAG, so that the common case's answer
 * is the return code alone (no read of the results from Python). */
PCBF_EXPORT int PCBF_API(step_py)(void *handle) {
    pcbf_state *st = (pcbf_state *)handle;
    int code = PCBF_API(step)(handle);
    return code == STEP_DONE && st->out[OUT_FLAG] > 0.0 ? STEP_FLAGGED : code;
}

/* Zero-argument entry points, one per slot: a ctypes call without arguments costs less than
 * half of one with a pointer argument, measured, so each filter claims a slot at init and
 * Python calls its slot's step (with the pointer argument when all slots are taken). */
#define PCBF_SLOTS 64
static pcbf_state *pcbf_slot[PCBF_SLOTS];
#define PCBF_SLOT(i) \
    PCBF_EXPORT int PCBF_API(step_##i)(void) { return PCBF_API(step_py)(pcbf_slot[i]); }
PCBF_SLOT(0)
PCBF_SLOT(1)
PCBF_SLOT(2)
PCBF_SLOT(3)
PCBF_SLOT(4)
PCBF_SLOT(5)
PCBF_SLOT(6)
PCBF_SLOT(7)
PCBF_SLOT(8)
PCBF_SLOT(9)
PCBF_SLOT(10)
PCBF_SLOT(11)
PCBF_SLOT(12)
PCBF_SLOT(13)
PCBF_SLOT(14)
PCBF_SLOT(15)
PCBF_SLOT(16)
PCBF_SLOT(17)
PCBF_SLOT(18)
PCBF_SLOT(19)
PCBF_SLOT(20)
PCBF_SLOT(21)
PCBF_SLOT(22)
PCBF_SLOT(23)
PCBF_SLOT(24)
PCBF_SLOT(25)
PCBF_SLOT(26)
PCBF_SLOT(27)
PCBF_SLOT(28)
PCBF_SLOT(29)
PCBF_SLOT(30)
PCBF_SLOT(31)
PCBF_SLOT(32)
PCBF_SLOT(33)
PCBF_SLOT(34)
PCBF_SLOT(35)
PCBF_SLOT(36)
PCBF_SLOT(37)
PCBF_SLOT(38)
PCBF_SLOT(39)
PCBF_SLOT(40)
PCBF_SLOT(41)
PCBF_SLOT(42)
PCBF_SLOT(43)
PCBF_SLOT(44)
PCBF_SLOT(45)
PCBF_SLOT(46)
PCBF_SLOT(47)
PCBF_SLOT(48)
PCBF_SLOT(49)
PCBF_SLOT(50)
PCBF_SLOT(51)
PCBF_SLOT(52)
PCBF_SLOT(53)
PCBF_SLOT(54)
PCBF_SLOT(55)
PCBF_SLOT(56)
PCBF_SLOT(57)
PCBF_SLOT(58)
PCBF_SLOT(59)
PCBF_SLOT(60)
PCBF_SLOT(61)
PCBF_SLOT(62)
PCBF_SLOT(63)

/* Claim a slot for a filter: its index, or -1 when all are taken. */
PCBF_EXPORT int PCBF_API(claim_slot)(void *handle) {
    int i;
    for (i = 0; i < PCBF_SLOTS; i++)
        if (!pcbf_slot[i]) {
            pcbf_slot[i] = (pcbf_state *)handle;
            return i;
        }
    return -1;
}

/* SafetyFilter.reset: no kept cuts, no margins, a new DAQP workspace. */
PCBF_EXPORT int PCBF_API(reset)(void *handle) {
    pcbf_state *st = (pcbf_state *)handle;
    if (st->c.nlmi > 0) lmi_reset(&st->L);
    if (st->c.nchecked > 0) se_reset(&st->S);
    st->B.cold_retries = 0;
    return daqp_open(&st->B);
}

PCBF_EXPORT void PCBF_API(set_guard)(void *handle, int on) {
    ((pcbf_state *)handle)->G.enabled = on;
}
