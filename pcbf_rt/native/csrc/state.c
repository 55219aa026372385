/* The step state's life cycle: init reads the layout the Python side wrote (pcbf_cfg in
 * pcbf.h), takes the model's functions and buffers from the pointer table and allocates the
 * rest once; free releases what init allocated. Included by runtime.c after step.c. */

PCBF_EXPORT void PCBF_API(free)(void *handle) {
    pcbf_state *st = (pcbf_state *)handle;
    int i;
    if (!st) return;
    for (i = 0; i < PCBF_SLOTS; i++)
        if (pcbf_slot[i] == st) pcbf_slot[i] = NULL;
    daqp_close(&st->B);
    if (st->c.nlmi > 0) lmi_free(&st->L);
    if (st->c.nchecked > 0) se_free(&st->S);
    free(st->G.mem);
    free(st->B.sense0);
    free(st->B.lam);
    free(st->cfg_mem);
    free((void *)st->arg);
    free(st->res_rows);
    free(st->res_next);
    free(st->res_cut);
    free(st->iw);
    free(st->w);
    free(st);
}

/* Read the layout (header, then its arrays) into st->c; 0 on success. */
static int read_cfg(pcbf_state *st, const int *cfg) {
    pcbf_cfg *c = &st->c;
    int n, *m;
    c->nx = cfg[0]; c->nu = cfg[1]; c->nk = cfg[2]; c->nkd = cfg[3]; c->nw = cfg[4];
    c->nz = cfg[5]; c->ns = cfg[6]; c->nmain = cfg[7]; c->nrows = cfg[8]; c->nin = cfg[9];
    c->off_s = cfg[10]; c->off_z = cfg[11]; c->row_model = cfg[12]; c->row_lmi = cfg[13];
    c->row_cuts = cfg[14]; c->row_extra = cfg[15]; c->ng = cfg[16]; c->nchecked = cfg[17];
    c->npool = cfg[18]; c->nlmi = cfg[19]; c->lmi_c = cfg[20]; c->lmi_rows = cfg[21];
    c->lmi_rmax = cfg[22]; c->lmi_nref_max = cfg[23]; c->nbig = cfg[24]; c->big_rmax = cfg[25];
    c->np = cfg[26]; c->off_x = cfg[27]; c->off_uref = cfg[28]; c->off_w = cfg[29];
    n = c->nchecked + 5 * c->nlmi + 3 * c->nbig + c->ns;
    st->cfg_mem = m = (int *)calloc((size_t)(n > 0 ? n : 1), sizeof(int));
    if (!m) return -1;
    memcpy(m, cfg + PCBF_CFG_HEADER, (size_t)n * sizeof(int));
    c->checked = m; m += c->nchecked;
    c->lmi_r = m; m += c->nlmi;
    c->lmi_nref = m; m += c->nlmi;
    c->lmi_row0 = m; m += c->nlmi;
    c->lmi_off = m; m += c->nlmi;
    c->lmi_pred = m; m += c->nlmi;
    c->big_g = m; m += c->nbig;
    c->big_r = m; m += c->nbig;
    c->big_off = m; m += c->nbig;
    c->affine = m;
    return 0;
}

/* Set up on the Python side's buffers; NULL with *error set if anything fails (DAQP's
 * layout does not validate, or memory). */
