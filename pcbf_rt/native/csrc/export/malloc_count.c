/* A malloc counter for `make replay_counted` (linked with -Wl,--wrap=malloc,...): every
 * malloc, calloc and realloc of the filter, the model and DAQP goes through these, so the
 * replay can report how many happened after pcbf_filter_init returned (none, by design). */
#include <stddef.h>

void *__real_malloc(size_t size);
void *__real_calloc(size_t n, size_t size);
void *__real_realloc(void *p, size_t size);
void *__wrap_malloc(size_t size);
void *__wrap_calloc(size_t n, size_t size);
void *__wrap_realloc(void *p, size_t size);
long pcbf_malloc_calls(void);

static long pcbf_calls = 0;

void *__wrap_malloc(size_t size) {
    pcbf_calls++;
    return __real_malloc(size);
}

void *__wrap_calloc(size_t n, size_t size) {
    pcbf_calls++;
    return __real_calloc(n, size);
}

void *__wrap_realloc(void *p, size_t size) {
    pcbf_calls++;
    return __real_realloc(p, size);
}

long pcbf_malloc_calls(void) { return pcbf_calls; }
