/* The LMI block: eigen-cuts, warm refinement cuts and predicted cuts (paper eq. 20-25).
 *
 * A line-by-line port of pcbf_rt/constraints/lmi.py (LmiRows) and its layout
 * (lmi_layout.py): the same rows, slots, predictions and reports, in the same order and with
 * the same products (linalg.c), so the two engines give the same answers. Read that module
 * for the why of every rule.
 */

#define PCBF_MERGE_COS 0.9999995000000417 /* cos(1e-3) (lmi.MERGE_COS) */
#define PCBF_PREDICT_SLACK 1e3

typedef struct {
    int used, filled, has_final, final_id, prev_id, has_prev, n_slot_pq, pred_slot, lam_valid;
    double final_p, final_q, final_lam, prev_p, prev_q, pred_p, pred_q, lam_at;
    double *eig, *slot_p, *slot_q, *lam_at_kd;
} pcbf_lmi_state;

typedef struct {
    const pcbf_cfg *c;
    pcbf_lmi_state *s;
    double *Z, *pen, *Mv, *V, *VM, *wM, *work, *slack, *mem;
    int n_free;
    /* shared buffers */
    const double *Rv, *DR, *rhs; /* the evaluator's LMI data: C, C x n_kd, C */
    double *Ak;                  /* QP A rows of the block, from column n_u (stride nz) */
    double *lo;                  /* their lower bounds */
    double tol;
} pcbf_lmi;

/* Allocate the block's own arrays (init only); 0 on success. */
static int lmi_alloc(pcbf_lmi *L, const pcbf_cfg *c) {
    int i, rmax = c->lmi_rmax, nref = c->lmi_nref_max + 1, kd = c->nkd > 0 ? c->nkd : 1;
    size_t n = (size_t)c->lmi_rows * c->lmi_c + c->lmi_rows + c->lmi_c + 3 * rmax * rmax +
               rmax + nref + (size_t)c->nlmi * (rmax + 2 * nref + kd);
    double *p;
    L->c = c;
    L->s = (pcbf_lmi_state *)calloc((size_t)c->nlmi, sizeof(pcbf_lmi_state));
    L->mem = p = (double *)calloc(n, sizeof(double));
    if (!L->s || !p) return -1;
    L->Z = p; p += (size_t)c->lmi_rows * c->lmi_c;
    L->pen = p; p += c->lmi_rows;
    L->Mv = p; p += c->lmi_c;
    L->V = p; p += rmax * rmax;
    L->VM = p; p += rmax * rmax;
    L->work = p; p += rmax * rmax;
    L->wM = p; p += rmax;
    L->slack = p; p += nref;
    for (i = 0; i < c->nlmi; i++) {
        L->s[i].eig = p; p += rmax;
        L->s[i].slot_p = p; p += nref;
        L->s[i].slot_q = p; p += nref;
        L->s[i].lam_at_kd = p; p += kd;
    }
    return 0;
}

static void lmi_free(pcbf_lmi *L) {
    free(L->s);
    free(L->mem);
}

static void lmi_reset(pcbf_lmi *L) {
    const pcbf_cfg *cf = L->c;
    int i, j, c;
    L->n_free = 0;
    for (i = 0; i < cf->nlmi; i++) {
        pcbf_lmi_state *s = &L->s[i];
        int first = cf->lmi_row0[i] + cf->lmi_r[i];
        L->n_free += cf->lmi_nref[i];
        s->used = s->filled = 0;
        for (j = first; j < first + cf->lmi_nref[i]; j++) {
            for (c = 0; c < cf->lmi_c; c++) L->Z[j * cf->lmi_c + c] = 0.0;
            L->pen[j] = -PCBF_INF;
        }
        for (j = cf->lmi_row0[i]; j < first; j++) L->pen[j] = 0.0;
        s->lam_valid = 0;
        s->has_final = s->has_prev = 0;
        s->final_id = s->prev_id = 0;
        s->n_slot_pq = 0;
        s->pred_slot = -1;
    }
}

