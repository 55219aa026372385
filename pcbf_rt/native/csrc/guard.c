/* The guard on k+ (pcbf_rt/guard.py): backtrack the k-step while a parameter constraint's
 * margin at (k+, t + dt) is below -tau; report when none passes (docs/design.md §5). */

#define PCBF_HALVINGS 30

typedef struct {
    const pcbf_cfg *c;
    const double *g;      /* rho_i(k+) and lambda_min R_l(k+) (NaN for large LMIs) */
    const double *R_next; /* vec R_l(k+) of the large LMIs */
    double *kdot;         /* the answer's k-dot (scaled in place) */
    double tau, safe_tol;
    int enabled;
    double *kd, *V, *w, *work, *mem;
} pcbf_guard;

static int guard_alloc(pcbf_guard *G, const pcbf_cfg *c) {
    int r = c->big_rmax > 0 ? c->big_rmax : 1, kd = c->nkd > 0 ? c->nkd : 1;
    G->c = c;
    G->mem = (double *)calloc((size_t)(kd + 2 * r * r + r), sizeof(double));
    if (!G->mem) return -1;
    G->kd = G->mem;
    G->V = G->kd + kd;
    G->work = G->V + r * r;
    G->w = G->work + r * r;
    return 0;
}

/* Guard.margin: the smallest margin at the evaluated k+ (-inf if one is NaN). */
static double guard_margin(pcbf_guard *G) {
    const pcbf_cfg *cf = G->c;
    double m = PCBF_INF, total = 0.0;
    int i, b, off = 0;
    for (i = 0; i < cf->ng; i++) {
        int big = 0;
        for (b = 0; b < cf->nbig; b++) big |= cf->big_g[b] == i;
        if (big) continue;
        total += G->g[i];
        if (G->g[i] < m) m = G->g[i];
    }
    for (b = 0; b < cf->nbig; b++) {
        int r = cf->big_r[b];
        double lam = pcbf_lam_min(r, G->R_next + off, G->w, G->V, G->work);
        off += r * r;
        total += lam;
        if (lam < m) m = lam;
    }
    if (total != total) return -PCBF_INF;
    return m;
}

/* Guard.step after the one-step outputs are at the answer: *scale, returns k_ok. */
static int guard_step(pcbf_guard *G, void (*eval_next)(void *), void *ctx, double *scale) {
    const pcbf_cfg *cf = G->c;
    double first = guard_margin(G), best, best_scale = 1.0, s = 0.5;
    int i, l;
    if (first >= -G->tau || !G->enabled) {
        *scale = 1.0;
        return first >= -G->safe_tol;
    }
    for (l = 0; l < cf->nkd; l++) G->kd[l] = G->kdot[l];
    best = first;
    for (i = 0; i < PCBF_HALVINGS; i++) {
        double f = i == PCBF_HALVINGS - 1 ? 0.0 : s, m;
        for (l = 0; l < cf->nkd; l++) G->kdot[l] = G->kd[l] * f;
        eval_next(ctx);
        m = guard_margin(G);
        if (m >= -G->tau) {
            *scale = f;
            return 1;
        }
        if (m > best) {
            best = m;
            best_scale = f;
        }
        s *= 0.5;
    }
    for (l = 0; l < cf->nkd; l++) G->kdot[l] = G->kd[l] * best_scale;
    eval_next(ctx);
    *scale = best_scale;
    return best >= -G->safe_tol;
}
