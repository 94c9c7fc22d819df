/* Shared by the hostile-case driver (hostile_driver.c), the libFuzzer harnesses
 * (fuzz_triangulate.c, fuzz_filter.c) and the standalone fuzz driver (fuzz_main.c):
 * run one triangulation case or one filter operation on the generated C and the C filter,
 * and check the documented contract. A broken contract returns a message (the callers
 * print it and exit or abort); NULL means the case is fine. C99, no heap.
 *
 * Inputs are doubles whatever the build (a float build converts them, so that +-1e300
 * becomes +-inf in float, as a float caller would get). Outputs are doubles too.
 */
#ifndef ANGLESTATE_FUZZ_HARNESS_H
#define ANGLESTATE_FUZZ_HARNESS_H

#include <limits.h>
#include <math.h>
#include <string.h>

#include "anglestate.h"
#include "anglestate_angular_ekf.h"

/* ---- record layouts ------------------------------------------------------------------ */

/* Triangulation case: bearings[3], landmarks[6], sigma[3], epsilon, delta[3]. */
#define HARNESS_CASE_IN 16
/* status (triangulate, triangulate_eps, with_jacobian, covariance_eps, bias_eps),
 * pose[3], pose_eps[3], pose_j[3], jacobian[9], covariance[9], bias[3],
 * predict kernel bearings_next[3] and reliability[1]. */
#define HARNESS_CASE_OUT 43

/* Filter operation: code, then up to 23 arguments.
 *   0 init     landmarks[6] pose[3] covariance[9] sigma gate epsilon count
 *   1 predict  delta[3] covariance[9]
 *   2 update   landmark bearing
 *   3 pose
 *   4 NULL-pointer probes (every function with NULL arguments) */
#define HARNESS_OP_IN 24
/* status, accepted, state changed, bearings[3], covariance[9], pose status, pose[3],
 * pose covariance[9] */
#define HARNESS_OP_OUT 28

#ifdef ANGLESTATE_USE_FLOAT
#define HARNESS_SYMMETRY 1e-5
#define HARNESS_EPS 1.1920928955078125e-07
#else
#define HARNESS_SYMMETRY 1e-12
#define HARNESS_EPS 2.220446049250313e-16
#endif

/* The floor-mod wrap a - 2 pi ceil((a - pi) / 2 pi) lands in (-pi, pi] up to its own
 * rounding: wrap_angle(13 pi) is pi + 3.6e-15 (see tests/fuzz/README.md). The slack
 * allowed beyond +-pi for an angle computed from inputs of magnitude up to `largest`. */
static inline double harness_wrap_slack(double largest)
{
    return 8.0 * HARNESS_EPS * (largest + 4.0);
}

static inline anglestate_real harness_real(double x)
{
    /* Annex F: out-of-range doubles become +-inf in float. */
    return (anglestate_real)x;
}

static inline int harness_int(double x)
{
    /* A landmark index or count from a double, without the undefined conversion of an
     * out-of-range value: clamp first (NaN -> INT_MIN). */
    if (!(x >= (double)INT_MIN)) {
        return INT_MIN;
    }
    if (x > (double)INT_MAX) {
        return INT_MAX;
    }
    return (int)x;
}

static inline int harness_all_finite(const anglestate_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(v[i])) {
            return 0;
        }
    }
    return 1;
}

static inline int harness_all_nan(const anglestate_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isnan(v[i])) {
            return 0;
        }
    }
    return 1;
}

static inline void harness_out(double *out, const anglestate_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        out[i] = (double)v[i];
    }
}

/* The outputs of one checked call agree with its status. */
static inline const char *harness_status_outputs(int status, const anglestate_real *a, int na,
                                          const anglestate_real *b, int nb)
{
    if (status < ANGLESTATE_OK || status > ANGLESTATE_ERR_ARGUMENT) {
        return "status outside 0..3";
    }
    if (status == ANGLESTATE_OK) {
        if (!harness_all_finite(a, na) || (b != 0 && !harness_all_finite(b, nb))) {
            return "ANGLESTATE_OK with a non-finite output";
        }
    } else if (!harness_all_nan(a, na) || (b != 0 && !harness_all_nan(b, nb))) {
        return "an error status with an output that is not NaN";
    }
    return 0;
}

