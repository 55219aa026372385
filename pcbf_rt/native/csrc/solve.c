/* DAQP, warm, on the filter's QP buffers: setup, solve, verification (pcbf_rt/backends/).
 *
 * The same sequence as DaqpBackend on its C path (daqp_.py, daqp_c.py) and Backend.solve /
 * verify (base.py): a workspace set up once on the buffers; each solve refreshes M, v, d and
 * the sense from them and starts from the last working set; a NaN objective (DAQP 0.11's
 * answer when a bound of a row in its working set became infinite) sets DAQP up again and
 * solves cold; any failure drops the warm start (the next solve sets up again).
 */

typedef struct {
    pcbf_daqp_api api;
    pcbf_daqp_problem qp;
    pcbf_daqp_workspace work;
    pcbf_daqp_result res;
    int nz, nrows;
    int *sense0;
    double *lam;
    double *H, *f, *A, *hi, *lo, *z;
    int iter_limit;
    double primal_tol, time_limit, verify_tol;
    int ready, stale, iterations, cold_retries;
    double fval;
    int err_kind, err_flag, err_row;
    double err_value;
} pcbf_daqp;

static void daqp_close(pcbf_daqp *B) {
    if (B->ready) {
        B->api.free_workspace(&B->work);
        B->api.free_ldp(&B->work);
        B->ready = 0;
    }
}

/* A new workspace on the buffers (DaqpWorkspace.__init__); 0 on success. */
static int daqp_open(pcbf_daqp *B) {
    pcbf_daqp_settings defaults;
    double setup_time = 0.0;
    int flag, i;
    daqp_close(B);
    memset(&B->work, 0, sizeof(B->work));
    for (i = 0; i < B->nrows; i++) B->sense0[i] = 0;
    B->qp.n = B->nz;
    B->qp.m = B->nrows;
    B->qp.ms = 0;
    B->qp.H = B->H;
    B->qp.f = B->f;
    B->qp.A = B->A;
    B->qp.bupper = B->hi;
    B->qp.blower = B->lo;
    B->qp.sense = B->sense0;
    B->qp.break_points = NULL;
    B->qp.nh = 0;
    B->qp.problem_type = 0;
    B->api.allocate_settings(&B->work);
    if (!B->work.settings) return -1;
    B->api.default_settings(&defaults);
    if (memcmp(B->work.settings, &defaults, sizeof(defaults)) != 0) {
        B->api.free_workspace(&B->work);
        return -2;
    }
    flag = B->api.setup_main(&B->qp, &B->work, &setup_time, 0);
    if (flag < 0) {
        B->api.free_workspace(&B->work);
        B->api.free_ldp(&B->work);
        return -3;
    }
    B->ready = 1;
    if (B->work.n != B->nz || B->work.m != B->nrows || B->work.ms != 0 || !B->work.sense ||
        B->work.qp != &B->qp) {
        daqp_close(B);
        return -4;
    }
    B->work.settings->iter_limit = B->iter_limit;
    B->work.settings->primal_tol = B->primal_tol;
    if (B->time_limit > 0) B->work.settings->time_limit = B->time_limit;
    B->qp.sense = B->work.sense;
    B->res.x = B->z;
    B->res.lam = B->lam;
    B->stale = 0;
    return 0;
}

static int daqp_status(int flag) {
    switch (flag) {
    case 1: case 2: case 4: return QP_SOLVED;
    case -1: return QP_INFEASIBLE;
    case -4: return QP_MAX_ITER;
    case -7: return QP_TIME_LIMIT;
    default: return QP_ERROR;
    }
}

/* Update and solve the current workspace: DAQP's exit flag; *nan if fval is NaN. */
static int daqp_solve_current(pcbf_daqp *B, int *nan) {
    int flag = B->api.update_ldp(PCBF_DAQP_UPDATE, &B->work, &B->qp);
    if (flag >= 0) {
        B->api.solve(&B->res, &B->work);
        B->fval = B->res.fval;
        flag = B->res.exitflag;
        if (B->fval == B->fval) B->iterations = B->res.iter;
    }
    *nan = B->fval != B->fval;
    return flag;
}

static int daqp_rows_hold(pcbf_daqp *B, double tol) {
    return B->api.first_violating(B->z, B->A, B->hi, B->lo, B->nz, B->nrows, 0, tol) ==
           B->nrows;
}

/* Backend._verify_relative: lo <= A z <= hi to verify_tol * (1 + |bound|). */
static int daqp_verify_relative(pcbf_daqp *B) {
    double tol = B->verify_tol;
    int i, c;
    for (i = 0; i < B->nrows; i++) {
        double az = 0.0, gap, bound;
        for (c = 0; c < B->nz; c++) az += B->A[i * B->nz + c] * B->z[c];
        gap = fmax(B->lo[i] - az, az - B->hi[i]);
        if (!(gap > tol)) continue;
        bound = az < B->lo[i] ? B->lo[i] : B->hi[i];
        if (gap > tol * (1.0 + fabs(bound))) {
            B->err_kind = ERR_ROW;
            B->err_row = i;
            B->err_value = gap;
            return QP_ERROR;
        }
    }
    return QP_SOLVED;
}

static void daqp_failed(pcbf_daqp *B, int status) {
    if (B->err_kind == ERR_NONE) {
        B->err_kind = ERR_STATUS;
        B->err_flag = status;
    }
    B->stale = 1;
}

/* Backend.solve(verify) with DaqpBackend._solve. */
static int daqp_run(pcbf_daqp *B, int verify) {
    int flag, nan, status, c;
    double sum = 0.0;
    B->err_kind = ERR_NONE;
    if (B->stale || !B->ready) {
        if (daqp_open(B) != 0) {
            B->err_kind = ERR_SETUP;
            B->stale = 1;
            return QP_ERROR;
        }
    }
    flag = daqp_solve_current(B, &nan);
    if (nan) {
        B->cold_retries++;
        if (daqp_open(B) != 0) {
            B->err_kind = ERR_SETUP;
            B->stale = 1;
            return QP_ERROR;
        }
        flag = daqp_solve_current(B, &nan);
    }
    status = nan ? QP_ERROR : daqp_status(flag);
    if (status == QP_SOLVED) {
        for (c = 0; c < B->nz; c++) sum += B->z[c];
        if (!isfinite(sum))  /* an overflowing sum of finite entries passes */
            for (c = 0, sum = 0.0; c < B->nz; c++) sum += isfinite(B->z[c]) ? 0.0 : NAN;
        if (sum != sum) {
            B->err_kind = ERR_NONFINITE;
            status = QP_ERROR;
        } else if (verify && B->verify_tol > 0 && !daqp_rows_hold(B, B->verify_tol)) {
            status = daqp_verify_relative(B);
        }
    }
    if (status != QP_SOLVED) daqp_failed(B, status);
    return status;
}

/* Backend.verify after solves without the check. */
static int daqp_verify(pcbf_daqp *B) {
    int status;
    if (B->verify_tol <= 0 || daqp_rows_hold(B, B->verify_tol)) return QP_SOLVED;
    status = daqp_verify_relative(B);
    if (status != QP_SOLVED) daqp_failed(B, status);
    return status;
}
