/* The native step's runtime: shared declarations.
 *
 * The runtime is generic: one build serves every model. A filter's layout (its dimensions,
 * the QP's row blocks, the checked rows, its LMIs) arrives at init as an int array
 * (pcbf_cfg, filled from pcbf_rt/native/engine.py), and the model's three evaluation
 * functions (rows, next, cut), which CasADi generates per model into a small shared object,
 * as function pointers. Every runtime function is static except the entry points of step.c
 * and state.c.
 *
 * DAQP is reached in one of two ways:
 *  - linked into a Python process: the C functions that the installed `daqp` extension
 *    module exports, handed over as function pointers at init; the structs below mirror DAQP
 *    0.11.0's api.h / types.h (the Python side only enables this for that version and the
 *    init validates the layout as pcbf_rt/backends/daqp_c.py does);
 *  - exported (PCBF_STANDALONE): DAQP's own headers and sources, linked directly.
 */
#ifndef PCBF_H
#define PCBF_H

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define PCBF_EXPORT __attribute__((visibility("default")))
#define PCBF_INF INFINITY

typedef long long int pcbf_casadi_int;
typedef int (*pcbf_casadi_fn)(const double **, double **, pcbf_casadi_int *, double *, int);
typedef int (*pcbf_casadi_work_fn)(pcbf_casadi_int *, pcbf_casadi_int *, pcbf_casadi_int *,
                                   pcbf_casadi_int *);

/* A filter's layout (the header of the int array passed to init, in this order). */
typedef struct {
    int nx, nu, nk, nkd, nw, nz, ns, nmain, nrows, nin, off_s, off_z;
    int row_model, row_lmi, row_cuts, row_extra, ng;
    int nchecked, npool;
    int nlmi, lmi_c, lmi_rows, lmi_rmax, lmi_nref_max;
    int nbig, big_rmax, np, off_x, off_uref, off_w;
    /* arrays following the header: checked[nchecked]; lmi_r, lmi_nref, lmi_row0, lmi_off,
     * lmi_pred [nlmi each]; big_g, big_r, big_off [nbig each]; affine [ns] */
    const int *checked, *lmi_r, *lmi_nref, *lmi_row0, *lmi_off, *lmi_pred, *big_g, *big_r,
        *big_off, *affine;
} pcbf_cfg;
#define PCBF_CFG_HEADER 30

#ifdef PCBF_STANDALONE
#include "api.h"
#include "constants.h"
typedef DAQPProblem pcbf_daqp_problem;
typedef DAQPSettings pcbf_daqp_settings;
typedef DAQPResult pcbf_daqp_result;
typedef DAQPWorkspace pcbf_daqp_workspace;
#else
typedef struct {
    int n, m, ms;
    double *H, *f, *A, *bupper, *blower;
    int *sense, *break_points;
    int nh, problem_type;
} pcbf_daqp_problem;

typedef struct {
    double primal_tol, dual_tol, zero_tol, pivot_tol, progress_tol;
    int cycle_tol, iter_limit;
    double fval_bound, eps_prox, eta_prox, rho_soft, rel_subopt, abs_subopt, sing_tol,
        refactor_tol, time_limit, w_soft;
    int eq_reduction, presolve;
} pcbf_daqp_settings;

typedef struct {
    double *x, *lam;
    double fval, soft_slack;
    int exitflag, iter, nodes;
    double solve_time, setup_time;
} pcbf_daqp_result;

typedef struct {
    pcbf_daqp_problem *qp;
    int n, m, ms;
    double *M, *dupper, *dlower, *Rinv, *v;
    int *sense;
    double *scaling, *RinvD, *x, *xold, *lam, *lam_star, *u;
    double fval;
    double *L, *D, *xldl, *zldl;
    int reuse_ind;
    int *WS;
    int n_active, iterations, sing_ind;
    int *prox_mask;
    int n_prox;
    double soft_slack;
    pcbf_daqp_settings *settings;
    void *bnb;
    int outer_iter;
    void *hierarchy, *avi, *eq, *timer;
    double *Mu, *rho_ls, *rho_us, *w_ls, *w_us;
    int state;
} pcbf_daqp_workspace;
#endif

/* DAQP's entry points the step uses (function pointers when linked into Python). */
typedef struct {
    int (*update_ldp)(int, pcbf_daqp_workspace *, pcbf_daqp_problem *);
    void (*solve)(pcbf_daqp_result *, pcbf_daqp_workspace *);
    int (*first_violating)(double *, double *, double *, double *, int, int, int, double);
    int (*setup_main)(pcbf_daqp_problem *, pcbf_daqp_workspace *, double *, int);
    void (*allocate_settings)(pcbf_daqp_workspace *);
    void (*default_settings)(pcbf_daqp_settings *);
    void (*free_workspace)(pcbf_daqp_workspace *);
    void (*free_ldp)(pcbf_daqp_workspace *);
} pcbf_daqp_api;

#define PCBF_DAQP_UPDATE (2 | 4 | 8 | 16) /* M, v, d, sense (constants.h) */

/* QP status codes (pcbf_rt.backends.base.QpStatus, in this order). */
enum { QP_SOLVED = 0, QP_INFEASIBLE, QP_MAX_ITER, QP_TIME_LIMIT, QP_ERROR };

/* Why a solve failed (the Python side writes the text). */
enum { ERR_NONE = 0, ERR_STATUS, ERR_NONFINITE, ERR_ROW, ERR_SETUP };

/* Step outcomes returned to Python. */
enum {
    STEP_DONE = 0, STEP_BAD_NUMBERS = 1, STEP_UNSAFE_RAISE = 2, STEP_FALLBACK = 3,
    STEP_BAD_INPUT = 4, /* x, u_ref or w not finite: nothing done, Python names it */
    STEP_FLAGGED = 5    /* Python's entry only: done, and OUT_FLAG is set (the record needs
                           more words than the common case) */
};

/* Layout of the results array written by every step (read by pcbf_rt/native/engine.py). */
enum {
    OUT_QP_STATUS = 0, OUT_ITERATIONS, OUT_SOLVES, OUT_SOLVE_TIME, OUT_GUARD_SCALE,
    OUT_K_OK, OUT_SAFE, OUT_MARGIN, OUT_ROUNDS, OUT_MISSED, OUT_ERR_KIND, OUT_ERR_ROW,
    OUT_ERR_VALUE, OUT_ERR_FLAG, OUT_SHORT_ROW, OUT_SHORT_VALUE, OUT_COLD_RETRIES,
    OUT_STEP_NS, OUT_H, OUT_FLAG, OUT_SIZE
};

#endif /* PCBF_H */