/* The documented precheck: NONFINITE for any non-finite input, then ARGUMENT for a bad
 * epsilon, a negative sigma or a bearing beyond ANGLESTATE_MAX_ANGLE, else OK or SINGULAR. */
static inline const char *harness_expected_status(int status, int nonfinite, int bad_argument)
{
    if (nonfinite) {
        return status == ANGLESTATE_ERR_NONFINITE ? 0 : "a non-finite input without ANGLESTATE_ERR_NONFINITE";
    }
    if (status == ANGLESTATE_ERR_NONFINITE) {
        return "ANGLESTATE_ERR_NONFINITE for finite inputs";
    }
    if (bad_argument) {
        return status == ANGLESTATE_ERR_ARGUMENT ? 0 : "a bad epsilon or sigma without ANGLESTATE_ERR_ARGUMENT";
    }
    return status == ANGLESTATE_ERR_ARGUMENT ? "ANGLESTATE_ERR_ARGUMENT for good arguments" : 0;
}

static inline const char *harness_triangulate_case(const double in[HARNESS_CASE_IN], double out[HARNESS_CASE_OUT])
{
    anglestate_real bearings[3], landmarks[6], sigma[3], delta[3], epsilon;
    anglestate_real pose[3], pose_eps[3], pose_j[3], jacobian[9], covariance[9], bias[3];
    anglestate_real scratch_pose[3], scratch9[9], scratch9b[9], scratch1[1], next[3], reliability[1];
    int status[5], i, nonfinite, sigma_nonfinite, bad_epsilon, negative_sigma, huge_bearing;
    const char *problem;
    double largest = 0.0;
    for (i = 0; i < 3; ++i) {
        bearings[i] = harness_real(in[i]);
        sigma[i] = harness_real(in[9 + i]);
        delta[i] = harness_real(in[13 + i]);
    }
    for (i = 0; i < 6; ++i) {
        landmarks[i] = harness_real(in[3 + i]);
    }
    epsilon = harness_real(in[12]);

    status[0] = anglestate_triangulate(bearings, landmarks, pose);
    status[1] = anglestate_triangulate_eps(bearings, landmarks, ANGLESTATE_SINGULAR_EPSILON, pose_eps);
    status[2] = anglestate_triangulate_with_jacobian_eps(bearings, landmarks, epsilon, pose_j, jacobian);
    status[3] = anglestate_pose_covariance_eps(bearings, landmarks, sigma, epsilon, covariance);
    status[4] = anglestate_pose_bias_eps(bearings, landmarks, sigma, epsilon, bias);

    /* The unchecked kernels must not misbehave either (whatever they compute). */
    anglestate_triangulate_kernel(bearings, landmarks, scratch_pose, scratch1);
    anglestate_triangulate_total_kernel(bearings, landmarks, scratch_pose, scratch1);
    anglestate_triangulate_font_llagunes_kernel(bearings, landmarks, scratch_pose);
    anglestate_pose_hessian_diagonal_kernel(bearings, landmarks, scratch9, scratch1);
    anglestate_pose_covariance_kernel(bearings, landmarks, sigma, scratch9, scratch1);
    anglestate_pose_bias_kernel(bearings, landmarks, sigma, scratch_pose, scratch1);
    anglestate_angular_state_predict_kernel(bearings, landmarks, delta, next, scratch9, scratch9b,
                                            reliability);
    anglestate_pose_compose_kernel(bearings, delta, scratch_pose, scratch9, scratch9b);
    anglestate_bearing_to_landmark_kernel(bearings, landmarks, scratch1, scratch_pose);
    anglestate_omniwheel_displacement_kernel(bearings, sigma, landmarks, scratch_pose, scratch9, scratch9b);
    anglestate_omniwheel_twist_kernel(bearings, sigma, scratch_pose);
    anglestate_omniwheel_wheel_rates_kernel(bearings, sigma, scratch_pose);

    for (i = 0; i < 5; ++i) {
        out[i] = (double)status[i];
    }
    harness_out(out + 5, pose, 3);
    harness_out(out + 8, pose_eps, 3);
    harness_out(out + 11, pose_j, 3);
    harness_out(out + 14, jacobian, 9);
    harness_out(out + 23, covariance, 9);
    harness_out(out + 32, bias, 3);
    harness_out(out + 35, next, 3);
    harness_out(out + 38, reliability, 1);
    for (i = 39; i < HARNESS_CASE_OUT; ++i) {
        out[i] = 0.0;
    }

    nonfinite = !harness_all_finite(bearings, 3) || !harness_all_finite(landmarks, 6);
    sigma_nonfinite = !harness_all_finite(sigma, 3);
    bad_epsilon = !(epsilon > 0) || !isfinite(epsilon);
    negative_sigma = sigma[0] < 0 || sigma[1] < 0 || sigma[2] < 0;
    huge_bearing = anglestate_fabs(bearings[0]) > ANGLESTATE_MAX_ANGLE
                   || anglestate_fabs(bearings[1]) > ANGLESTATE_MAX_ANGLE
                   || anglestate_fabs(bearings[2]) > ANGLESTATE_MAX_ANGLE;
    if ((problem = harness_status_outputs(status[0], pose, 3, 0, 0)) != 0
        || (problem = harness_status_outputs(status[1], pose_eps, 3, 0, 0)) != 0
        || (problem = harness_status_outputs(status[2], pose_j, 3, jacobian, 9)) != 0
        || (problem = harness_status_outputs(status[3], covariance, 9, 0, 0)) != 0
        || (problem = harness_status_outputs(status[4], bias, 3, 0, 0)) != 0) {
        return problem;
    }
    if ((problem = harness_expected_status(status[0], nonfinite, huge_bearing)) != 0
        || (problem = harness_expected_status(status[2], nonfinite, bad_epsilon || huge_bearing)) != 0
        || (problem = harness_expected_status(status[3], nonfinite || sigma_nonfinite,
                                              bad_epsilon || negative_sigma || huge_bearing)) != 0
        || (problem = harness_expected_status(status[4], nonfinite || sigma_nonfinite,
                                              bad_epsilon || negative_sigma || huge_bearing)) != 0) {
        return problem;
    }
    if (status[0] != status[1] || memcmp(pose, pose_eps, sizeof pose) != 0) {
        return "anglestate_triangulate differs from _eps with ANGLESTATE_SINGULAR_EPSILON";
    }
    for (i = 0; i < 3; ++i) {
        largest = fmax(largest, fabs((double)bearings[i]));
    }
    /* The heading is wrapped to (-pi, pi] (to rounding) while the bearings still carry an
     * angle. */
    if (status[0] == ANGLESTATE_OK && largest < 1e15
        && !(fabs((double)pose[2]) <= 3.141592653589793 + harness_wrap_slack(largest))) {
        return "a heading outside (-pi, pi]";
    }
    if (status[3] == ANGLESTATE_OK) {
        double scale = 0.0;
        for (i = 0; i < 9; ++i) {
            scale = fmax(scale, fabs((double)covariance[i]));
        }
        for (i = 0; i < 3; ++i) {
            int j;
            if (covariance[4 * i] < 0) {
                return "a covariance with a negative variance";
            }
            for (j = 0; j < 3; ++j) {
                if (fabs((double)covariance[3 * i + j] - (double)covariance[3 * j + i]) > HARNESS_SYMMETRY * scale) {
                    return "a covariance that is not symmetric";
                }
            }
        }
    }
    return 0;
}

