/* replay: the exported scenario in closed loop, its trajectory as CSV on stdout.
 *
 * The same run as `pcbf-rt replay` (pcbf_rt/stepper.py's simulate): every dt the filter is
 * called once at t = i dt with the scenario's reference input and measured inputs, and the
 * plant advances by the model's own RK4 step under the safe input (the filter's prediction);
 * one row per sample, including the final one, with the columns of trajectory.csv
 * (docs/cli.md) in its order. Numbers are written in shortest round-trip form ("nan" where
 * the final sample has none); solve_us is the wall time of the solves and differs from run
 * to run.
 *
 * Usage: replay [STEPS]   (STEPS: stop after that many steps, without the final row)
 * Exit code 0, or 1 (with one line on stderr, and no row for that step) if a step is refused. At the end one line on
 * stderr gives the wall time of pcbf_filter_step calls (median, 99th percentile, largest).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "pcbf_filter.h"
#include "scenario.h"

static char out_buffer[1 << 16]; /* stdout's buffer: printing allocates nothing */
static double step_us[PCBF_SCENARIO_STEPS > 0 ? PCBF_SCENARIO_STEPS : 1]; /* per step [µs] */

static double seconds(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Heapsort of v[0..n) in place (the C library's qsort may allocate). */
static void sort(double *v, long n) {
    long start = n / 2, end = n, root, child;
    double tmp;
    while (end > 1) {
        if (start > 0) {
            start--;
        } else {
            end--;
            tmp = v[end];
            v[end] = v[0];
            v[0] = tmp;
        }
        for (root = start; (child = 2 * root + 1) < end; root = child) {
            if (child + 1 < end && v[child] < v[child + 1]) child++;
            if (!(v[root] < v[child])) break;
            tmp = v[root];
            v[root] = v[child];
            v[child] = tmp;
        }
    }
}

/* The step times' median, 99th percentile and largest on stderr (sorted after the run). */
static void put_step_times(long n) {
    if (n <= 0) return;
    sort(step_us, n);
    fprintf(stderr, "replay: %ld steps; pcbf_filter_step p50 %.3f us, p99 %.3f us, max %.3f us\n",
            n, step_us[(n - 1) / 2], step_us[(long)(0.99 * (double)(n - 1))], step_us[n - 1]);
}

/* v as Python's repr writes it: the fewest digits that read back as v, positional for
 * exponents in [-4, 16), scientific otherwise; "nan", "inf", "-inf". */
static void put_num_to(FILE *out, double v) {
    char buf[48];
    int p, e;
    if (v != v) {
        fputs("nan", out);
        return;
    }
    if (isinf(v)) {
        fputs(v > 0 ? "inf" : "-inf", out);
        return;
    }
    for (p = 1; p < 17; p++) {
        snprintf(buf, sizeof buf, "%.*e", p - 1, v);
        if (strtod(buf, NULL) == v) break;
    }
    if (p == 17) snprintf(buf, sizeof buf, "%.16e", v);
    e = atoi(strchr(buf, 'e') + 1);
    if (e >= -4 && e < 16) {
        snprintf(buf, sizeof buf, "%.*f", p - 1 - e > 0 ? p - 1 - e : 0, v);
        if (!strchr(buf, '.')) strcat(buf, ".0");
    }
    fputs(buf, out);
}

static void put_num(double v) { put_num_to(stdout, v); }

static void put_nums(const double *v, int n) {
    int i;
    for (i = 0; i < n; i++) {
        putchar(',');
        put_num(v[i]);
    }
}

static void put_nans(int n) {
    int i;
    for (i = 0; i < n; i++) fputs(",nan", stdout);
}

/* A row's first columns: t, x, k (before the step), w and the recorded signals. */
static void put_sample(double t, const double *x, const double *k, const double *w,
                       const double *sig) {
    put_num(t);
    put_nums(x, PCBF_FILTER_NX);
    put_nums(k, PCBF_FILTER_NK);
    put_nums(w, PCBF_FILTER_NW);
    put_nums(sig, PCBF_SCENARIO_NSIGNALS);
}

#ifdef PCBF_COUNT_MALLOC
long pcbf_malloc_calls(void);
#endif

int main(int argc, char **argv) {
    double x[PCBF_FILTER_SLOTS(PCBF_FILTER_NX)], k[PCBF_FILTER_SLOTS(PCBF_FILTER_NK)];
    double u_ref[PCBF_FILTER_SLOTS(PCBF_FILTER_NU)], w[PCBF_FILTER_SLOTS(PCBF_FILTER_NW)];
    double sig[PCBF_FILTER_SLOTS(PCBF_SCENARIO_NSIGNALS)];
    double pieces[PCBF_FILTER_SLOTS(PCBF_FILTER_NPIECES)], rho[PCBF_FILTER_SLOTS(PCBF_FILTER_NRHO)];
    pcbf_filter_output out;
    pcbf_filter *f;
    long i, steps = PCBF_SCENARIO_STEPS, stop = PCBF_SCENARIO_STEPS, taken = 0;
    int error = 0, code = 0, j;
    double t0;
#ifdef PCBF_COUNT_MALLOC
    long after_init;
#endif
    setvbuf(stdout, out_buffer, _IOFBF, sizeof out_buffer);
    if (argc > 1) stop = atol(argv[1]);
    f = pcbf_filter_init(&error);
    if (!f) {
        fprintf(stderr, "replay: the filter did not set up (code %d)\n", error);
        return 1;
    }
#ifdef PCBF_COUNT_MALLOC
    after_init = pcbf_malloc_calls();
#endif
    for (j = 0; j < PCBF_FILTER_NX; j++) x[j] = pcbf_scenario_x0[j];
    puts(PCBF_SCENARIO_HEADER);
    for (i = 0; i <= steps && i <= stop; i++) {
        double t = (double)i * PCBF_FILTER_DT;
        pcbf_scenario_inputs(t, x, u_ref, w, sig);
        pcbf_filter_k(f, k);
        if (i == steps) { /* the final sample: no step, its values at the last k */
            double margin;
            put_sample(t, x, k, w, sig);
            pcbf_filter_values(f, x, k, t, w, pieces, rho, &margin);
            put_nans(2 * PCBF_FILTER_NU);
            put_nums(pieces, PCBF_FILTER_NPIECES);
            if (PCBF_SCENARIO_COMPOSITE) {
                double h = pieces[0];
                for (j = 1; j < PCBF_FILTER_NPIECES; j++) h = pieces[j] < h ? pieces[j] : h;
                put_nums(&h, 1);
            }
            put_nums(rho, PCBF_FILTER_NRHO);
            put_nans(PCBF_FILTER_NREPORTS);
            printf(",%d,,nan\n", margin >= -PCBF_SCENARIO_SAFE_TOL);
            break;
        }
        t0 = seconds();
        code = pcbf_filter_step(f, x, PCBF_FILTER_NX, u_ref, PCBF_FILTER_NU, t,
                                PCBF_FILTER_NW ? w : NULL, PCBF_FILTER_NW, &out);
        step_us[taken++] = 1e6 * (seconds() - t0);
        if (code < 0) { /* no row for a refused step */
            fflush(stdout);
            fputs("replay: the step at t = ", stderr);
            put_num_to(stderr, t);
            fprintf(stderr, " was refused: %s\n", pcbf_filter_status_name(code));
            break;
        }
        put_sample(t, x, k, w, sig);
        put_nums(u_ref, PCBF_FILTER_NU);
        put_nums(out.u, PCBF_FILTER_NU);
        put_nums(out.pieces, PCBF_FILTER_NPIECES);
        if (PCBF_SCENARIO_COMPOSITE) put_nums(&out.h, 1);
        put_nums(out.rho, PCBF_FILTER_NRHO);
        put_nums(out.reports, PCBF_FILTER_NREPORTS);
        printf(",%d,%s,", out.safe, pcbf_filter_status_name(out.status));
        put_num(out.solve_time * 1e6);
        putchar('\n');
        pcbf_filter_predicted_state(f, x);
    }
    fflush(stdout);
#ifdef PCBF_COUNT_MALLOC
    fprintf(stderr, "allocations after init: %ld\n", pcbf_malloc_calls() - after_init);
#endif
    put_step_times(taken);
    pcbf_filter_free(f);
    return code < 0 ? 1 : 0;
}
