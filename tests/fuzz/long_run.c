/* Long run of the C angular-state EKF (tests/test_long_run.py):
 *
 *   long_run STEPS SEED
 *
 * A robot drives a circle of radius 1.25 m at 0.5 m/s (0.4 rad/s) among the paper's
 * three reflectors, odometry at 100 Hz with Gaussian noise (2e-4 per component and step,
 * the covariance the filter is told), one bearing detection every 4 ticks (landmarks in
 * turn, sigma 1e-3 rad). Every 97th detection is an outlier (+-0.1 .. pi rad). Every 50 s
 * the detections stop for 10 s, and once, at the middle of the run, for 100 s. Every
 * 10007 steps the filter is fed bad input (unknown landmark index, non-finite bearing or
 * delta, a covariance that is not symmetric positive semidefinite, NULL pointers): each
 * must return its documented code and leave the filter's bytes unchanged.
 *
 * After every step: the bearing covariance P and the pose covariance J P J^T must be
 * finite, exactly symmetric and positive definite (Cholesky pivots > 0 and the smallest
 * eigenvalue, from the closed form for symmetric 3x3 matrices, > 0). The pose NEES is
 * accumulated against the true pose. Prints "key value" lines; exits 3 on the first
 * broken check ("VIOLATION step N: ..."). The truth is analytic (no drift); the noise is
 * a seeded xorshift with Box-Muller.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "anglestate_angular_ekf.h"

#define DT 0.01
#define SPEED 0.5
#define TURN_RATE 0.4
#define RADIUS (SPEED / TURN_RATE)
#define ODOMETRY_SIGMA 2e-4
#define BEARING_SIGMA 1e-3
#define GATE 10.827566170662733 /* chi2 1 dof, 0.999 */
#define DETECT_EVERY 4
#define OUTLIER_EVERY 97
#define GAP_PERIOD 5000  /* steps: every 50 s ... */
#define GAP_LENGTH 1000  /* ... 10 s without detections */
#define LONG_GAP 10000   /* 100 s once, at the middle */
#define INJECT_EVERY 10007

#ifdef ANGLESTATE_USE_FLOAT
#define EPSILON 1e-4f
#else
#define EPSILON 1e-9
#endif

static uint64_t rng_state;

static double uniform(void)
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return ((double)((rng_state * 0x2545F4914F6CDD1Dull) >> 11) + 0.5) / 9007199254740992.0;
}

static double gaussian(void)
{
    return sqrt(-2.0 * log(uniform())) * cos(6.283185307179586 * uniform());
}

static const double LANDMARKS[6] = {0.0, 4.0, -3.5, -2.0, 3.5, -2.0};

static void true_pose(long step, double pose[3])
{
    const double a = TURN_RATE * DT * (double)step;
    pose[0] = RADIUS * cos(a);
    pose[1] = RADIUS * sin(a);
    pose[2] = a + 1.5707963267948966;
    pose[2] -= 6.283185307179586 * ceil((pose[2] - 3.141592653589793) / 6.283185307179586);
}

static double true_bearing(const double pose[3], int i)
{
    double b = atan2(LANDMARKS[2 * i + 1] - pose[1], LANDMARKS[2 * i] - pose[0]) - pose[2];
    return b - 6.283185307179586 * ceil((b - 3.141592653589793) / 6.283185307179586);
}

/* Cholesky pivots of a symmetric 3x3 (row-major doubles): all > 0 <=> positive definite. */
static int positive_definite(const double m[9])
{
    const double d0 = m[0];
    double l10, l20, d1, l21, d2;
    if (!(d0 > 0)) {
        return 0;
    }
    l10 = m[3] / d0;
    l20 = m[6] / d0;
    d1 = m[4] - l10 * m[3];
    if (!(d1 > 0)) {
        return 0;
    }
    l21 = (m[7] - l20 * m[3]) / d1;
    d2 = m[8] - l20 * m[6] - l21 * l21 * d1;
    return d2 > 0;
}