/* Z row `row` times the stacked dR/dk into the block's A row (its k-dot columns). */
static void lmi_row_A(pcbf_lmi *L, int row) {
    const pcbf_cfg *cf = L->c;
    np_matmul(1, cf->lmi_c, cf->nkd, &L->Z[row * cf->lmi_c], 0, 1, L->DR, cf->nkd, 1,
              L->Ak + (size_t)row * cf->nz, 0, 1);
}

static void lmi_predict(pcbf_lmi *L) {
    const pcbf_cfg *cf = L->c;
    int i, j;
    double slackmax = PCBF_PREDICT_SLACK * L->tol;
    for (i = 0; i < cf->nlmi; i++) {
        pcbf_lmi_state *s = &L->s[i];
        double p, q, best, second;
        int slot, prev_differs, had_prev;
        if (!cf->lmi_pred[i]) continue;
        s->pred_slot = -1;
        if (!s->has_final) continue;
        had_prev = s->has_prev;
        prev_differs = had_prev && s->prev_id != s->final_id;
        {
            double pp = s->prev_p, pq = s->prev_q;
            s->has_prev = 1;
            s->prev_id = s->final_id;
            s->prev_p = s->final_p;
            s->prev_q = s->final_q;
            if (s->n_slot_pq == 0 || s->final_lam > slackmax) continue;
            p = s->final_p;
            q = s->final_q;
            if (prev_differs) {
                double a = 2.0 * p, b = 2.0 * q, c = 2.0 * pp, d = 2.0 * pq;
                double re = a * c + b * d, im = b * c - a * d;
                double x = a * re - b * im, y = a * im + b * re;
                double n = pcbf_hypot(x, y);
                if (n > 0.0) {
                    p = 0.5 * (x / n);
                    q = 0.5 * (y / n);
                }
            }
        }
        slot = 0;
        best = second = -2.0;
        for (j = 0; j < s->n_slot_pq; j++) {
            double dot = s->slot_p[j] * p + s->slot_q[j] * q;
            if (dot > best) {
                slot = j;
                second = best;
                best = dot;
            } else if (dot > second) {
                second = dot;
            }
        }
        if (4.0 * second > PCBF_MERGE_COS) continue;
        s->slot_p[slot] = p;
        s->slot_q[slot] = q;
        s->pred_slot = slot;
        s->pred_p = p;
        s->pred_q = q;
        {
            int row = cf->lmi_row0[i] + cf->lmi_r[i] + slot;
            double *z = &L->Z[row * cf->lmi_c + cf->lmi_off[i]];
            z[0] = 0.5 - p;
            z[1] = -q;
            z[2] = -q;
            z[3] = 0.5 + p;
        }
    }
}

/* LmiRows.fill: eigen-cuts of each R, kept cuts re-evaluated, predicted cuts. */
static void lmi_fill(pcbf_lmi *L) {
    const pcbf_cfg *cf = L->c;
    int i, j, a, b;
    for (i = 0; i < cf->nlmi; i++) {
        pcbf_lmi_state *s = &L->s[i];
        int r = cf->lmi_r[i], o = cf->lmi_off[i], row0 = cf->lmi_row0[i];
        if (r == 2) {
            double lo, hi, p, q, *z0 = &L->Z[row0 * cf->lmi_c + o];
            double *z1 = z0 + cf->lmi_c;
            pcbf_proj2(L->Rv[o], L->Rv[o + 1], L->Rv[o + 3], &lo, &hi, &p, &q);
            s->eig[0] = lo;
            s->eig[1] = hi;
            z0[0] = 0.5 - p; z0[1] = -q; z0[2] = -q; z0[3] = 0.5 + p;
            z1[0] = 0.5 + p; z1[1] = q;  z1[2] = q;  z1[3] = 0.5 - p;
        } else {
            pcbf_sym_eig(r, &L->Rv[o], s->eig, L->V, L->work);
            for (j = 0; j < r; j++)
                for (a = 0; a < r; a++)
                    for (b = 0; b < r; b++)
                        L->Z[(row0 + j) * cf->lmi_c + o + a * r + b] =
                            L->V[a * r + j] * L->V[b * r + j];
        }
        s->used = 0;
        s->lam_valid = 0;
    }
    lmi_predict(L);
    np_matmul(cf->lmi_rows, cf->lmi_c, cf->nkd, L->Z, cf->lmi_c, 1, L->DR, cf->nkd, 1,
              L->Ak, cf->nz, 1);
    np_matmul(cf->lmi_rows, cf->lmi_c, 1, L->Z, cf->lmi_c, 1, L->rhs, 1, 1, L->lo, 1, 1);
    if (L->n_free)
        for (i = 0; i < cf->lmi_rows; i++) L->lo[i] += L->pen[i];
}

