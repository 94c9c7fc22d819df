/* The C timing harness of `anglestate bench` (bench/c_bench.py compiles and runs it).
 *
 *   harness triangulation INPUT PASSES   time every triangulation candidate
 *   harness filter INPUT PASSES          time the C angular-state EKF
 *
 * INPUT is a little-endian binary file written by bench/c_bench.py (layouts below).
 * Each pass times one candidate over the whole input with clock_gettime(CLOCK_MONOTONIC);
 * the candidates run alternately, round after round, each round starting one candidate
 * later so that none always follows the same one. Output: one tab-separated line per
 * candidate, "name median min max" in nanoseconds per call (per step for the filter),
 * then "checksum value" (a sum over the outputs, so no result is dead).
 *
 * Every candidate is a call through to a function in another translation unit, made in
 * the same loop, so the call overhead is the same for all of them. Results go to a
 * small ring of output slots (L1-resident) instead of a 10^6-element array, so that the
 * timing is the arithmetic and not the memory bandwidth of the outputs.
 */
#define _POSIX_C_SOURCE 199309L

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "anglestate.h"
#include "anglestate_angular_ekf.h"
#include "total_reference.h"

#ifdef HARNESS_WITH_CASADI
#include "anglestate_casadi.h"
#endif

#define RING 256 /* output slots, a power of two */
#define MAX_PASSES 101
#define MAX_CANDIDATES 16

typedef double (*candidate_fn)(size_t n, const double *bearings, const double *landmarks);

static double ring_pose[RING * 3];
static double ring_jacobian[RING * 9];
static double ring_reliability[RING];

static double ring_sum(void)
{
    double sum = 0.0;
    int i;
    for (i = 0; i < RING * 3; ++i) {
        sum += ring_pose[i];
    }
    for (i = 0; i < RING * 9; ++i) {
        sum += ring_jacobian[i];
    }
    return sum;
}

static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}

/* ---- triangulation candidates ----------------------------------------------------- */

static double run_total_reference(size_t n, const double *b, const double *lm)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        total_reference(b + 3 * i, lm, ring_pose + 3 * (i & (RING - 1)));
    }
    return ring_sum();
}

static double run_triangulate(size_t n, const double *b, const double *lm)
{
    size_t i;
    int bad = 0;
    for (i = 0; i < n; ++i) {
        bad += anglestate_triangulate(b + 3 * i, lm, ring_pose + 3 * (i & (RING - 1))) != 0;
    }
    return ring_sum() + bad;
}

static double run_triangulate_kernel(size_t n, const double *b, const double *lm)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        const size_t k = i & (RING - 1);
        anglestate_triangulate_kernel(b + 3 * i, lm, ring_pose + 3 * k, ring_reliability + k);
    }
    return ring_sum();
}

static double run_triangulate_total_kernel(size_t n, const double *b, const double *lm)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        const size_t k = i & (RING - 1);
        anglestate_triangulate_total_kernel(b + 3 * i, lm, ring_pose + 3 * k, ring_reliability + k);
    }
    return ring_sum();
}

static double run_with_jacobian(size_t n, const double *b, const double *lm)
{
    size_t i;
    int bad = 0;
    for (i = 0; i < n; ++i) {
        const size_t k = i & (RING - 1);
        bad += anglestate_triangulate_with_jacobian(b + 3 * i, lm, ring_pose + 3 * k,
                                                    ring_jacobian + 9 * k) != 0;
    }
    return ring_sum() + bad;
}

static double run_with_jacobian_kernel(size_t n, const double *b, const double *lm)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        const size_t k = i & (RING - 1);
        anglestate_triangulate_with_jacobian_kernel(b + 3 * i, lm, ring_pose + 3 * k,
                                                    ring_jacobian + 9 * k, ring_reliability + k);
    }
    return ring_sum();
}

#ifdef ANGLESTATE_HAVE_BATCH
static double run_triangulate_batch(size_t n, const double *b, const double *lm)
{
    /* The batch entry point writes n poses: run it on RING-sized blocks into the ring. */
    size_t i;
    for (i = 0; i < n; i += RING) {
        const size_t m = n - i < RING ? n - i : RING;
        anglestate_triangulate_kernel_batch(m, b + 3 * i, lm, ring_pose, ring_reliability);
    }
    return ring_sum();
}
#endif

