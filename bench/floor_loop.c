/* The machine's floor for a periodic loop: sleep to absolute deadlines t0 + k T (CLOCK_MONOTONIC,
 * clock_nanosleep TIMER_ABSTIME), nothing else, and record each wake-up's lateness.
 *
 *   floor_loop PERIOD_S DURATION_S OUT_FILE
 *
 * OUT_FILE receives the lateness of every tick (s) as native float64; the last value written is the
 * process CPU time (s) over the loop. Late ticks run back to back, as in the nodes' loops. */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: floor_loop PERIOD_S DURATION_S OUT_FILE\n");
        return 2;
    }
    double period = atof(argv[1]), duration = atof(argv[2]);
    long n = (long)(duration / period);
    if (period <= 0 || n < 1) {
        fprintf(stderr, "floor_loop: bad period or duration\n");
        return 2;
    }
    double *lat = malloc((size_t)n * sizeof(double));
    FILE *out = fopen(argv[3], "wb");
    if (!lat || !out) {
        perror("floor_loop");
        return 1;
    }
    double t0 = now() + period;
    clock_t c0 = clock();
    for (long k = 0; k < n; k++) {
        double d = t0 + (double)k * period;
        struct timespec ts = {(time_t)d, (long)((d - (double)(time_t)d) * 1e9)};
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL);
        lat[k] = now() - d;
    }
    double cpu = (double)(clock() - c0) / CLOCKS_PER_SEC;
    fwrite(lat, sizeof(double), (size_t)n, out);
    fwrite(&cpu, sizeof(double), 1, out);
    fclose(out);
    free(lat);
    return 0;
}