PCBF_EXPORT void *PCBF_API(init)(const int *cfg, void **p, const double *pr, int *error) {
    pcbf_state *st = (pcbf_state *)calloc(1, sizeof(pcbf_state));
    pcbf_casadi_int sz_arg, sz_res, sz_iw, sz_w, n_arg = 1, n_res = 10, n_iw = 1, n_w = 1;
    double *A = (double *)p[P_A], *lo = (double *)p[P_LO], *hi = (double *)p[P_HI];
    const pcbf_cfg *c;
    *error = 0;
    if (!st || read_cfg(st, cfg) != 0) {
        *error = -10;
        free(st);
        return NULL;
    }
    c = &st->c;
    st->fn_rows = (pcbf_casadi_fn)p[P_FN_ROWS];
    st->fn_next = (pcbf_casadi_fn)p[P_FN_NEXT];
    st->fn_cut = (pcbf_casadi_fn)p[P_FN_CUT];
#define PCBF_WORK_MAX(fn)                                                                     \
    ((pcbf_casadi_work_fn)(fn))(&sz_arg, &sz_res, &sz_iw, &sz_w);                              \
    if (sz_arg > n_arg) n_arg = sz_arg;                                                       \
    if (sz_res > n_res) n_res = sz_res;                                                       \
    if (sz_iw > n_iw) n_iw = sz_iw;                                                           \
    if (sz_w > n_w) n_w = sz_w;
    PCBF_WORK_MAX(p[P_FN_ROWS_WORK])
    PCBF_WORK_MAX(p[P_FN_NEXT_WORK])
    PCBF_WORK_MAX(p[P_FN_CUT_WORK])
#undef PCBF_WORK_MAX
    st->arg = (const double **)calloc((size_t)n_arg, sizeof(double *));
    st->res_rows = (double **)calloc((size_t)n_res, sizeof(double *));
    st->res_next = (double **)calloc((size_t)n_res, sizeof(double *));
    st->res_cut = (double **)calloc((size_t)n_res, sizeof(double *));
    st->iw = (pcbf_casadi_int *)calloc((size_t)n_iw, sizeof(pcbf_casadi_int));
    st->w = (double *)calloc((size_t)n_w, sizeof(double));
    st->B.sense0 = (int *)calloc((size_t)(c->nrows > 0 ? c->nrows : 1), sizeof(int));
    st->B.lam = (double *)calloc((size_t)(c->nrows > 0 ? c->nrows : 1), sizeof(double));
    if (!st->arg || !st->res_rows || !st->res_next || !st->res_cut || !st->iw || !st->w ||
        !st->B.sense0 || !st->B.lam || guard_alloc(&st->G, c) != 0 ||
        (c->nlmi > 0 && lmi_alloc(&st->L, c) != 0) ||
        (c->nchecked > 0 && se_alloc(&st->S, c) != 0)) {
        *error = -10;
        PCBF_API(free)(st);
        return NULL;
    }
    st->inp = (double *)p[P_INP];
    st->out = (double *)p[P_OUT];
    st->stats = (double *)p[P_STATS];
    st->reports = (double *)p[P_REPORTS];
    st->rec = (double *)p[P_REC];
    st->arg[0] = st->inp;
    st->res_rows[0] = A + c->row_model * c->nz;
    st->res_rows[1] = lo + c->row_model;
    st->res_rows[2] = hi + c->row_model;
    st->res_rows[3] = A + c->row_extra * c->nz;
    st->res_rows[4] = lo + c->row_extra;
    st->res_rows[5] = hi + c->row_extra;
    st->res_rows[6] = st->rec;
    st->res_rows[7] = (double *)p[P_LMI];
    st->res_rows[8] = (double *)p[P_Q];
    st->res_rows[9] = st->stats;
    st->res_next[0] = (double *)p[P_D];
    st->res_next[1] = (double *)p[P_E];
    st->res_next[2] = (double *)p[P_G];
    st->res_next[3] = (double *)p[P_KNEXT];
    st->res_next[4] = (double *)p[P_RNEXT];
    st->res_next[5] = (double *)p[P_XNEXT];
    st->res_cut[0] = (double *)p[P_J];
    st->clock = (double (*)(void))p[P_CLOCK];
    st->w_lo = (const double *)p[P_W_BOUNDS];
    st->w_hi = st->w_lo + c->nw;
    if (p[P_BLAS_DGEMM] && p[P_BLAS_DGEMV] && p[P_BLAS_DDOT]) { /* NumPy's BLAS */
        pcbf_dgemm = (pcbf_dgemm_t)p[P_BLAS_DGEMM];
        pcbf_dgemv = (pcbf_dgemv_t)p[P_BLAS_DGEMV];
        pcbf_ddot = (pcbf_ddot_t)p[P_BLAS_DDOT];
    }
    st->safe_tol = pr[PR_SAFE_TOL];
    st->policy_raise = (int)pr[PR_POLICY_RAISE];
    st->max_rounds = (int)pr[PR_MAX_ROUNDS];
    /* DAQP */
    st->B.api.update_ldp = (int (*)(int, pcbf_daqp_workspace *, pcbf_daqp_problem *))p[P_DAQP_UPDATE];
    st->B.api.solve = (void (*)(pcbf_daqp_result *, pcbf_daqp_workspace *))p[P_DAQP_SOLVE];
    st->B.api.first_violating =
        (int (*)(double *, double *, double *, double *, int, int, int, double))p[P_DAQP_FIRST_VIOLATING];
    st->B.api.setup_main =
        (int (*)(pcbf_daqp_problem *, pcbf_daqp_workspace *, double *, int))p[P_DAQP_SETUP];
    st->B.api.allocate_settings = (void (*)(pcbf_daqp_workspace *))p[P_DAQP_ALLOC_SETTINGS];
    st->B.api.default_settings = (void (*)(pcbf_daqp_settings *))p[P_DAQP_DEFAULT_SETTINGS];
    st->B.api.free_workspace = (void (*)(pcbf_daqp_workspace *))p[P_DAQP_FREE_WORKSPACE];
    st->B.api.free_ldp = (void (*)(pcbf_daqp_workspace *))p[P_DAQP_FREE_LDP];
    st->B.nz = c->nz;
    st->B.nrows = c->nrows;
    st->B.H = (double *)p[P_H];
    st->B.f = (double *)p[P_Q];
    st->B.A = A;
    st->B.hi = hi;
    st->B.lo = lo;
    st->B.z = st->inp + c->off_z;
    st->B.iter_limit = (int)pr[PR_ITER_LIMIT];
    st->B.primal_tol = pr[PR_PRIMAL_TOL];
    st->B.time_limit = pr[PR_TIME_LIMIT];
    st->B.verify_tol = pr[PR_VERIFY_TOL];
    /* the guard */
    st->G.g = (double *)p[P_G];
    st->G.R_next = (double *)p[P_RNEXT];
    st->G.kdot = st->inp + c->off_z + c->nu;
    st->G.tau = pr[PR_GUARD_TAU];
    st->G.safe_tol = pr[PR_GUARD_SAFE_TOL];
    st->G.enabled = (int)pr[PR_GUARD_ENABLED];
    if (c->nlmi > 0) {
        double *data = (double *)p[P_LMI];
        st->L.Rv = data;
        st->L.DR = data + c->lmi_c;
        st->L.rhs = data + c->lmi_c * (c->nkd + 1);
        st->L.Ak = A + c->row_lmi * c->nz + c->nu;
        st->L.lo = lo + c->row_lmi;
        st->L.tol = pr[PR_LMI_TOL];
        lmi_reset(&st->L);
    }
    if (c->nchecked > 0) {
        st->S.s = st->inp + c->off_s;
        st->S.lo = lo + c->row_model;
        st->S.D = (double *)p[P_D];
        st->S.E = (double *)p[P_E];
        st->S.J = (double *)p[P_J];
        st->S.z = st->inp + c->off_z;
        st->S.pool_A = A + c->row_cuts * c->nz;
        st->S.pool_lo = lo + c->row_cuts;
        st->S.pool_owner = (int32_t *)p[P_POOL_OWNER];
        st->S.tol = pr[PR_SE_TOL];
        se_reset(&st->S);
    }
    *error = daqp_open(&st->B);
    if (*error != 0) {
        PCBF_API(free)(st);
        return NULL;
    }
    return st;
}

/* The runtime's build (the cache entry's name, checked at load). */
PCBF_EXPORT const char *PCBF_API(digest)(void) { return PCBF_DIGEST; }
