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

/* Filter input: double steps, landmarks[6], pose[3], pose_covariance[9], bearing_sigma,
 * delta_covariance[9], then per step delta[3], landmark index, bearing. */
struct filter_input {
    size_t steps;
    const double *landmarks, *pose, *pose_covariance, *delta_covariance, *step;
    double sigma;
};

static double run_filter(const struct filter_input *in, int with_update, int *failures)
{
    anglestate_angular_ekf ekf;
    size_t i;
    if (anglestate_angular_ekf_init(&ekf, 3, in->landmarks, in->pose, in->pose_covariance,
                                    in->sigma, 0.0, ANGLESTATE_SINGULAR_EPSILON, 0) != ANGLESTATE_OK) {
        ++*failures;
        return 0.0;
    }
    for (i = 0; i < in->steps; ++i) {
        const double *s = in->step + 5 * i;
        int accepted;
        *failures += anglestate_angular_ekf_predict(&ekf, s, in->delta_covariance) != ANGLESTATE_OK;
        if (with_update) {
            *failures += anglestate_angular_ekf_update(&ekf, (int)s[3], s[4], &accepted) != ANGLESTATE_OK;
        }
    }
    return ekf.bearings[0] + ekf.covariance[0];
}

static int time_filter(const double *data, size_t size, int passes)
{
    static double samples[2][MAX_PASSES];
    static const char *names[2] = {"angular_ekf_predict_update", "angular_ekf_predict"};
    struct filter_input in;
    double checksum = 0.0;
    int failures = 0, pass, k;
    in.steps = (size_t)data[0];
    if (size < 29 * sizeof(double) || size != (29 + 5 * in.steps) * sizeof(double)) {
        fprintf(stderr, "harness: bad filter input\n");
        return 2;
    }
    in.landmarks = data + 1;
    in.pose = data + 7;
    in.pose_covariance = data + 10;
    in.sigma = data[19];
    in.delta_covariance = data + 20;
    in.step = data + 29;
    checksum += run_filter(&in, 1, &failures); /* warm up */
    for (pass = 0; pass < passes; ++pass) {
        for (k = 0; k < 2; ++k) {
            const int which = (k + pass) % 2;
            const double start = now_ns();
            checksum += run_filter(&in, which == 0, &failures);
            samples[which][pass] = (now_ns() - start) / (double)in.steps;
        }
    }
    report(names[0], samples[0], passes);
    report(names[1], samples[1], passes);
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