#ifdef HARNESS_WITH_CASADI
static double casadi_work[256];
static casadi_int casadi_iwork[64];

static double run_casadi_pose(size_t n, const double *b, const double *lm)
{
    const casadi_real *arg[2];
    casadi_real *res[1];
    size_t i;
    arg[1] = lm;
    for (i = 0; i < n; ++i) {
        arg[0] = b + 3 * i;
        res[0] = ring_pose + 3 * (i & (RING - 1));
        casadi_pose(arg, res, casadi_iwork, casadi_work, 0);
    }
    return ring_sum();
}

static double run_casadi_pose_jacobian(size_t n, const double *b, const double *lm)
{
    const casadi_real *arg[2];
    casadi_real *res[2];
    size_t i;
    arg[1] = lm;
    for (i = 0; i < n; ++i) {
        const size_t k = i & (RING - 1);
        arg[0] = b + 3 * i;
        res[0] = ring_pose + 3 * k;
        res[1] = ring_jacobian + 9 * k;
        casadi_pose_jacobian(arg, res, casadi_iwork, casadi_work, 0);
    }
    return ring_sum();
}
#endif

struct candidate {
    const char *name;
    candidate_fn run;
};

static const struct candidate TRIANGULATION[] = {
    {"total_reference", run_total_reference}, /* the baseline: first */
    {"anglestate_triangulate", run_triangulate},
    {"anglestate_triangulate_kernel", run_triangulate_kernel},
    {"anglestate_triangulate_with_jacobian", run_with_jacobian},
    {"anglestate_triangulate_with_jacobian_kernel", run_with_jacobian_kernel},
    {"anglestate_triangulate_total_kernel", run_triangulate_total_kernel},
#ifdef ANGLESTATE_HAVE_BATCH
    {"anglestate_triangulate_kernel_batch", run_triangulate_batch},
#endif
#ifdef HARNESS_WITH_CASADI
    {"casadi_pose", run_casadi_pose},
    {"casadi_pose_jacobian", run_casadi_pose_jacobian},
#endif
};

/* ---- statistics -------------------------------------------------------------------- */