/* Eigenvalues of a symmetric 3x3, ascending (Smith 1961). */
static void eigenvalues(const double m[9], double out[3])
{
    const double p1 = m[1] * m[1] + m[2] * m[2] + m[5] * m[5];
    const double q = (m[0] + m[4] + m[8]) / 3.0;
    const double p2 = (m[0] - q) * (m[0] - q) + (m[4] - q) * (m[4] - q) + (m[8] - q) * (m[8] - q) + 2.0 * p1;
    const double p = sqrt(p2 / 6.0);
    double b[9], r, phi;
    int i;
    if (p == 0.0) {
        out[0] = out[1] = out[2] = q;
        return;
    }
    for (i = 0; i < 9; ++i) {
        b[i] = (m[i] - (i % 4 == 0 ? q : 0.0)) / p;
    }
    r = 0.5 * (b[0] * (b[4] * b[8] - b[5] * b[7]) - b[1] * (b[3] * b[8] - b[5] * b[6])
               + b[2] * (b[3] * b[7] - b[4] * b[6]));
    phi = r <= -1.0 ? 3.141592653589793 / 3.0 : (r >= 1.0 ? 0.0 : acos(r) / 3.0);
    out[2] = q + 2.0 * p * cos(phi);
    out[0] = q + 2.0 * p * cos(phi + 2.0943951023931957);
    out[1] = 3.0 * q - out[0] - out[2];
}

static long violation_step = -1;

static int fail(long step, const char *what)
{
    fprintf(stderr, "VIOLATION step %ld: %s\n", step, what);
    violation_step = step;
    return 3;
}

/* P (bearing covariance) and C (pose covariance) checks; tracks extremes. */
static double min_ratio = 1e300, min_eigen = 1e300, max_eigen = 0.0, max_pose_eigen = 0.0, min_pose_eigen = 1e300;

static const char *check_matrix(const anglestate_real *m_real, int pose)
{
    double m[9], e[3];
    int i, j;
    for (i = 0; i < 9; ++i) {
        m[i] = (double)m_real[i];
        if (!isfinite(m[i])) {
            return pose ? "pose covariance not finite" : "covariance not finite";
        }
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            if (m[3 * i + j] != m[3 * j + i]) {
                return pose ? "pose covariance not symmetric" : "covariance not symmetric";
            }
        }
    }
    if (!positive_definite(m)) {
        return pose ? "pose covariance not positive definite (Cholesky)" : "covariance not positive definite (Cholesky)";
    }
    eigenvalues(m, e);
    if (!(e[0] > 0)) {
        return pose ? "pose covariance with an eigenvalue <= 0" : "covariance with an eigenvalue <= 0";
    }
    if (pose) {
        min_pose_eigen = fmin(min_pose_eigen, e[0]);
        max_pose_eigen = fmax(max_pose_eigen, e[2]);
    } else {
        min_eigen = fmin(min_eigen, e[0]);
        max_eigen = fmax(max_eigen, e[2]);
        min_ratio = fmin(min_ratio, e[0] / e[2]);
    }
    return 0;
}

/* e^T C^-1 e for the 3x3 pose covariance by Cholesky. */
static double nees(const double e[3], const anglestate_real c_real[9])
{
    double c[9], l00, l10, l11, l20, l21, l22, y0, y1, y2;
    int i;
    for (i = 0; i < 9; ++i) {
        c[i] = (double)c_real[i];
    }
    l00 = sqrt(c[0]);
    l10 = c[3] / l00;
    l20 = c[6] / l00;
    l11 = sqrt(c[4] - l10 * l10);
    l21 = (c[7] - l20 * l10) / l11;
    l22 = sqrt(c[8] - l20 * l20 - l21 * l21);
    y0 = e[0] / l00;
    y1 = (e[1] - l10 * y0) / l11;
    y2 = (e[2] - l20 * y0 - l21 * y1) / l22;
    return y0 * y0 + y1 * y1 + y2 * y2;
}

/* Bad input in the middle of the run: documented codes, bytes unchanged. */
static long injected;