/* ---- the filter ------------------------------------------------------------------------ */

static inline void harness_state_out(const anglestate_angular_ekf *ekf, double *out)
{
    harness_out(out, ekf->bearings, 3);
    harness_out(out + 3, ekf->covariance, 9);
}

/* An angle (initial heading, heading change, bearing) beyond ANGLESTATE_MAX_ANGLE cannot
 * be wrapped: the filter must refuse it (as Python's filters.MAX_ANGLE), and refuse an
 * update that would move a state bearing that far. */
static inline int harness_angle_too_big(anglestate_real angle)
{
    return !(anglestate_fabs(angle) <= ANGLESTATE_MAX_ANGLE);
}

static inline const char *harness_check_state(const anglestate_angular_ekf *ekf)
{
    int i, j;
    if (!harness_all_finite(ekf->bearings, 3) || !harness_all_finite(ekf->covariance, 9)) {
        return "a state that is not finite after ANGLESTATE_OK";
    }
    for (i = 0; i < 3; ++i) {
        if (!(fabs((double)ekf->bearings[i]) <= 3.141592653589793 + harness_wrap_slack((double)ANGLESTATE_MAX_ANGLE))) {
            return "a state bearing not wrapped to (-pi, pi]";
        }
        for (j = 0; j < 3; ++j) {
            if (ekf->covariance[3 * i + j] != ekf->covariance[3 * j + i]) {
                return "a state covariance that is not symmetric";
            }
        }
    }
    return 0;
}