static int compare_doubles(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void report(const char *name, double *samples, int count)
{
    double median;
    qsort(samples, (size_t)count, sizeof samples[0], compare_doubles);
    median = count % 2 ? samples[count / 2] : 0.5 * (samples[count / 2 - 1] + samples[count / 2]);
    printf("%s\t%.6g\t%.6g\t%.6g\n", name, median, samples[0], samples[count - 1]);
}

static void *read_file(const char *path, size_t *size)
{
    FILE *file = fopen(path, "rb");
    void *data;
    long length;
    if (file == 0 || fseek(file, 0, SEEK_END) != 0 || (length = ftell(file)) < 0
        || fseek(file, 0, SEEK_SET) != 0) {
        fprintf(stderr, "harness: cannot read %s\n", path);
        exit(2);
    }
    data = malloc((size_t)length + 1);
    if (data == 0 || fread(data, 1, (size_t)length, file) != (size_t)length) {
        fprintf(stderr, "harness: cannot read %s\n", path);
        exit(2);
    }
    fclose(file);
    *size = (size_t)length;
    return data;
}

/* Triangulation input: double n, landmarks[6], then bearings[3 n]. */
static int time_triangulation(const double *data, size_t size, int passes)
{
    const size_t count = sizeof TRIANGULATION / sizeof TRIANGULATION[0];
    static double samples[MAX_CANDIDATES][MAX_PASSES];
    const size_t n = (size_t)data[0];
    const double *landmarks = data + 1, *bearings = data + 7;
    double checksum = 0.0;
    int pass;
    size_t c;
    if (size < 7 * sizeof(double) || size != (7 + 3 * n) * sizeof(double)) {
        fprintf(stderr, "harness: bad triangulation input\n");
        return 2;
    }
    for (c = 0; c < count; ++c) {
        checksum += TRIANGULATION[c].run(n < 1000 ? n : 1000, bearings, landmarks); /* warm up */
    }
    for (pass = 0; pass < passes; ++pass) {
        for (c = 0; c < count; ++c) {
            const size_t k = (c + (size_t)pass) % count;
            const double start = now_ns();
            checksum += TRIANGULATION[k].run(n, bearings, landmarks);
            samples[k][pass] = (now_ns() - start) / (double)n;
        }
    }
    for (c = 0; c < count; ++c) {
        report(TRIANGULATION[c].name, samples[c], passes);
    }
    printf("checksum\t%.17g\n", checksum);
    return 0;
}

/* ---- the C angular-state filter ----------------------------------------------------- */

/* Filter input: double runs, then per run: steps, count, landmarks[2 count], mount[3],
 * pose[3], pose_covariance[9], bearing_sigma, delta_covariance[9], then per step delta[3],
 * landmark index, bearing (bench/inputs.py, filter_input). Run 0 is the n = 3 run without a
 * mount: the filter's predict + update and predict only. Every other run is timed with
 * predict + update and its mount. With HARNESS_WITH_BASELINE_EKF the baseline filter built
 * from an older commit's source (bench/c_bench.py, baseline_filter_sources: the
 * hand-written C filter before the filters were written once) runs every run beside it,
 * each one's anchor. */
#define MAX_RUNS 8
#define MAX_FILTER_CANDIDATES (2 * MAX_RUNS + 1)

#ifdef HARNESS_WITH_BASELINE_EKF
#include "baseline_angular_ekf.h"
#endif

struct filter_input {
    size_t steps;
    int count;
    const double *landmarks, *mount, *pose, *pose_covariance, *delta_covariance, *step;
    double sigma;
};

enum filter_kind { PREDICT_UPDATE, PREDICT_ONLY, BASELINE };

static double run_filter(const struct filter_input *in, enum filter_kind kind, int *failures)
{
    anglestate_angular_ekf ekf;
    size_t i;
    if (anglestate_angular_ekf_init(&ekf, in->count, in->landmarks, in->pose, in->pose_covariance, in->sigma, 0.0,
                                    ANGLESTATE_SINGULAR_EPSILON, in->mount) != ANGLESTATE_OK) {
        ++*failures;
        return 0.0;
    }
    for (i = 0; i < in->steps; ++i) {
        const double *s = in->step + 5 * i;
        int accepted;
        *failures += anglestate_angular_ekf_predict(&ekf, s, in->delta_covariance) != ANGLESTATE_OK;
        if (kind == PREDICT_UPDATE) {
            *failures += anglestate_angular_ekf_update(&ekf, (int)s[3], s[4], &accepted) != ANGLESTATE_OK;
        }
    }
    return ekf.bearings[0] + ekf.covariance[0] + (double)ekf.switches;
}

#ifdef HARNESS_WITH_BASELINE_EKF
static double run_baseline(const struct filter_input *in, int *failures)
{
    baseline_angular_ekf ekf;
    size_t i;
    if (baseline_angular_ekf_init(&ekf, in->count, in->landmarks, in->pose, in->pose_covariance, in->sigma, 0.0,
                                  ANGLESTATE_SINGULAR_EPSILON, in->mount) != ANGLESTATE_OK) {
        ++*failures;
        return 0.0;
    }
    for (i = 0; i < in->steps; ++i) {
        const double *s = in->step + 5 * i;
        int accepted;
        *failures += baseline_angular_ekf_predict(&ekf, s, in->delta_covariance) != ANGLESTATE_OK;
        *failures += baseline_angular_ekf_update(&ekf, (int)s[3], s[4], &accepted) != ANGLESTATE_OK;
    }
    return ekf.bearings[0] + ekf.covariance[0];
}
#endif

struct filter_candidate {
    char name[64];
    int run;
    enum filter_kind kind;
};

static double run_candidate(const struct filter_input *runs, const struct filter_candidate *c, int *failures)
{
#ifdef HARNESS_WITH_BASELINE_EKF
    if (c->kind == BASELINE) {
        return run_baseline(&runs[c->run], failures);
    }
#endif
    return run_filter(&runs[c->run], c->kind, failures);
}

static int time_filter(const double *data, size_t size, int passes)
{
    static double samples[MAX_FILTER_CANDIDATES][MAX_PASSES];
    struct filter_input runs[MAX_RUNS];
    struct filter_candidate candidates[MAX_FILTER_CANDIDATES];
    const size_t total = size / sizeof(double);
    size_t at = 1, count = 0, c;
    double checksum = 0.0;
    int failures = 0, pass, r, n_runs;
    if (size < sizeof(double) || size % sizeof(double) != 0 || !(data[0] >= 1.0 && data[0] <= MAX_RUNS)) {
        fprintf(stderr, "harness: bad filter input\n");
        return 2;
    }
    n_runs = (int)data[0];
    for (r = 0; r < n_runs; ++r) {
        struct filter_input *in = &runs[r];
        if (at + 2 > total || !(data[at + 1] >= 3.0 && data[at + 1] <= ANGLESTATE_MAX_LANDMARKS)) {
            fprintf(stderr, "harness: bad filter run %d\n", r);
            return 2;
        }
        in->steps = (size_t)data[at];
        in->count = (int)data[at + 1];
        at += 2;
        in->landmarks = data + at;
        at += 2 * (size_t)in->count;
        in->mount = data + at;
        in->pose = data + at + 3;
        in->pose_covariance = data + at + 6;
        in->sigma = data[at + 15];
        in->delta_covariance = data + at + 16;
        at += 25;
        in->step = data + at;
        at += 5 * in->steps;
        if (at > total) {
            fprintf(stderr, "harness: filter run %d is truncated\n", r);
            return 2;
        }
    }
    if (at != total) {
        fprintf(stderr, "harness: bad filter input size\n");
        return 2;
    }
    snprintf(candidates[count].name, sizeof candidates[count].name, "angular_ekf_predict_update");
    candidates[count].run = 0;
    candidates[count++].kind = PREDICT_UPDATE;
    snprintf(candidates[count].name, sizeof candidates[count].name, "angular_ekf_predict");
    candidates[count].run = 0;
    candidates[count++].kind = PREDICT_ONLY;
#ifdef HARNESS_WITH_BASELINE_EKF
    snprintf(candidates[count].name, sizeof candidates[count].name, "angular_ekf_baseline_predict_update");
    candidates[count].run = 0;
    candidates[count++].kind = BASELINE;
#endif
    for (r = 1; r < n_runs; ++r) {
        snprintf(candidates[count].name, sizeof candidates[count].name, "angular_ekf_n%d_mount_predict_update",
                 runs[r].count);
        candidates[count].run = r;
        candidates[count++].kind = PREDICT_UPDATE;
#ifdef HARNESS_WITH_BASELINE_EKF
        snprintf(candidates[count].name, sizeof candidates[count].name,
                 "angular_ekf_n%d_mount_baseline_predict_update", runs[r].count);
        candidates[count].run = r;
        candidates[count++].kind = BASELINE;
#endif
    }
    for (c = 0; c < count; ++c) {
        checksum += run_candidate(runs, &candidates[c], &failures); /* warm up */
    }
    for (pass = 0; pass < passes; ++pass) {
        for (c = 0; c < count; ++c) {
            const size_t k = (c + (size_t)pass) % count;
            const double start = now_ns();
            checksum += run_candidate(runs, &candidates[k], &failures);
            samples[k][pass] = (now_ns() - start) / (double)runs[candidates[k].run].steps;
        }
    }
    for (c = 0; c < count; ++c) {
        report(candidates[c].name, samples[c], passes);
    }
    printf("checksum\t%.17g\n", checksum);
    printf("failures\t%d\n", failures);
    return failures != 0;
}

int main(int argc, char **argv)
{
    size_t size;
    double *data;
    int passes, status;
    if (argc != 4 || (strcmp(argv[1], "triangulation") != 0 && strcmp(argv[1], "filter") != 0)) {
        fprintf(stderr, "usage: harness triangulation|filter INPUT PASSES\n");
        return 2;
    }
    passes = atoi(argv[3]);
    if (passes < 1 || passes > MAX_PASSES) {
        fprintf(stderr, "harness: PASSES must be 1..%d\n", MAX_PASSES);
        return 2;
    }
    data = read_file(argv[2], &size);
    status = strcmp(argv[1], "filter") == 0 ? time_filter(data, size, passes)
                                            : time_triangulation(data, size, passes);
    free(data);
    return status;
}