static int inject(anglestate_angular_ekf *ekf, long step)
{
    anglestate_angular_ekf before;
    anglestate_real delta[3] = {(anglestate_real)0.005, 0, (anglestate_real)0.004};
    anglestate_real q[9] = {(anglestate_real)4e-8, 0, 0, 0, (anglestate_real)4e-8, 0, 0, 0, (anglestate_real)4e-8};
    anglestate_real bad[9];
    int accepted = 7, k;
    struct {
        int expected;
        int status;
    } calls[12];
    memcpy(&before, ekf, sizeof before);
    calls[0].expected = ANGLESTATE_ERR_INDEX;
    calls[0].status = anglestate_angular_ekf_update(ekf, -1, ekf->bearings[0], &accepted);
    calls[1].expected = ANGLESTATE_ERR_INDEX;
    calls[1].status = anglestate_angular_ekf_update(ekf, 3, ekf->bearings[0], &accepted);
    calls[2].expected = ANGLESTATE_ERR_INDEX;
    calls[2].status = anglestate_angular_ekf_update(ekf, 1000000, ekf->bearings[0], &accepted);
    calls[3].expected = ANGLESTATE_ERR_NONFINITE;
    calls[3].status = anglestate_angular_ekf_update(ekf, 0, (anglestate_real)NAN, &accepted);
    calls[4].expected = ANGLESTATE_ERR_NONFINITE;
    calls[4].status = anglestate_angular_ekf_update(ekf, 1, (anglestate_real)INFINITY, &accepted);
    delta[1] = (anglestate_real)NAN;
    calls[5].expected = ANGLESTATE_ERR_NONFINITE;
    calls[5].status = anglestate_angular_ekf_predict(ekf, delta, q);
    delta[1] = (anglestate_real)-INFINITY;
    calls[6].expected = ANGLESTATE_ERR_NONFINITE;
    calls[6].status = anglestate_angular_ekf_predict(ekf, delta, q);
    delta[1] = 0;
    memcpy(bad, q, sizeof bad);
    bad[4] = (anglestate_real)-4e-8; /* a negative variance */
    calls[7].expected = ANGLESTATE_ERR_COVARIANCE;
    calls[7].status = anglestate_angular_ekf_predict(ekf, delta, bad);
    memcpy(bad, q, sizeof bad);
    bad[1] = bad[3] = (anglestate_real)8e-8; /* symmetric, indefinite */
    calls[8].expected = ANGLESTATE_ERR_COVARIANCE;
    calls[8].status = anglestate_angular_ekf_predict(ekf, delta, bad);
    memcpy(bad, q, sizeof bad);
    bad[1] = (anglestate_real)1e-8; /* not symmetric */
    calls[9].expected = ANGLESTATE_ERR_COVARIANCE;
    calls[9].status = anglestate_angular_ekf_predict(ekf, delta, bad);
    memcpy(bad, q, sizeof bad);
    bad[8] = (anglestate_real)NAN;
    calls[10].expected = ANGLESTATE_ERR_NONFINITE;
    calls[10].status = anglestate_angular_ekf_predict(ekf, delta, bad);
    calls[11].expected = ANGLESTATE_ERR_ARGUMENT;
    calls[11].status = anglestate_angular_ekf_predict(ekf, 0, q);
    for (k = 0; k < 12; ++k) {
        if (calls[k].status != calls[k].expected) {
            fprintf(stderr, "bad input %d: status %d, expected %d\n", k, calls[k].status, calls[k].expected);
            return fail(step, "bad input without its documented status");
        }
    }
    if (accepted != 0) {
        return fail(step, "a refused update set *accepted");
    }
    if (memcmp(&before, ekf, sizeof before) != 0) {
        return fail(step, "bad input changed the filter");
    }
    injected += 12;
    return 0;
}

