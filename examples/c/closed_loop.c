/*
 * The paper's 10 s `sine` closed loop through the pneumri C API: the controller
 * (pneu_controller_step) and the simulated plant (pneu_plant_step) stepped at 1 kHz, as a
 * real-time host would run them against a rig.
 *
 * Build (from the repository root, after `cargo build --release -p pneu_ffi`):
 *
 *   cc -std=c11 -O2 -Wall -Wextra -Icrates/pneu_ffi/include examples/c/closed_loop.c \
 *      target/release/libpneu_ffi.a -lpthread -ldl -lm -o closed_loop
 *
 * Usage:
 *
 *   closed_loop [--controller NAME] [--params FILE] [--gains FILE] [--steps N]
 *               [--trace FILE] [--checkpoint K]
 *   closed_loop --bench free|paced|spin [--steps N] [--rate HZ]
 *
 * The controller is the config's default (line-preview) unless --controller or a gains
 * file names another. --params loads the plant (and the controller's model) from a JSON
 * parameter file (pneu_config_load_params: `pneumri identify --out`'s file), --gains the
 * controller and its gains from a gains file (pneu_config_load_gains: `pneumri tune
 * --out`'s file); --controller, given too, must be the file's law.
 *
 * --trace writes one line per step: k, u (V), x (m), p_v (Pa), each double with 17
 * significant digits (exact). --checkpoint K saves the controller's state before step K,
 * frees the controller, builds a new one from a freshly built config, restores the state
 * and carries on: the trace is bit-identical to the uninterrupted one.
 *
 * --bench times every pneu_controller_step and pneu_plant_step with
 * clock_gettime(CLOCK_MONOTONIC) into a preallocated histogram (5 ns bins) and prints
 * p50, p99, p99.9 and max: `free` runs back to back, `paced` sleeps until 80 us before each
 * 1 ms deadline and then spins, `spin` busy-waits the whole period (a host with an
 * isolated core). The reference repeats every 10 s.
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "pneumri.h"

/* The same double as Rust's std::f64::consts::PI and Python's math.pi. */
static const double PI = 3.14159265358979323846;
static const double DT = 1e-3;
static const double AMPLITUDE = 0.0625; /* m; the paper's 0.5 Hz sine */

/* The reference x_d = -A cos(pi t) and its analytic derivatives at step k. */
static void reference(long k, double *x_d, double *dx_d, double *ddx_d) {
    double t = (double)k * DT;
    double s = sin(PI * t), c = cos(PI * t);
    *x_d = -AMPLITUDE * c;
    *dx_d = AMPLITUDE * PI * s;
    *ddx_d = AMPLITUDE * PI * PI * c;
}

static int check(int rc, const char *what) {
    if (rc != PNEU_OK) {
        fprintf(stderr, "%s failed (%d): %s\n", what, rc, pneu_last_error());
        exit(1);
    }
    return rc;
}

static const char *params_path = NULL, *gains_path = NULL;

static PneuConfig *make_config(const char *controller) {
    PneuConfig *cfg = pneu_config_new();
    if (cfg == NULL) {
        fprintf(stderr, "pneu_config_new: %s\n", pneu_last_error());
        exit(1);
    }
    if (params_path != NULL) check(pneu_config_load_params(cfg, params_path), "pneu_config_load_params");
    if (gains_path != NULL) check(pneu_config_load_gains(cfg, gains_path), "pneu_config_load_gains");
    if (controller != NULL) {
        double before = 0.0, after = 0.0;
        check(pneu_config_get(cfg, "controller", &before), "pneu_config_get");
        check(pneu_config_controller(cfg, controller), "pneu_config_controller");
        check(pneu_config_get(cfg, "controller", &after), "pneu_config_get");
        if (gains_path != NULL && before != after) {
            fprintf(stderr, "--controller %s is not allowed: the gains file %s is for another law\n",
                    controller, gains_path);
            exit(1);
        }
    }
    return cfg;
}

static PneuController *make_controller(const char *controller) {
    PneuConfig *cfg = make_config(controller);
    PneuController *k = pneu_controller_new(cfg, DT);
    pneu_config_free(cfg); /* the controller holds its own copy */
    if (k == NULL) {
        fprintf(stderr, "pneu_controller_new (%d): %s\n", pneu_last_error_code(),
                pneu_last_error());
        exit(1);
    }
    return k;
}

/* --- latency histogram: 5 ns bins up to 200 us --- */
#define BIN_NS 5
#define BINS 40000
typedef struct {
    uint64_t bins[BINS];
    uint64_t overflow, count, max_ns;
} Histogram;

static void hist_add(Histogram *h, uint64_t ns) {
    h->count++;
    if (ns > h->max_ns) h->max_ns = ns;
    if (ns / BIN_NS < BINS) h->bins[ns / BIN_NS]++;
    else h->overflow++;
}

static uint64_t hist_quantile(const Histogram *h, double q) {
    uint64_t want = (uint64_t)ceil(q * (double)h->count), seen = 0;
    for (size_t i = 0; i < BINS; i++) {
        seen += h->bins[i];
        if (seen >= want) return (uint64_t)(i + 1) * BIN_NS;
    }
    return h->max_ns;
}

static void hist_print(const char *name, const Histogram *h) {
    printf("  %-32s p50 %6llu ns  p99 %6llu ns  p99.9 %6llu ns  max %8llu ns  (>200 us: %llu)\n",
           name, (unsigned long long)hist_quantile(h, 0.5),
           (unsigned long long)hist_quantile(h, 0.99),
           (unsigned long long)hist_quantile(h, 0.999), (unsigned long long)h->max_ns,
           (unsigned long long)h->overflow);
}

static uint64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

