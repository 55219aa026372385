/* Sample-exact rows: carried margins, Kelley cuts and predicted cuts (docs/design.md §5).
 *
 * A port of pcbf_rt/sampled.py (SampleExact, CutRows) on the same buffers. One difference
 * of bookkeeping only: the margins for the next step are written to s_next and copied into
 * the input vector when the next step starts, so that the record of this step (copied by
 * Python after the call) holds the margins this step used, as the Python engine's does.
 */
#define PCBF_CUSHION 0.25
#define PCBF_OVERSHOOT 0.5

typedef struct {
    const pcbf_cfg *c;
    double *s;          /* margins: the input vector's s (n_s) */
    double *s_next;
    double *lo;         /* QP lower bounds of the pieces' and rho rows (n_main) */
    const double *D, *E, *J; /* one-step outputs: n_s, n_s, n_main x n_z */
    const double *z;
    double *pool_A, *pool_lo; /* the cut pool's QP rows (NPOOL x NZ) and bounds */
    int32_t *pool_owner;      /* the smooth row each pool row's cut belongs to (-1: none) */
    double tol;
    int rounds, used, written;
    unsigned char *cut_rows, *sticky; /* per smooth row */
    int n_sticky;
} pcbf_se;

static int se_alloc(pcbf_se *S, const pcbf_cfg *c) {
    S->c = c;
    S->s_next = (double *)calloc((size_t)c->ns, sizeof(double));
    S->cut_rows = (unsigned char *)calloc((size_t)c->ns, 1);
    S->sticky = (unsigned char *)calloc((size_t)c->ns, 1);
    return S->s_next && S->cut_rows && S->sticky ? 0 : -1;
}

static void se_free(pcbf_se *S) {
    free(S->s_next);
    free(S->cut_rows);
    free(S->sticky);
}

static void se_reset(pcbf_se *S) {
    const pcbf_cfg *cf = S->c;
    int i;
    for (i = 0; i < cf->ns; i++) {
        S->s[i] = 0.0;
        S->s_next[i] = 0.0;
        S->cut_rows[i] = S->sticky[i] = 0;
    }
    for (i = 0; i < cf->npool * cf->nz; i++) S->pool_A[i] = 0.0;
    for (i = 0; i < cf->npool; i++) {
        S->pool_lo[i] = -PCBF_INF;
        S->pool_owner[i] = -1;
    }
    S->rounds = S->used = S->written = S->n_sticky = 0;
}

/* Put row i's cut at the answer (D_i(z) = d) into the pool; lift row i. */
static void se_write(pcbf_se *S, int i, double d) {
    const pcbf_cfg *cf = S->c;
    int slot = S->written % cf->npool, c;
    const double *Ji = S->J + (size_t)i * cf->nz;
    double *a = S->pool_A + (size_t)slot * cf->nz, dot = np_dot(cf->nz, Ji, 1, S->z, 1);
    S->lo[i] = -PCBF_INF;
    for (c = 0; c < cf->nz; c++) a[c] = Ji[c];
    S->pool_lo[slot] = d > -PCBF_INF
                           ? dot - d + S->tol + (cf->affine[i] ? 0.0 : PCBF_OVERSHOOT) * fmax(-d, 0.0)
                                     : PCBF_INF;
    S->pool_owner[slot] = i;
    S->written++;
    S->used = S->written < cf->npool ? S->written : cf->npool;
}

/* SampleExact.begin: empty the pool, predicted cuts for the rows cut at the last step. */
static void se_begin(pcbf_se *S, void (*eval_next)(void *), void (*eval_cut)(void *),
                     void *ctx) {
    const pcbf_cfg *cf = S->c;
    int i, c;
    S->rounds = 0;
    if (S->used) {
        for (i = 0; i < S->used; i++) {
            for (c = 0; c < cf->nz; c++) S->pool_A[i * cf->nz + c] = 0.0;
            S->pool_lo[i] = -PCBF_INF;
        }
        S->used = S->written = 0;
    }
    for (i = 0; i < cf->ns; i++) S->cut_rows[i] = 0;
    if (!S->n_sticky) return;
    eval_next(ctx);
    eval_cut(ctx);
    for (i = 0; i < cf->ns; i++)
        if (S->sticky[i] && S->D[i] > -PCBF_INF && S->D[i] < PCBF_INF)
            se_write(S, i, S->D[i]);
}

/* SampleExact.tighten: cut every checked row whose D misses by more than eps. */
static int se_tighten(pcbf_se *S, void (*eval_cut)(void *), void *ctx) {
    const pcbf_cfg *cf = S->c;
    int i, k, changed = 0;
    double dmin = PCBF_INF;
    for (i = 0; i < cf->ns; i++)
        if (S->D[i] < dmin) dmin = S->D[i];
    if (dmin >= -S->tol) return 0;
    eval_cut(ctx);
    for (k = 0; k < cf->nchecked; k++) {
        i = cf->checked[k];
        if (S->D[i] < -S->tol) {
            se_write(S, i, S->D[i]);
            S->cut_rows[i] = 1;
            changed = 1;
        }
    }
    S->rounds += changed;
    return changed;
}

/* SampleExact.shortfall: the row that misses its one-step condition most (-1: none). */
static int se_shortfall(const pcbf_se *S, double *value) {
    const pcbf_cfg *cf = S->c;
    int k, worst = cf->checked[0];
    for (k = 1; k < cf->nchecked; k++)
        if (S->D[cf->checked[k]] < S->D[worst]) worst = cf->checked[k];
    *value = S->D[worst];
    return S->D[worst] >= -S->tol ? -1 : worst;
}

/* SampleExact.drop: remove the carried margins from the bounds; whether there were any. */
static int se_drop(pcbf_se *S) {
    const pcbf_cfg *cf = S->c;
    int k, had = 0;
    for (k = 0; k < cf->nchecked; k++) {
        int i = cf->checked[k];
        if (S->s[i] != 0.0) {
            S->lo[i] = S->lo[i] - S->s[i];
            S->s[i] = 0.0;
            had = 1;
        }
    }
    return had;
}

/* SampleExact.carry, into s_next (copied into s when the next step starts). */
static void se_carry(pcbf_se *S, int kept) {
    const pcbf_cfg *cf = S->c;
    int k, i;
    S->n_sticky = 0;
    for (i = 0; i < cf->ns; i++) {
        S->sticky[i] = kept && S->cut_rows[i];
        S->n_sticky += S->sticky[i];
    }
    for (k = 0; k < cf->nchecked; k++) {
        double e;
        i = cf->checked[k];
        e = S->E[i];
        S->s_next[i] = !kept ? 0.0 : e > 0.0 ? e * (1.0 + PCBF_CUSHION) + S->tol : S->tol;
    }
}