int main(int argc, char **argv)
{
    const long steps = argc > 1 ? atol(argv[1]) : 1000000;
    anglestate_angular_ekf ekf;
    anglestate_real p0[9] = {(anglestate_real)4e-4, 0, 0, 0, (anglestate_real)4e-4, 0, 0, 0, (anglestate_real)1e-4};
    anglestate_real q[9] = {0};
    anglestate_real delta[3], start[3], pose[3], pose_covariance[9];
    double truth[3], next_truth[3], true_delta[3], error[3];
    double nees_sum = 0.0, nees_max = 0.0, error_sum = 0.0, error_max = 0.0, heading_error_max = 0.0;
    long k, nees_count = 0, detections = 0, outliers = 0, outliers_rejected = 0, rejected = 0;
    long gap_steps = 0, longest_silence = 0, silence = 0, nees_above = 0;
    const char *problem;
    int status, accepted, i;
    rng_state = 0x9E3779B97F4A7C15ull ^ (uint64_t)(argc > 2 ? atol(argv[2]) : 1);
    for (i = 0; i < 9; i += 4) {
        q[i] = (anglestate_real)(ODOMETRY_SIGMA * ODOMETRY_SIGMA);
    }
    /* The constant true displacement of the circle's twist over one tick. */
    true_delta[2] = TURN_RATE * DT;
    true_delta[0] = SPEED * DT * sin(true_delta[2]) / true_delta[2];
    true_delta[1] = SPEED * DT * (1.0 - cos(true_delta[2])) / true_delta[2];
    true_pose(0, truth);
    for (i = 0; i < 3; ++i) {
        start[i] = (anglestate_real)(truth[i] + gaussian() * sqrt((double)p0[4 * i]));
    }
    {
        anglestate_real landmarks[6];
        for (i = 0; i < 6; ++i) {
            landmarks[i] = (anglestate_real)LANDMARKS[i];
        }
        status = anglestate_angular_ekf_init(&ekf, 3, landmarks, start, p0, (anglestate_real)BEARING_SIGMA,
                                             (anglestate_real)GATE, EPSILON, 0);
    }
    if (status != ANGLESTATE_OK) {
        return fail(0, "init failed");
    }
    for (k = 0; k < steps; ++k) {
        const long in_period = k % GAP_PERIOD;
        const int gap = in_period >= GAP_PERIOD - GAP_LENGTH
                        || (k >= steps / 2 && k < steps / 2 + LONG_GAP);
        for (i = 0; i < 3; ++i) {
            delta[i] = (anglestate_real)(true_delta[i] + ODOMETRY_SIGMA * gaussian());
        }
        status = anglestate_angular_ekf_predict(&ekf, delta, q);
        if (status != ANGLESTATE_OK) {
            return fail(k, "predict failed");
        }
        true_pose(k + 1, next_truth);
        memcpy(truth, next_truth, sizeof truth);
        if (gap) {
            ++gap_steps;
            ++silence;
        } else if (k % DETECT_EVERY == DETECT_EVERY - 1) {
            const int landmark = (int)(detections % 3);
            double z = true_bearing(truth, landmark) + BEARING_SIGMA * gaussian();
            const int outlier = detections % OUTLIER_EVERY == OUTLIER_EVERY / 2;
            if (outlier) {
                z += (uniform() < 0.5 ? -1.0 : 1.0) * (0.1 + (3.141592653589793 - 0.1) * uniform());
            }
            status = anglestate_angular_ekf_update(&ekf, landmark, (anglestate_real)z, &accepted);
            if (status != ANGLESTATE_OK) {
                return fail(k, "update failed");
            }
            ++detections;
            if (outlier) {
                ++outliers;
                outliers_rejected += !accepted;
            } else {
                rejected += !accepted;
            }
            longest_silence = silence > longest_silence ? silence : longest_silence;
            silence = 0;
        }
        if (k % INJECT_EVERY == INJECT_EVERY - 1 && (status = inject(&ekf, k)) != 0) {
            return status;
        }
        if ((problem = check_matrix(ekf.covariance, 0)) != 0) {
            return fail(k, problem);
        }
        status = anglestate_angular_ekf_pose(&ekf, pose, pose_covariance);
        if (status != ANGLESTATE_OK) {
            return fail(k, "pose failed");
        }
        if ((problem = check_matrix(pose_covariance, 1)) != 0) {
            return fail(k, problem);
        }
        for (i = 0; i < 3; ++i) {
            error[i] = (double)pose[i] - truth[i];
        }
        error[2] -= 6.283185307179586 * ceil((error[2] - 3.141592653589793) / 6.283185307179586);
        if (k >= 1000) { /* after a warm-up of 10 s */
            const double value = nees(error, pose_covariance);
            const double position = sqrt(error[0] * error[0] + error[1] * error[1]);
            nees_sum += value;
            nees_max = fmax(nees_max, value);
            nees_above += value > 16.26623619623813; /* chi2 3 dof, 0.999 */
            ++nees_count;
            error_sum += position * position;
            error_max = fmax(error_max, position);
            heading_error_max = fmax(heading_error_max, fabs(error[2]));
        }
    }
    printf("steps %ld\n", steps);
    printf("detections %ld\n", detections);
    printf("outliers %ld\n", outliers);
    printf("outliers_rejected %ld\n", outliers_rejected);
    printf("inliers_rejected %ld\n", rejected);
    printf("gap_steps %ld\n", gap_steps);
    printf("longest_silence_steps %ld\n", longest_silence);
    printf("bad_inputs_refused %ld\n", injected);
    printf("nees_mean %.6g\n", nees_sum / (double)nees_count);
    printf("nees_max %.6g\n", nees_max);
    printf("nees_above_999 %.6g\n", (double)nees_above / (double)nees_count);
    printf("position_rmse %.6g\n", sqrt(error_sum / (double)nees_count));
    printf("position_error_max %.6g\n", error_max);
    printf("heading_error_max %.6g\n", heading_error_max);
    printf("min_eigenvalue %.6g\n", min_eigen);
    printf("max_eigenvalue %.6g\n", max_eigen);
    printf("min_eigenvalue_ratio %.6g\n", min_ratio);
    printf("min_pose_eigenvalue %.6g\n", min_pose_eigen);
    printf("max_pose_eigenvalue %.6g\n", max_pose_eigen);
    return 0;
}
