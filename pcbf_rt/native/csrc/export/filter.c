/* The exported filter's API (pcbf_filter.h), the same for every filter.
 *
 * pcbf_filter.c, generated per filter, defines the filter's data (the PCBF_X_* macros and
 * pcbf_x_* arrays: its layout, parameters, initial buffers and where each of the runtime's
 * pointers points) and then includes the runtime, the products, the DAQP workspaces, the
 * fallback and this file. A call mirrors pcbf_rt/filter_native.py: check the arguments, write
 * them into the input vector, one runtime step, the rare paths in C (a non-finite model number
 * named, the fallback solved, a raise as an error status), then the record's numbers.
 *
 * Memory: init allocates everything (the filter's buffers, the runtime's state, both DAQP
 * workspaces); step, values and the accessors allocate nothing.
 */

struct pcbf_filter {
    void *rt;              /* the runtime's state (step.c) */
    double *mem;           /* the filter's buffers (pcbf_x_mem0 at init) */
    int32_t *imem;         /* its int buffers (pcbf_x_imem0 at init) */
    void *ptrs[PCBF_X_NSLOTS];
    double t_last;         /* time of the last step [s] (-inf before the first) */
    pcbf_fb fb;            /* the slack relaxation */
    /* the values() evaluation: its own input vector and outputs */
    double *v_inp, *v_rec, *v_lmi, *v_stats;
    const double **v_arg;
    double **v_res;
    pcbf_casadi_int *v_iw;
    double *v_w;
    double lam_w[PCBF_X_BIG_RMAX], lam_v[PCBF_X_BIG_RMAX * PCBF_X_BIG_RMAX],
        lam_work[PCBF_X_BIG_RMAX * PCBF_X_BIG_RMAX];
};

/* The runtime's state (for its results array). */
static const double *pcbf_x_results(const pcbf_filter *f) {
    return ((const pcbf_state *)f->rt)->out;
}