/* vec(Rdot(kdot) + gamma_R R) = dR/dk kdot - rhs (eq. 25) into Mv. */
static void lmi_rates(pcbf_lmi *L, const double *kdot) {
    const pcbf_cfg *cf = L->c;
    int c;
    np_matmul(cf->lmi_c, cf->nkd, 1, L->DR, cf->nkd, 1, kdot, 1, 1, L->Mv, 1, 1);
    for (c = 0; c < cf->lmi_c; c++) L->Mv[c] -= L->rhs[c];
}

static double lmi_lam_min(pcbf_lmi *L, int i) {
    const pcbf_cfg *cf = L->c;
    int r = cf->lmi_r[i], o = cf->lmi_off[i];
    if (r == 2) return pcbf_lam_min2(L->Mv[o], L->Mv[o + 1], L->Mv[o + 3]);
    pcbf_sym_eig(r, &L->Mv[o], L->wM, L->VM, L->work);
    return L->wM[0];
}

/* A refinement slot: a free one, else the kept cut slackest at the current M. */
static int lmi_slot(pcbf_lmi *L, int i) {
    const pcbf_cfg *cf = L->c;
    pcbf_lmi_state *s = &L->s[i];
    int r = cf->lmi_r[i], o = cf->lmi_off[i], rr = r * r, first = cf->lmi_row0[i] + r, j, best = 0;
    if (s->filled < cf->lmi_nref[i]) {
        L->n_free--;
        return s->filled++;
    }
    np_matmul(cf->lmi_nref[i], rr, 1, &L->Z[first * cf->lmi_c + o], cf->lmi_c, 1, &L->Mv[o], 1,
              1, L->slack, 1, 1);
    for (j = 1; j < cf->lmi_nref[i]; j++)
        if (L->slack[j] > L->slack[best]) best = j;
    return best;
}

static int lmi_predict_slot(pcbf_lmi *L, int i, double p, double q) {
    pcbf_lmi_state *s = &L->s[i];
    int ps = s->pred_slot, slot;
    if (ps >= 0 && 4.0 * (p * s->pred_p + q * s->pred_q) > PCBF_MERGE_COS) {
        s->pred_slot = -1;
        s->slot_p[ps] = p;
        s->slot_q[ps] = q;
        return ps;
    }
    slot = lmi_slot(L, i);
    if (slot == ps) s->pred_slot = -1;
    if (slot < s->n_slot_pq) {
        s->slot_p[slot] = p;
        s->slot_q[slot] = q;
    } else {
        s->slot_p[s->n_slot_pq] = p;
        s->slot_q[s->n_slot_pq] = q;
        s->n_slot_pq++;
    }
    return slot;
}

/* Cuts of the eigenvectors of M with eigenvalue < -tol (r > 2; lmi_lam_min left them in
 * wM, VM). */
