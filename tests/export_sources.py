"""Sources the C-export tests write to disk: a C program feeding the exported step bad input,
a harness of the exported BLAS, and user models the export refuses or replays."""

from __future__ import annotations

import textwrap

CHECK_C = textwrap.dedent("""\
    /* Bad input to the exported step: refused with its status, k, t and the warm start
     * unchanged (the next step equals a filter's that never saw the bad calls). */
    #include <math.h>
    #include <stdio.h>
    #include <string.h>
    #include "pcbf_filter.h"

    int main(void) {
        pcbf_filter *a = pcbf_filter_init(NULL), *b = pcbf_filter_init(NULL);
        pcbf_filter_output oa, ob;
        double x[PCBF_FILTER_NX] = {0}, u[PCBF_FILTER_NU] = {0}, k0[PCBF_FILTER_NK],
               k1[PCBF_FILTER_NK], bad[PCBF_FILTER_NX];
        int i, fails = 0;
        for (i = 0; i < PCBF_FILTER_NU; i++) u[i] = 0.5;
        for (i = 0; i < 100; i++) {
            pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, i * 0.01, NULL, 0, &oa);
            pcbf_filter_step(b, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, i * 0.01, NULL, 0, &ob);
            pcbf_filter_predicted_state(a, x);
        }
        pcbf_filter_k(a, k0);
        memcpy(bad, x, sizeof bad);
        bad[0] = NAN;
    #define REFUSED(call) do { int c_ = (call); if (c_ != PCBF_FILTER_E_ARGUMENT) { \\
            printf("accepted: %s -> %d\\n", #call, c_); fails++; } } while (0)
        REFUSED(pcbf_filter_step(a, bad, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 1.0, NULL, 0, &oa));
        bad[0] = INFINITY;
        REFUSED(pcbf_filter_step(a, bad, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 1.0, NULL, 0, &oa));
        u[0] = NAN;
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 1.0, NULL, 0, &oa));
        u[0] = 0.5;
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX - 1, u, PCBF_FILTER_NU, 1.0, NULL, 0, &oa));
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU + 1, 1.0, NULL, 0, &oa));
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 1.0, x, 1, &oa));
        REFUSED(pcbf_filter_step(a, NULL, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 1.0, NULL, 0, &oa));
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, NAN, NULL, 0, &oa));
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 0.5, NULL, 0, &oa));
        pcbf_filter_k(a, k1);
        if (memcmp(k0, k1, sizeof k0) != 0) { printf("k changed\\n"); fails++; }
        for (i = 100; i < 200; i++) { /* the continuations agree bit for bit */
            pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, i * 0.01, NULL, 0, &oa);
            pcbf_filter_step(b, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, i * 0.01, NULL, 0, &ob);
            if (memcmp(oa.u, ob.u, sizeof oa.u) != 0 || memcmp(oa.k, ob.k, sizeof oa.k) != 0) {
                printf("step %d differs\\n", i);
                fails++;
                break;
            }
            pcbf_filter_predicted_state(a, x);
        }
        pcbf_filter_free(a);
        pcbf_filter_free(b);
        printf("%d failures\\n", fails);
        return fails != 0;
    }
    """)


HARNESS_C = textwrap.dedent("""\
    #include "pcbf.h"
    #include "linalg.c"
    #include "export/blas.c"
    void t_use(void) {
        pcbf_dgemm = (pcbf_dgemm_t)pcbf_ob_dgemm;
        pcbf_dgemv = (pcbf_dgemv_t)pcbf_ob_dgemv;
        pcbf_ddot = (pcbf_ddot_t)pcbf_ob_ddot;
    }
    void t_matmul(int m, int n, int p, const double *A, int ars, int acs, const double *B,
                  int brs, int bcs, double *O, int ors, int ocs) {
        (void)pcbf_hypot;
        np_matmul(m, n, p, A, ars, acs, B, brs, bcs, O, ors, ocs);
    }
    """)


JUMPING = textwrap.dedent("""\
    \"\"\"k must stay within 0.3 of a target that jumps to 1 and back, and within 0.3 of 0.\"\"\"
    from pcbf_rt import Model
    from pcbf_rt.signals import PiecewiseConstant


    def jumping(home: bool = True) -> Model:
        \"\"\"tests/test_guard.py's jumping target as a config's model.\"\"\"
        c = PiecewiseConstant((0.0, 0.5, 1.0), (0.0, 1.0, 0.0))
        m = Model("jump", mu=0.1, alpha=1.0, alpha_rho=2.0)
        x = m.state("x")
        u = m.input("u", lo=-1.0, hi=1.0)
        k = m.param("k", init=0.0)
        m.dynamics(u)
        m.barrier("free", 10.0 - x[0] ** 2)
        m.rho("near_target", 0.09 - (k[0] - c.expr(m.t)) ** 2)
        if home:
            m.rho("near_home", 0.09 - k[0] ** 2)
        return m
    """)


USER_MODELS = textwrap.dedent("""\
    \"\"\"Models the export refuses: Python callables, and references CasADi cannot trace.\"\"\"
    import dataclasses

    import numpy as np

    from pcbf_rt import InputPolytope, Problem, SmoothPiece
    from pcbf_rt.models.registry import builtin


    def callables() -> Problem:
        \"\"\"A robot on a leash of length 1 around k, as Python callables.\"\"\"
        piece = SmoothPiece("leash", value=lambda x, k, t: 1.0 - (x - k) @ (x - k),
                            grad_x=lambda x, k, t: -2.0 * (x - k),
                            grad_k=lambda x, k, t: 2.0 * (x - k))
        return Problem(f=lambda x: np.zeros(2), g=lambda x: np.eye(2), n_x=2,
                       inputs=InputPolytope.box(-1.0, 1.0, m=2), params=2, barrier=[piece])


    def _float_of_x(p, s):
        return lambda t, x: 2.0 * (3.0 - float(x[1]))  # float() of a CasADi symbol is nan


    def _branch_on_t(p, s):
        return lambda t: 1.0 if t < 5.0 else -1.0  # Python control flow on t


    float_of_x = dataclasses.replace(builtin()["acc"], reference=_float_of_x)
    branch_on_t = dataclasses.replace(builtin()["acc"], reference=_branch_on_t)
    """)

