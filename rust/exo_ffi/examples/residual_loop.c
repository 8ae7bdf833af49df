/*
 * A trained agent (or a classical preset) as a 1 kHz real-time controller, against the
 * simulated rig, through exo-env's C API.
 *
 *   residual_loop EXPORT_DIR|preset:NAME [SEED] [--sleep|--spin|--fast]
 *
 * Runs one episode: every millisecond of wall-clock time (clock_nanosleep to absolute
 * deadlines) it reads the rig, calls exo_controller_step and applies the command. It reports,
 * as one JSON line, the latency of each exo_controller_step call (its own clock_gettime pair),
 * the loop's jitter (how late each period starts against its deadline) and the episode's
 * force-tracking RMSE. --sleep (the default) waits for each deadline in clock_nanosleep;
 * --spin waits by polling the clock, as a loop that owns its core does; --fast does not wait
 * (the same episode, as fast as it runs).
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "exo.h"

static long long now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

static int by_value(const void *a, const void *b) {
    long long x = *(const long long *)a, y = *(const long long *)b;
    return (x > y) - (x < y);
}

/* The q-quantile of n sorted values. */
static long long quantile(const long long *sorted, size_t n, double q) {
    size_t i = (size_t)ceil(q * (double)n);
    return sorted[i == 0 ? 0 : (i > n ? n : i) - 1];
}

static int fail(const char *what) {
    fprintf(stderr, "%s: %s\n", what, exo_last_error());
    return 1;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s EXPORT_DIR|preset:NAME [SEED] [--sleep|--spin|--fast]\n",
                argv[0]);
        return 2;
    }
    unsigned long long seed = argc > 2 ? strtoull(argv[2], NULL, 10) : 0;
    const char *mode = argc > 3 ? argv[3] : "--sleep";
    int fast = strcmp(mode, "--fast") == 0, spin = strcmp(mode, "--spin") == 0;
    if (!fast && !spin && strcmp(mode, "--sleep") != 0) {
        fprintf(stderr, "unknown mode %s: --sleep, --spin or --fast\n", mode);
        return 2;
    }
    int preset = strncmp(argv[1], "preset:", 7) == 0;
    ExoController *c = preset ? exo_controller_preset(argv[1] + 7, NULL, 1e-3)
                              : exo_controller_export(argv[1], NULL);
    if (!c) return fail("controller");
    ExoPlant *p = preset ? exo_plant_nominal(NULL, 1e-3) : exo_plant_export(argv[1], NULL);
    if (!p) return fail("plant");
    double dt = exo_controller_dt(c);
    long long period = (long long)llround(dt * 1e9);

    ExoSample s;
    double command;
    if (exo_plant_reset(p, seed, &s) != 0) return fail("reset");
    if (exo_controller_track(c, p) != 0) return fail("track");
    if (exo_controller_start(c, &s, &command) != 0) return fail("start");

    size_t capacity = 1 << 16, n = 0;
    long long *latency = malloc(capacity * sizeof *latency);
    long long *late = malloc(capacity * sizeof *late);
    if (!latency || !late) return 1;
    double squared = 0.0;
    struct timespec deadline;
    clock_gettime(CLOCK_MONOTONIC, &deadline);
    long long next = now_ns();
    int done = 0;
    while (!done) {
        if (exo_plant_step(p, command, &s, &done) != 0) return fail("plant step");
        double e = exo_plant_reference_force(p) - exo_plant_force(p);
        squared += e * e;
        if (done) break;
        if (!fast) {
            next += period;
            if (spin) {
                while (now_ns() < next) {
                }
            } else {
                deadline.tv_sec = next / 1000000000LL;
                deadline.tv_nsec = next % 1000000000LL;
                clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, NULL);
            }
        }
        long long t0 = now_ns();
        if (exo_controller_step(c, &s, &command) != 0) return fail("controller step");
        long long t1 = now_ns();
        if (n == capacity) {
            capacity *= 2;
            latency = realloc(latency, capacity * sizeof *latency);
            late = realloc(late, capacity * sizeof *late);
            if (!latency || !late) return 1;
        }
        latency[n] = t1 - t0;
        late[n] = fast ? 0 : t0 - next;
        n++;
    }
    qsort(latency, n, sizeof *latency, by_value);
    qsort(late, n, sizeof *late, by_value);
    printf("{\"steps\": %zu, \"rmse\": %.17g, \"latency_us\": {\"p50\": %.3f, \"p99\": %.3f, "
           "\"max\": %.3f}, \"jitter_us\": {\"p50\": %.3f, \"p99\": %.3f, \"max\": %.3f}, "
           "\"mode\": \"%s\"}\n",
           n + 1, sqrt(squared / (double)(n + 1)), quantile(latency, n, 0.5) / 1e3,
           quantile(latency, n, 0.99) / 1e3, latency[n - 1] / 1e3, quantile(late, n, 0.5) / 1e3,
           quantile(late, n, 0.99) / 1e3, late[n - 1] / 1e3, mode + 2);
    free(latency);
    free(late);
    exo_plant_free(p);
    exo_controller_free(c);
    return 0;
}