/* Whether n numbers are all finite (a sum of finite numbers may overflow: then look closer). */
static int pcbf_x_finite(const double *v, int n) {
    double sum = 0.0;
    int i;
    for (i = 0; i < n; i++) sum += v[i];
    if (sum - sum == 0.0) return 1;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* FilterParts._name_bad without the name: whether a row, value, LMI datum or q of the
 * evaluation is not finite (a bound may be infinite on its own side). */
static int pcbf_x_model_not_finite(const pcbf_filter *f) {
    const double *A = f->mem + PCBF_X_OFF_A, *lo = f->mem + PCBF_X_OFF_LO,
                 *hi = f->mem + PCBF_X_OFF_HI;
    static const int spans[2][2] = {{PCBF_X_ROW_MODEL, PCBF_X_ROW_MODEL_END},
                                    {PCBF_X_ROW_EXTRA, PCBF_X_ROW_EXTRA_END}};
    int s, i;
    for (s = 0; s < 2; s++)
        for (i = spans[s][0]; i < spans[s][1]; i++) {
            if (!pcbf_x_finite(A + i * PCBF_X_NZ, PCBF_X_NZ)) return 1;
            if (lo[i] != lo[i] || lo[i] == PCBF_INF || hi[i] != hi[i] || hi[i] == -PCBF_INF)
                return 1;
        }
    return !pcbf_x_finite(f->mem + PCBF_X_OFF_REC, PCBF_X_NREC) ||
           !pcbf_x_finite(f->mem + PCBF_X_OFF_LMI, PCBF_X_NLMI_DATA) ||
           !pcbf_x_finite(f->mem + PCBF_X_OFF_Q, PCBF_X_NZ);
}

/* check_vector / check_measured: a given vector of the right length, finite, w within its
 * declared bounds. */
static int pcbf_x_arguments_ok(const pcbf_filter *f, const double *x, int n_x,
                               const double *u_ref, int n_u, double t, const double *w,
                               int n_w) {
    int i;
    if (!x || n_x != PCBF_FILTER_NX || !u_ref || n_u != PCBF_FILTER_NU) return 0;
    if (!(t - t == 0.0) || t < f->t_last) return 0;
    if (!pcbf_x_finite(x, n_x) || !pcbf_x_finite(u_ref, n_u)) return 0;
    if (n_w != PCBF_FILTER_NW || (PCBF_FILTER_NW > 0 && !w)) return 0;
    for (i = 0; i < PCBF_FILTER_NW; i++)
        if (!(pcbf_x_w_lo[i] <= w[i] && w[i] <= pcbf_x_w_hi[i])) return 0;
    return 1;
}

PCBF_FILTER_API void pcbf_filter_free(pcbf_filter *f) {
    if (!f) return;
    if (f->rt) {
        uintptr_t work = (uintptr_t)&((pcbf_state *)f->rt)->B.work;
        PCBF_API(free)(f->rt); /* closes its DAQP workspace (workspace.c keeps the memory) */
        pcbf_ws_release(work);
    }
    pcbf_fb_close(&f->fb);
    free(f->mem);
    free(f->imem);
    free((void *)f->v_arg);
    free(f->v_res);
    free(f->v_iw);
    free(f->v_w);
    free(f->v_inp);
    free(f);
}

/* The relaxation's buffers, with relax.SlackQP's initial values. */
static int pcbf_x_fallback_open(pcbf_filter *f) {
    pcbf_fb *F = &f->fb;
    const int n = PCBF_X_NZ + PCBF_X_NS, m = PCBF_X_NROWS + PCBF_X_NS;
    double *p;
    int i;
    F->nz = PCBF_X_NZ;
    F->nrows = PCBF_X_NROWS;
    F->ns = PCBF_X_NS;
    p = F->H = (double *)calloc((size_t)(n * n + n + m * n + 2 * m + n + m) + (size_t)m, sizeof(double));
    F->sense0 = (int *)calloc((size_t)m, sizeof(int));
    if (!p || !F->sense0) return -1;
    F->f = F->H + n * n;
    F->A = F->f + n;
    F->lo = F->A + m * n;
    F->hi = F->lo + m;
    F->z = F->hi + m;
    F->lam = F->z + n;
    for (i = 0; i < n * n; i++) F->H[i] = pcbf_x_fb_H[i];
    for (i = 0; i < n; i++) F->f[i] = pcbf_x_fb_f[i];
    for (i = 0; i < m * n; i++) F->A[i] = 0.0;
    for (i = 0; i < PCBF_X_NS; i++) {
        F->A[pcbf_x_fb_soft[i] * n + PCBF_X_NZ + i] = 1.0;       /* lo_i <= a_i z + s_i */
        F->A[(PCBF_X_NROWS + i) * n + PCBF_X_NZ + i] = 1.0;      /* s_i >= 0 */
    }
    for (i = 0; i < m; i++) {
        F->lo[i] = i < PCBF_X_NROWS ? -PCBF_INF : 0.0;
        F->hi[i] = PCBF_INF;
    }
    F->main_q = f->mem + PCBF_X_OFF_Q;
    F->main_A = f->mem + PCBF_X_OFF_A;
    F->main_lo = f->mem + PCBF_X_OFF_LO;
    F->main_hi = f->mem + PCBF_X_OFF_HI;
    pcbf_fb_sync(F); /* a first setup on the compiled QP's data */
    return pcbf_fb_open(F, PCBF_X_FB_ITER_LIMIT, PCBF_X_FB_PRIMAL_TOL, PCBF_X_FB_VERIFY_TOL);
}

/* The values() evaluation's arrays (the rows function with its own input and outputs). */
static int pcbf_x_values_open(pcbf_filter *f) {
    pcbf_casadi_int sz_arg, sz_res, sz_iw, sz_w;
    pcbf_filter_model_rows_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    f->v_arg = (const double **)calloc((size_t)(sz_arg > 1 ? sz_arg : 1), sizeof(double *));
    f->v_res = (double **)calloc((size_t)(sz_res > 10 ? sz_res : 10), sizeof(double *));
    f->v_iw = (pcbf_casadi_int *)calloc((size_t)(sz_iw > 1 ? sz_iw : 1), sizeof(pcbf_casadi_int));
    f->v_w = (double *)calloc((size_t)(sz_w > 1 ? sz_w : 1), sizeof(double));
    f->v_inp = (double *)calloc((size_t)(PCBF_X_NIN + PCBF_X_NREC + PCBF_X_NLMI_DATA + 2), sizeof(double));
    if (!f->v_arg || !f->v_res || !f->v_iw || !f->v_w || !f->v_inp) return -1;
    f->v_rec = f->v_inp + PCBF_X_NIN;
    f->v_lmi = f->v_rec + PCBF_X_NREC;
    f->v_stats = f->v_lmi + PCBF_X_NLMI_DATA;
    f->v_arg[0] = f->v_inp;
    f->v_res[PCBF_X_ROWS_REC] = f->v_rec; /* the other outputs are not written (NULL) */
    f->v_res[PCBF_X_ROWS_LMI] = f->v_lmi;
    f->v_res[PCBF_X_ROWS_STATS] = f->v_stats;
    f->v_inp[PCBF_X_OFF_DT] = PCBF_FILTER_DT;
    return 0;
}

PCBF_FILTER_API pcbf_filter *pcbf_filter_init(int *error) {
    pcbf_filter *f = (pcbf_filter *)calloc(1, sizeof(pcbf_filter));
    int err = 0, i;
    if (error) *error = 0;
    if (f) {
        f->mem = (double *)calloc(PCBF_X_NMEM, sizeof(double));
        f->imem = (int32_t *)calloc(PCBF_X_NIMEM > 0 ? PCBF_X_NIMEM : 1, sizeof(int32_t));
    }
    if (!f || !f->mem || !f->imem) {
        if (error) *error = -10;
        pcbf_filter_free(f);
        return NULL;
    }
    for (i = 0; i < PCBF_X_NMEM; i++) f->mem[i] = pcbf_x_mem0[i];
    for (i = 0; i < PCBF_X_NIMEM; i++) f->imem[i] = pcbf_x_imem0[i];
    pcbf_x_pointers(f->mem, f->imem, f->ptrs);
    f->t_last = -PCBF_INF;
    f->rt = PCBF_API(init)(pcbf_x_cfg, f->ptrs, pcbf_x_params, &err);
    if (!f->rt || pcbf_x_fallback_open(f) != 0 || pcbf_x_values_open(f) != 0) {
        if (error) *error = f->rt ? -11 : err;
        pcbf_filter_free(f);
        return NULL;
    }
    return f;
}

PCBF_FILTER_API int pcbf_filter_reset(pcbf_filter *f) {
    int i;
    if (!f) return PCBF_FILTER_E_ARGUMENT;
    for (i = 0; i < PCBF_X_NMEM; i++) f->mem[i] = pcbf_x_mem0[i];
    for (i = 0; i < PCBF_X_NIMEM; i++) f->imem[i] = pcbf_x_imem0[i];
    f->t_last = -PCBF_INF;
    return PCBF_API(reset)(f->rt) == 0 ? 0 : PCBF_FILTER_E_INFEASIBLE;
}

PCBF_FILTER_API int pcbf_filter_step(pcbf_filter *f, const double *x, int n_x,
                                     const double *u_ref, int n_u, double t, const double *w,
                                     int n_w, pcbf_filter_output *out) {
    double *inp, slack = 0.0;
    const double *o, *z;
    int code, status = PCBF_FILTER_OPTIMAL, i, extra = 0, safe, k_ok;
    if (!f || !out || !pcbf_x_arguments_ok(f, x, n_x, u_ref, n_u, t, w, n_w))
        return PCBF_FILTER_E_ARGUMENT;
    inp = f->mem + PCBF_X_OFF_INP;
    for (i = 0; i < PCBF_FILTER_NX; i++) inp[PCBF_X_OFF_X + i] = x[i];
    for (i = 0; i < PCBF_FILTER_NU; i++) inp[PCBF_X_OFF_UREF + i] = u_ref[i];
    for (i = 0; i < PCBF_FILTER_NW; i++) inp[PCBF_X_OFF_W + i] = w[i];
    inp[PCBF_X_OFF_T] = t;
    code = PCBF_API(step)(f->rt);
    if (code == STEP_BAD_NUMBERS) {
        if (pcbf_x_model_not_finite(f)) return PCBF_FILTER_E_MODEL;
        code = PCBF_API(cont)(f->rt); /* an overflowing sum of finite numbers */
    }
    if (code == STEP_FALLBACK) {
        if (PCBF_X_POLICY_RAISE ||
            pcbf_fb_solve(&f->fb, inp + PCBF_X_OFF_Z, &slack, &extra) != 0)
            return PCBF_FILTER_E_INFEASIBLE;
        PCBF_API(finish)(f->rt, extra);
        status = PCBF_FILTER_RELAXED;
    } else if (code == STEP_UNSAFE_RAISE) {
        return PCBF_FILTER_E_UNSAFE;
    } else if (code != STEP_DONE) {
        return PCBF_FILTER_E_ARGUMENT; /* the runtime's own input check (checked above) */
    }
    o = pcbf_x_results(f);
    safe = o[OUT_SAFE] > 0.0;
    k_ok = o[OUT_K_OK] > 0.0;
    if (status == PCBF_FILTER_OPTIMAL && !(safe && k_ok)) status = PCBF_FILTER_UNSAFE;
    z = inp + PCBF_X_OFF_Z;
    for (i = 0; i < PCBF_FILTER_NU; i++) out->u[i] = z[i];
    for (i = 0; i < PCBF_FILTER_NKD; i++) out->kdot[i] = z[PCBF_FILTER_NU + i];
    for (i = 0; i < PCBF_FILTER_NPIECES; i++) out->pieces[i] = f->mem[PCBF_X_OFF_PIECES + i];
    for (i = 0; i < PCBF_FILTER_NRHO; i++) out->rho[i] = f->mem[PCBF_X_OFF_RHO + i];
    for (i = 0; i < PCBF_FILTER_NREPORTS; i++) out->reports[i] = f->mem[PCBF_X_OFF_REPORTS + i];
    out->h = o[OUT_H];
    out->status = status;
    out->safe = safe;
    out->slack = slack;
    out->guard_scale = o[OUT_GUARD_SCALE];
    out->iterations = (int)o[OUT_ITERATIONS];
    out->solves = (int)o[OUT_SOLVES];
    out->rounds = (int)o[OUT_ROUNDS];
    out->solve_time = o[OUT_SOLVE_TIME];
    out->deadline_missed = o[OUT_MISSED] > 0.0 || out->solve_time > PCBF_X_DEADLINE;
    /* k <- k+ (the step is taken) */
    for (i = 0; i < PCBF_FILTER_NK; i++) {
        inp[PCBF_X_OFF_K + i] = f->mem[PCBF_X_OFF_KNEXT + i];
        out->k[i] = inp[PCBF_X_OFF_K + i];
    }
    f->t_last = t;
    return status;
}

PCBF_FILTER_API void pcbf_filter_k(const pcbf_filter *f, double *k) {
    int i;
    for (i = 0; i < PCBF_FILTER_NK; i++) k[i] = f->mem[PCBF_X_OFF_INP + PCBF_X_OFF_K + i];
}

PCBF_FILTER_API void pcbf_filter_predicted_state(const pcbf_filter *f, double *x_next) {
    int i;
    for (i = 0; i < PCBF_FILTER_NX; i++) x_next[i] = f->mem[PCBF_X_OFF_XNEXT + i];
}

PCBF_FILTER_API int pcbf_filter_values(pcbf_filter *f, const double *x, const double *k,
                                       double t, const double *w, double *pieces, double *rho,
                                       double *margin) {
    double m;
    int i, b;
    if (!f || !x || !k || (PCBF_FILTER_NW > 0 && !w)) return PCBF_FILTER_E_ARGUMENT;
    for (i = 0; i < PCBF_FILTER_NX; i++) f->v_inp[PCBF_X_OFF_X + i] = x[i];
    for (i = 0; i < PCBF_FILTER_NK; i++) f->v_inp[PCBF_X_OFF_K + i] = k[i];
    for (i = 0; i < PCBF_FILTER_NW; i++) f->v_inp[PCBF_X_OFF_W + i] = w[i];
    f->v_inp[PCBF_X_OFF_T] = t;
    pcbf_filter_model_rows(f->v_arg, f->v_res, f->v_iw, f->v_w, 0);
    for (i = 0; i < PCBF_FILTER_NPIECES; i++) pieces[i] = f->v_rec[i];
    for (i = 0; i < PCBF_FILTER_NRHO; i++) rho[i] = f->v_rec[2 * PCBF_FILTER_NPIECES + i];
    m = f->v_stats[0];
    for (b = 0; b < PCBF_X_NBIG; b++) { /* LMIs larger than 2x2: their smallest eigenvalue */
        double lam = pcbf_lam_min(pcbf_x_big_r[b], f->v_lmi + pcbf_x_big_off[b], f->lam_w,
                                  f->lam_v, f->lam_work);
        if (lam < m) m = lam;
    }
    *margin = m;
    return 0;
}

PCBF_FILTER_API const char *pcbf_filter_status_name(int status) {
    switch (status) {
    case PCBF_FILTER_OPTIMAL: return "optimal";
    case PCBF_FILTER_RELAXED: return "relaxed";
    case PCBF_FILTER_HOLD: return "hold";
    case PCBF_FILTER_UNSAFE: return "unsafe";
    case PCBF_FILTER_E_ARGUMENT: return "bad argument";
    case PCBF_FILTER_E_MODEL: return "model number not finite";
    case PCBF_FILTER_E_INFEASIBLE: return "infeasible";
    case PCBF_FILTER_E_UNSAFE: return "outside the safe set";
    default: return "unknown";
    }
}