static void sleep_until_ns(uint64_t t) {
    struct timespec ts = {(time_t)(t / 1000000000u), (long)(t % 1000000000u)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) != 0) {
    }
}

static int usage(void) {
    fprintf(stderr,
            "usage: closed_loop [--controller NAME] [--params FILE] [--gains FILE] [--steps N]\n"
            "                   [--trace FILE] [--checkpoint K]\n"
            "       closed_loop --bench free|paced|spin [--steps N] [--rate HZ]\n");
    return 2;
}

int main(int argc, char **argv) {
    const char *controller = NULL, *trace_path = NULL, *bench = NULL;
    long steps = -1, checkpoint = -1;
    double rate = 1000.0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (v == NULL) return usage();
        if (strcmp(a, "--controller") == 0) controller = v;
        else if (strcmp(a, "--params") == 0) params_path = v;
        else if (strcmp(a, "--gains") == 0) gains_path = v;
        else if (strcmp(a, "--steps") == 0) steps = atol(v);
        else if (strcmp(a, "--trace") == 0) trace_path = v;
        else if (strcmp(a, "--checkpoint") == 0) checkpoint = atol(v);
        else if (strcmp(a, "--bench") == 0) bench = v;
        else if (strcmp(a, "--rate") == 0) rate = atof(v);
        else return usage();
        i++;
    }
    if (bench != NULL && strcmp(bench, "free") && strcmp(bench, "paced") && strcmp(bench, "spin"))
        return usage();
    if (steps < 0) steps = bench == NULL ? 10000 : (strcmp(bench, "free") == 0 ? 1000000 : 60000);

    PneuController *ctrl = make_controller(controller);
    int chamber = strcmp(pneu_controller_measures(ctrl), "p_a") == 0;
    /* The plant at rest at the sine's start, x = -A (as the Python step-API example). */
    const double state0[4] = {-AMPLITUDE, 0.0, 2.807e5, 2.807e5};
    PneuConfig *cfg = make_config(controller);
    PneuPlant *plant = pneu_plant_new(cfg, state0, DT);
    pneu_config_free(cfg);
    if (plant == NULL) {
        fprintf(stderr, "pneu_plant_new: %s\n", pneu_last_error());
        return 1;
    }
    FILE *trace = NULL;
    if (trace_path != NULL && (trace = fopen(trace_path, "w")) == NULL) {
        perror(trace_path);
        return 1;
    }
    static Histogram ctrl_hist, plant_hist; /* zeroed, not on the stack */
    uint64_t period_ns = (uint64_t)(1e9 / rate), start = now_ns(), misses = 0;
    double x = state0[0], p_v = state0[3], p_a = state0[2], worst = 0.0;
    uint8_t saved[PNEU_CONTROLLER_STATE_BYTES];

    for (long k = 0; k < steps; k++) {
        if (k == checkpoint) {
            /* Save, drop the controller, build a new one, restore: a host restart. */
            check(pneu_controller_save(ctrl, saved, sizeof saved), "pneu_controller_save");
            pneu_controller_free(ctrl);
            ctrl = make_controller(controller);
            check(pneu_controller_restore(ctrl, saved, pneu_controller_state_size(ctrl)),
                  "pneu_controller_restore");
        }
        double x_d, dx_d, ddx_d, u, state[4];
        reference(bench == NULL ? k : k % 10000, &x_d, &dx_d, &ddx_d);
        uint64_t deadline = start + (uint64_t)k * period_ns;
        if (bench != NULL && strcmp(bench, "free") != 0) {
            if (strcmp(bench, "paced") == 0 && deadline > now_ns() + 80000)
                sleep_until_ns(deadline - 60000);
            while (now_ns() < deadline) {
            }
        }
        uint64_t t0 = now_ns();
        check(pneu_controller_step(ctrl, x, chamber ? p_a : p_v, x_d, dx_d, ddx_d, &u),
              "pneu_controller_step");
        uint64_t t1 = now_ns();
        check(pneu_plant_step(plant, u, &x, &p_v), "pneu_plant_step");
        uint64_t t2 = now_ns();
        if (chamber) {
            check(pneu_plant_state(plant, state), "pneu_plant_state");
            p_a = state[2];
        }
        if (bench != NULL) {
            hist_add(&ctrl_hist, t1 - t0);
            hist_add(&plant_hist, t2 - t1);
            if (strcmp(bench, "free") != 0 && t1 > deadline + period_ns) misses++;
        }
        if (trace != NULL) fprintf(trace, "%ld %.17g %.17g %.17g\n", k, u, x, p_v);
        if (k >= 5000) {
            double next;
            double unused1, unused2;
            reference(bench == NULL ? k + 1 : (k + 1) % 10000, &next, &unused1, &unused2);
            worst = fmax(worst, fabs(x - next));
        }
    }
    if (trace != NULL && fclose(trace) != 0) {
        perror(trace_path);
        return 1;
    }
    uint32_t fault = pneu_controller_fault(ctrl);
    if (bench != NULL) {
        printf("closed_loop (C API): %ld steps, %s, controller = %s\n", steps,
               strcmp(bench, "free") == 0 ? "free run" : bench,
               controller != NULL ? controller : "the default (line-preview)");
        hist_print("pneu_controller_step", &ctrl_hist);
        hist_print("pneu_plant_step (simulated rig)", &plant_hist);
        if (strcmp(bench, "free") != 0)
            printf("  deadline misses (command later than one period): %llu\n",
                   (unsigned long long)misses);
    }
    printf("tracking: max |x - x_d| after 5 s = %.3f mm, last fault flags %u\n", worst * 1e3,
           (unsigned)fault);
    pneu_controller_free(ctrl);
    pneu_plant_free(plant);
    return fault == 0 ? 0 : 1;
}