/* NULL pointers: ANGLESTATE_ERR_ARGUMENT everywhere, no crash, nothing written. */
static inline const char *harness_null_probes(anglestate_angular_ekf *ekf)
{
    const anglestate_real good3[3] = {ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0)};
    const anglestate_real eye[9] = {ANGLESTATE_R(1e-6), 0, 0, 0, ANGLESTATE_R(1e-6), 0, 0, 0, ANGLESTATE_R(1e-6)};
    const anglestate_real lm[6] = {ANGLESTATE_R(0.0), ANGLESTATE_R(4.0), ANGLESTATE_R(-3.5),
                                   ANGLESTATE_R(-2.0), ANGLESTATE_R(3.5), ANGLESTATE_R(-2.0)};
    anglestate_real pose[3], pose_covariance[9];
    int accepted = 7;
    if (anglestate_angular_ekf_init(0, 3, lm, good3, eye, ANGLESTATE_R(1e-3), 0, ANGLESTATE_R(1e-4), 0) != ANGLESTATE_ERR_ARGUMENT
        || anglestate_angular_ekf_init(ekf, 3, 0, good3, eye, ANGLESTATE_R(1e-3), 0, ANGLESTATE_R(1e-4), 0) != ANGLESTATE_ERR_ARGUMENT
        || anglestate_angular_ekf_init(ekf, 3, lm, 0, eye, ANGLESTATE_R(1e-3), 0, ANGLESTATE_R(1e-4), 0) != ANGLESTATE_ERR_ARGUMENT
        || anglestate_angular_ekf_init(ekf, 3, lm, good3, 0, ANGLESTATE_R(1e-3), 0, ANGLESTATE_R(1e-4), 0) != ANGLESTATE_ERR_ARGUMENT
        || anglestate_angular_ekf_predict(0, good3, eye) != ANGLESTATE_ERR_ARGUMENT
        || anglestate_angular_ekf_predict(ekf, 0, eye) != ANGLESTATE_ERR_ARGUMENT
        || anglestate_angular_ekf_predict(ekf, good3, 0) != ANGLESTATE_ERR_ARGUMENT
        || anglestate_angular_ekf_update(0, 0, ANGLESTATE_R(0.0), &accepted) != ANGLESTATE_ERR_ARGUMENT
        || accepted != 0
        || anglestate_angular_ekf_pose(0, pose, pose_covariance) != ANGLESTATE_ERR_ARGUMENT
        || !harness_all_nan(pose, 3) || !harness_all_nan(pose_covariance, 9)) {
        return "a NULL pointer not refused with ANGLESTATE_ERR_ARGUMENT";
    }
    return 0;
}

/* The landmarks of an init record: its three (a[0..5]), then, for a count above 3,
 * landmark k >= 3 at (100 + 10 k, 100 + 7 k) m (tests/test_hostile_c.py's _landmarks). */
static inline void harness_landmarks(const anglestate_real a[6], anglestate_real *landmarks)
{
    int k;
    for (k = 0; k < 6; ++k) {
        landmarks[k] = a[k];
    }
    for (k = 3; k < ANGLESTATE_MAX_LANDMARKS; ++k) {
        landmarks[2 * k] = (anglestate_real)(100 + 10 * k);
        landmarks[2 * k + 1] = (anglestate_real)(100 + 7 * k);
    }
}

/* One filter operation op[0]: 0 init (landmarks op[1..6] (see harness_landmarks), pose
 * op[7..9], covariance op[10..18], sigma, gate, epsilon op[19..21], count op[22], mount
 * (0.2, 0.05, op[23]) or NULL when op[23] is 0), 1 predict, 2 update, 3 pose only, else
 * the NULL probes. */