static void lmi_add_cuts(pcbf_lmi *L, int i) {
    const pcbf_cfg *cf = L->c;
    pcbf_lmi_state *s = &L->s[i];
    int r = cf->lmi_r[i], o = cf->lmi_off[i], first = cf->lmi_row0[i] + r, last = r == 2 ? 0 : r - 1;
    int j, a, b;
    for (j = 0; j < r; j++) {
        int row;
        double *z;
        if (L->wM[j] >= -L->tol || s->used >= cf->lmi_nref[i] || j > last) return;
        row = first + lmi_slot(L, i);
        z = &L->Z[row * cf->lmi_c];
        for (a = 0; a < r; a++)
            for (b = 0; b < r; b++) z[o + a * r + b] = L->VM[a * r + j] * L->VM[b * r + j];
        L->lo[row] = np_dot(cf->lmi_c, z, 1, L->rhs, 1);
        lmi_row_A(L, row);
        L->pen[row] = 0.0;
        s->used++;
    }
}

/* LmiRows.refine: a cut of lambda_min(Rdot(kdot*) + gamma_R R) where it is < -tol. */
static int lmi_refine(pcbf_lmi *L, const double *kdot) {
    const pcbf_cfg *cf = L->c;
    int i, l, changed = 0;
    lmi_rates(L, kdot);
    for (i = 0; i < cf->nlmi; i++) {
        pcbf_lmi_state *s = &L->s[i];
        int r = cf->lmi_r[i], o = cf->lmi_off[i], slot, row;
        double lam, p = 0.0, q = 0.0;
        if (s->used >= cf->lmi_nref[i]) continue;
        if (r == 2) {
            double hi;
            pcbf_proj2(L->Mv[o], L->Mv[o + 1], L->Mv[o + 3], &lam, &hi, &p, &q);
            if (cf->lmi_pred[i]) {
                s->has_final = 1;
                s->final_id++;
                s->final_p = p;
                s->final_q = q;
                s->final_lam = lam;
            }
        } else {
            lam = lmi_lam_min(L, i);
        }
        s->lam_valid = 1;
        for (l = 0; l < cf->nkd; l++) s->lam_at_kd[l] = kdot[l];
        s->lam_at = lam;
        if (lam >= -L->tol) continue;
        changed = 1;
        if (r != 2) {
            lmi_add_cuts(L, i);
            continue;
        }
        slot = cf->lmi_pred[i] ? lmi_predict_slot(L, i, p, q) : lmi_slot(L, i);
        row = cf->lmi_row0[i] + r + slot;
        {
            double xx = 0.5 - p, xy = -q, yy = 0.5 + p;
            double *z = &L->Z[row * cf->lmi_c + o];
            z[0] = xx; z[1] = xy; z[2] = xy; z[3] = yy;
            L->lo[row] = xx * L->rhs[o] + xy * L->rhs[o + 1] + xy * L->rhs[o + 2] +
                         yy * L->rhs[o + 3];
        }
        lmi_row_A(L, row);
        L->pen[row] = 0.0;
        s->used++;
    }
    return changed;
}

/* LmiRows.report: eigenvalues of R, lambda_min(Rdot + gamma_R R) at kdot, cuts added. */
static void lmi_report(pcbf_lmi *L, double *out, const double *kdot) {
    const pcbf_cfg *cf = L->c;
    int i, j, l, k = 0, rates = 0;
    for (i = 0; i < cf->nlmi; i++) {
        pcbf_lmi_state *s = &L->s[i];
        double lam = s->lam_at;
        int same = s->lam_valid;
        for (j = 0; j < cf->lmi_r[i]; j++) out[k++] = s->eig[j];
        for (l = 0; l < cf->nkd && same; l++)
            if (s->lam_at_kd[l] != kdot[l]) same = 0;
        if (!same) {
            if (!rates) {
                lmi_rates(L, kdot);
                rates = 1;
            }
            lam = lmi_lam_min(L, i);
        }
        out[k++] = lam;
        out[k++] = (double)s->used;
    }
}

