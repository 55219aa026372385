/* DAQP workspaces allocated once, at init (exported filters only).
 *
 * The runtime (csrc/solve.c) sets DAQP up again after a failed solve, on reset and for every
 * cold solve of the slack relaxation, as the Python backend does: it frees the workspace and
 * calls setup_daqp_main, which allocates. An exported filter allocates nothing after init, so
 * the runtime's DAQP table points at the functions below: the first setup of a workspace is
 * DAQP's own (it allocates); a later one reuses that memory, returns the workspace to the
 * state a fresh setup leaves (no working set, zero iterate, default settings) and forms the
 * LDP again from the current data with the masks setup_daqp_ldp uses, so the solve that
 * follows is the one a fresh workspace would make. The "frees" the runtime calls in between
 * keep the memory; pcbf_ws_release frees it when the filter is freed.
 */

#define PCBF_WS_MAX 16 /* workspaces alive at once (two per filter) */

typedef struct {
    uintptr_t owner;      /* the address of the runtime's workspace struct (stable) */
    DAQPWorkspace kept;   /* its fields after the first setup: the allocated memory */
    int allocated;
} pcbf_ws_entry;

static pcbf_ws_entry pcbf_ws_table[PCBF_WS_MAX];

static pcbf_ws_entry *pcbf_ws_find(uintptr_t owner) {
    int i;
    for (i = 0; i < PCBF_WS_MAX; i++)
        if (pcbf_ws_table[i].owner == owner) return &pcbf_ws_table[i];
    return NULL;
}

static pcbf_ws_entry *pcbf_ws_add(DAQPWorkspace *work) {
    int i;
    pcbf_ws_entry *e = pcbf_ws_find((uintptr_t)work);
    if (e) return e;
    for (i = 0; i < PCBF_WS_MAX; i++)
        if (!pcbf_ws_table[i].owner) {
            pcbf_ws_table[i].owner = (uintptr_t)work;
            pcbf_ws_table[i].allocated = 0;
            return &pcbf_ws_table[i];
        }
    return NULL;
}

/* allocate_daqp_settings: the kept settings, back to DAQP's defaults. */
static void pcbf_ws_allocate_settings(DAQPWorkspace *work) {
    pcbf_ws_entry *e = pcbf_ws_find((uintptr_t)work);
    if (e && e->allocated) {
        work->settings = e->kept.settings;
        daqp_default_settings(work->settings);
        return;
    }
    allocate_daqp_settings(work);
}

/* setup_daqp_main: DAQP's the first time, then the same LDP formed on the kept memory. */
static int pcbf_ws_setup(DAQPProblem *qp, DAQPWorkspace *work, c_float *setup_time,
                         int init_mask) {
    pcbf_ws_entry *e = pcbf_ws_add(work);
    DAQPSettings *settings = work->settings;
    int i, mask, flag;
    if (!e) return -100;
    if (!e->allocated) {
        flag = setup_daqp_main(qp, work, setup_time, init_mask);
        if (flag >= 0) {
            e->kept = *work;
            e->allocated = 1;
        }
        return flag;
    }
    if (setup_time) *setup_time = 0.0;
    *work = e->kept;
    work->settings = settings;
    /* allocate_daqp_workspace's initial state */
    for (i = 0; i < work->n; i++) {
        work->u[i] = 0.0;
        work->prox_mask[i] = 0;
    }
    work->x = work->u;
    work->n_prox = 0;
    work->state = 0;
    work->soft_slack = 0;
    work->outer_iter = 1;
    work->timer = NULL;
    reset_daqp_workspace(work);
    /* setup_daqp_ldp's update */
    mask = init_mask | DAQP_UPDATE_M | DAQP_UPDATE_d | DAQP_UPDATE_sense;
    if (qp->H != NULL) mask |= DAQP_UPDATE_Rinv;
    if (qp->f != NULL) mask |= DAQP_UPDATE_v;
    flag = daqp_update_ldp(mask, work, qp);
    return flag < 0 ? flag : 1;
}

/* free_daqp_workspace / free_daqp_ldp while the filter lives: keep the memory (DAQP's own
 * frees for a workspace that never set up here). */
static void pcbf_ws_free_workspace(DAQPWorkspace *work) {
    pcbf_ws_entry *e = pcbf_ws_find((uintptr_t)work);
    if (!e || !e->allocated) free_daqp_workspace(work);
}

static void pcbf_ws_free_ldp(DAQPWorkspace *work) {
    pcbf_ws_entry *e = pcbf_ws_find((uintptr_t)work);
    if (!e || !e->allocated) free_daqp_ldp(work);
}

/* Free the memory of the workspace whose struct was at `owner` for good, once the runtime
 * has let it go (when the filter is freed; the struct itself may be gone by then). */
static void pcbf_ws_release(uintptr_t owner) {
    pcbf_ws_entry *e = pcbf_ws_find(owner);
    if (!e) return;
    if (e->allocated) {
        free_daqp_workspace(&e->kept);
        free_daqp_ldp(&e->kept);
    }
    e->owner = 0;
    e->allocated = 0;
}

/* The runtime's DAQP table on these functions. */
static void pcbf_ws_api(pcbf_daqp_api *api) {
    api->update_ldp = daqp_update_ldp;
    api->solve = daqp_solve;
    api->first_violating = daqp_first_violating;
    api->setup_main = pcbf_ws_setup;
    api->allocate_settings = pcbf_ws_allocate_settings;
    api->default_settings = daqp_default_settings;
    api->free_workspace = pcbf_ws_free_workspace;
    api->free_ldp = pcbf_ws_free_ldp;
}
