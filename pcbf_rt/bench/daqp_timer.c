/* DAQP's update + solve timed inside C, for the benchmark's "DAQP alone" figure
 * (pcbf_rt/bench/daqp_alone.py). The functions are the ones the daqp extension exports,
 * handed over as pointers; nothing here knows DAQP's structs. */
#include <time.h>

#define BENCH_EXPORT __attribute__((visibility("default")))

typedef int (*bench_update_fn)(int, void *, void *);
typedef void (*bench_solve_fn)(void *, void *);

static double bench_ns(const struct timespec *a, const struct timespec *b) {
    return (double)(b->tv_sec - a->tv_sec) * 1e9 + (double)(b->tv_nsec - a->tv_nsec);
}

/* daqp_update_ldp(mask, work, qp), then daqp_solve(res, work) if the update succeeded:
 * the wall time of both [ns]; *flag gets the update's flag (< 0: no solve ran). */
BENCH_EXPORT double pcbfbenchprefix_timed_solve(void *update, void *solve, int mask,
                                                void *work, void *qp, void *res, int *flag) {
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    *flag = ((bench_update_fn)update)(mask, work, qp);
    if (*flag >= 0) ((bench_solve_fn)solve)(res, work);
    clock_gettime(CLOCK_MONOTONIC, &b);
    return bench_ns(&a, &b);
}

/* Two consecutive clock readings: the timer's own cost inside a figure [ns]. */
BENCH_EXPORT double pcbfbenchprefix_clock_pair(void) {
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    clock_gettime(CLOCK_MONOTONIC, &b);
    return bench_ns(&a, &b);
}

BENCH_EXPORT const char *pcbfbenchprefix_digest(void) { return PCBF_DIGEST; }
