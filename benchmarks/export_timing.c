/* Times nspi_controller_step of an exported controller at its start state (benchmarks/bench_export.py).
 * Usage: export_timing REPEAT; prints the median and 95th percentile in ms and the last stats. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "nspi_controller.h"

static double now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static int compare(const void *a, const void *b) {
    double d = *(const double *)a - *(const double *)b;
    return (d > 0) - (d < 0);
}

int main(int argc, char **argv) {
    int repeat = argc > 1 ? atoi(argv[1]) : 100, i;
    double u[NSPI_NU], *times = (double *)malloc(sizeof(double) * repeat);
    nspi_options opt;
    nspi_stats st;
    nspi_controller *c;
    nspi_options_default(&opt);
    c = nspi_controller_new(&opt);
    if (!c || !times) return 1;
    if (nspi_controller_step(c, 0.0, nspi_x0, u) != NSPI_OK) return 2; /* warm-up */
    for (i = 0; i < repeat; ++i) {
        double t0 = now_ms();
        if (nspi_controller_step(c, 0.0, nspi_x0, u) != NSPI_OK) return 3;
        times[i] = now_ms() - t0;
    }
    qsort(times, repeat, sizeof(double), compare);
    nspi_controller_stats(c, &st);
    printf("%.9g %.9g %d %.9g\n", times[repeat / 2], times[(int)(0.95 * (repeat - 1))], st.iterations, st.ess);
    nspi_controller_free(c);
    free(times);
    return 0;
}
