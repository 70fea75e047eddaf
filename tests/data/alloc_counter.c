/* LD_PRELOAD shim for tests/test_export.py: counts malloc/calloc/realloc/free calls and the bytes
 * outstanding while counting is on (this thread only), and calls an exported controller's
 * functions with counting on, so nothing else (Python, ctypes) is counted. */
#define _GNU_SOURCE
#include <malloc.h>
#include <stddef.h>

extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);
extern void __libc_free(void *);

static __thread int counting;
static long n_alloc, n_free, bytes;

void *malloc(size_t n) {
    void *p = __libc_malloc(n);
    if (counting && p) { ++n_alloc; bytes += (long)malloc_usable_size(p); }
    return p;
}
void *calloc(size_t n, size_t m) {
    void *p = __libc_calloc(n, m);
    if (counting && p) { ++n_alloc; bytes += (long)malloc_usable_size(p); }
    return p;
}
void *realloc(void *q, size_t n) {
    long before = (counting && q) ? (long)malloc_usable_size(q) : 0;
    void *p = __libc_realloc(q, n);
    if (counting) { ++n_alloc; bytes += (p ? (long)malloc_usable_size(p) : 0) - before; }
    return p;
}
void free(void *p) {
    if (counting && p) { ++n_free; bytes -= (long)malloc_usable_size(p); }
    __libc_free(p);
}

void counter_read(long *out) { out[0] = n_alloc; out[1] = n_free; out[2] = bytes; }

typedef void *(*new_fn)(const void *);
typedef int (*step_fn)(void *, double, const double *, double *);
typedef void (*free_fn)(void *);

void *counted_new(new_fn f, const void *opt) { void *c; counting = 1; c = f(opt); counting = 0; return c; }
int counted_step(step_fn f, void *c, double t, const double *x, double *u) {
    int s; counting = 1; s = f(c, t, x, u); counting = 0; return s;
}
void counted_free(free_fn f, void *c) { counting = 1; f(c); counting = 0; }