static inline const char *harness_filter_op(anglestate_angular_ekf *ekf, const double op[HARNESS_OP_IN],
                                     double out[HARNESS_OP_OUT])
{
    anglestate_angular_ekf before;
    anglestate_real a[23], pose[3], pose_covariance[9], landmarks[2 * ANGLESTATE_MAX_LANDMARKS];
    anglestate_real mount[3] = {ANGLESTATE_R(0.2), ANGLESTATE_R(0.05), ANGLESTATE_R(0.0)};
    int code = harness_int(op[0]), status = ANGLESTATE_OK, accepted = 0, pose_status, i;
    const char *problem = 0;
    for (i = 0; i < 23; ++i) {
        a[i] = harness_real(op[1 + i]);
    }
    memcpy(&before, ekf, sizeof before);
    switch (code) {
    case 0:
        harness_landmarks(a, landmarks);
        mount[2] = a[22];
        status = anglestate_angular_ekf_init(ekf, harness_int(op[22]), landmarks, a + 6, a + 9, a[18], a[19], a[20],
                                             a[22] != ANGLESTATE_R(0.0) ? mount : 0);
        if (status == ANGLESTATE_OK && harness_angle_too_big(a[8])) {
            return "init accepted a heading beyond ANGLESTATE_MAX_ANGLE";
        }
        break;
    case 1:
        status = anglestate_angular_ekf_predict(ekf, a, a + 3);
        if (status == ANGLESTATE_OK && harness_angle_too_big(a[2])) {
            return "predict accepted a heading change beyond ANGLESTATE_MAX_ANGLE";
        }
        break;
    case 2:
        accepted = -1;
        status = anglestate_angular_ekf_update(ekf, harness_int(op[1]), a[1], &accepted);
        if (status == ANGLESTATE_OK && harness_angle_too_big(a[1])) {
            return "update accepted a bearing beyond ANGLESTATE_MAX_ANGLE";
        }
        if (accepted != 0 && accepted != 1) {
            return "update left *accepted neither 0 nor 1";
        }
        if (status != ANGLESTATE_OK && accepted != 0) {
            return "update failed but set *accepted";
        }
        if (status == ANGLESTATE_OK && accepted == 0) {
            anglestate_angular_ekf gated = before; /* a gated-out update keeps its NIS and S, nothing else */
            gated.last_nis = ekf->last_nis;
            gated.last_variance = ekf->last_variance;
            if (memcmp(&gated, ekf, sizeof gated) != 0) {
                return "a gated-out update changed the state";
            }
        }
        break;
    case 3:
        break;
    default:
        problem = harness_null_probes(ekf);
        if (problem == 0 && memcmp(&before, ekf, sizeof before) != 0) {
            problem = "a NULL-pointer call changed the state";
        }
        break;
    }
    if (problem != 0) {
        return problem;
    }
    if (status < ANGLESTATE_OK || status > ANGLESTATE_ERR_COINCIDENT) {
        return "filter status outside the table of anglestate_common.h";
    }
    if (status != ANGLESTATE_OK && memcmp(&before, ekf, sizeof before) != 0) {
        return "an error status but the filter changed";
    }
    pose_status = anglestate_angular_ekf_pose(ekf, pose, pose_covariance);
    if (memcmp(&before, ekf, sizeof before) != 0 && status != ANGLESTATE_OK) {
        return "anglestate_angular_ekf_pose changed the filter";
    }
    if (pose_status == ANGLESTATE_OK ? !(harness_all_finite(pose, 3) && harness_all_finite(pose_covariance, 9))
                                     : !(harness_all_nan(pose, 3) && harness_all_nan(pose_covariance, 9))) {
        return "pose outputs disagree with the pose status";
    }
    out[0] = (double)status;
    out[1] = (double)accepted;
    out[2] = memcmp(&before, ekf, sizeof before) != 0 ? 1.0 : 0.0;
    harness_state_out(ekf, out + 3);
    out[15] = (double)pose_status;
    harness_out(out + 16, pose, 3);
    harness_out(out + 19, pose_covariance, 9);
    if (ekf->count >= 3 && (code == 1 || code == 2 || code == 0) && status == ANGLESTATE_OK) {
        return harness_check_state(ekf);
    }
    return 0;
}

#endif /* ANGLESTATE_FUZZ_HARNESS_H */
