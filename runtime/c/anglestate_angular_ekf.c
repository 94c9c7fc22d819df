/* Hand-written angular-state EKF on the generated kernels; see anglestate_angular_ekf.h.
 * Computes what runtime/filters.py's AngularStateEKF computes (F P F^T + G Sigma G^T, the
 * Joseph form, J P J^T, all symmetric), so that a double build agrees with the Python
 * filter to rounding; the products exploit the structure (symmetric results evaluated
 * once per pair, the rank-one Joseph form of a unit measurement row). */
#include "anglestate_angular_ekf.h"

#include <string.h>

#define EKF_MAX ANGLESTATE_EKF_MAX_LANDMARKS

size_t anglestate_angular_ekf_size(void)
{
    return sizeof(anglestate_angular_ekf);
}

/* ---- small helpers (no state) ---------------------------------------------------- */

/* Nonzero when every value is finite: x - x is 0 for a finite x and NaN otherwise, so the
 * sum is 0 exactly when all are (branch-free; folded only under -ffinite-math-only). */
static int ekf_all_finite(const anglestate_real *values, int n)
{
    anglestate_real zero = ANGLESTATE_R(0.0);
    int i;
    for (i = 0; i < n; ++i) {
        zero += values[i] - values[i];
    }
    return zero == ANGLESTATE_R(0.0);
}

static void ekf_fill_nan(anglestate_real *values, int n)
{
    int i;
    if (values == 0) {
        return;
    }
    for (i = 0; i < n; ++i) {
        values[i] = (anglestate_real)NAN;
    }
}

static void ekf_copy(anglestate_real *to, const anglestate_real *from, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        to[i] = from[i];
    }
}

/* m (n x n) <- 0.5 (m + m^T), in place. */
static inline void ekf_symmetrize(anglestate_real *m, int n)
{
    int i, j;
    for (i = 0; i < n; ++i) {
        for (j = i + 1; j < n; ++j) {
            const anglestate_real mean = ANGLESTATE_R(0.5) * (m[i * n + j] + m[j * n + i]);
            m[i * n + j] = mean;
            m[j * n + i] = mean;
        }
    }
}

/* c (rows x rows) += a (rows x inner) b a^T, b (inner x inner) symmetric, all row-major:
 * (a b) once, then each pair i <= j once and mirrored, so c stays exactly symmetric. */
static inline void ekf_add_sandwich(const anglestate_real *a, const anglestate_real *b, anglestate_real *c,
                                    int rows, int inner)
{
    anglestate_real ab[EKF_MAX * EKF_MAX];
    int i, j, k;
    for (i = 0; i < rows; ++i) {
        for (j = 0; j < inner; ++j) {
            anglestate_real sum = ANGLESTATE_R(0.0);
            for (k = 0; k < inner; ++k) {
                sum += a[i * inner + k] * b[k * inner + j];
            }
            ab[i * inner + j] = sum;
        }
    }
    for (i = 0; i < rows; ++i) {
        for (j = i; j < rows; ++j) {
            anglestate_real sum = ANGLESTATE_R(0.0);
            for (k = 0; k < inner; ++k) {
                sum += ab[i * inner + k] * a[j * inner + k];
            }
            c[i * rows + j] += sum;
            if (j != i) {
                c[j * rows + i] = c[i * rows + j];
            }
        }
    }
}

/* c (rows x rows) = a b a^T (see ekf_add_sandwich). */
static inline void ekf_sandwich(const anglestate_real *a, const anglestate_real *b, anglestate_real *c,
                                int rows, int inner)
{
    int i;
    for (i = 0; i < rows * rows; ++i) {
        c[i] = ANGLESTATE_R(0.0);
    }
    ekf_add_sandwich(a, b, c, rows, inner);
}

/* A 3x3 covariance as Python's _covariance checks it: finite (ANGLESTATE_ERR_NONFINITE),
 * symmetric and positive semidefinite to ANGLESTATE_EKF_COVARIANCE_TOLERANCE relative to
 * max |m_ij| (ANGLESTATE_ERR_COVARIANCE). The symmetrized matrix goes to out. The PSD
 * test is an LDL^T factorization of m / scale + tol I (pivots > 0 exactly when the lowest
 * eigenvalue of m is above -tol * scale). */
static int ekf_check_covariance(const anglestate_real m[9], anglestate_real out[9])
{
    const anglestate_real tol = ANGLESTATE_EKF_COVARIANCE_TOLERANCE;
    anglestate_real scale = ANGLESTATE_R(0.0);
    anglestate_real asymmetry = ANGLESTATE_R(0.0);
    anglestate_real a[9];
    anglestate_real d0, d1, d2, l10, l20, l21;
    int i, j;
    if (!ekf_all_finite(m, 9)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            scale = anglestate_fmax(scale, anglestate_fabs(m[3 * i + j]));
            asymmetry = anglestate_fmax(asymmetry, anglestate_fabs(m[3 * i + j] - m[3 * j + i]));
        }
    }
    ekf_copy(out, m, 9);
    ekf_symmetrize(out, 3);
    if (scale == ANGLESTATE_R(0.0)) {
        return ANGLESTATE_OK; /* the zero matrix */
    }
    if (!(asymmetry <= tol * scale)) {
        return ANGLESTATE_ERR_COVARIANCE;
    }
    for (i = 0; i < 9; ++i) {
        a[i] = out[i] / scale; /* |a_ij| <= 1: no overflow below */
    }
    a[0] += tol;
    a[4] += tol;
    a[8] += tol;
    d0 = a[0];
    if (!(d0 > ANGLESTATE_R(0.0))) {
        return ANGLESTATE_ERR_COVARIANCE;
    }
    l10 = a[3] / d0;
    l20 = a[6] / d0;
    d1 = a[4] - l10 * a[3];
    if (!(d1 > ANGLESTATE_R(0.0))) {
        return ANGLESTATE_ERR_COVARIANCE;
    }
    l21 = (a[7] - l20 * a[3]) / d1;
    d2 = a[8] - l20 * a[6] - l21 * l21 * d1;
    if (!(d2 > ANGLESTATE_R(0.0))) {
        return ANGLESTATE_ERR_COVARIANCE;
    }
    return ANGLESTATE_OK;
}

/* Python's _singular: |D| <= epsilon l^2, i.e. not (reliability * threshold < 1) with
 * threshold = epsilon l^2; true for NaN. */
static int ekf_singular(anglestate_real reliability, anglestate_real threshold)
{
    return !(reliability * threshold < ANGLESTATE_R(1.0));
}

/* Pose and J P J^T of bearings with covariance (n x n), or ANGLESTATE_ERR_SINGULAR. */
static int ekf_triangulate(const anglestate_real *bearings, const anglestate_real *covariance,
                           const anglestate_real *landmarks, int n, anglestate_real threshold,
                           anglestate_real pose[3], anglestate_real pose_covariance[9])
{
    anglestate_real jacobian[9];
    anglestate_real reliability[1];
    anglestate_triangulate_with_jacobian_kernel(bearings, landmarks, pose, jacobian, reliability);
    if (ekf_singular(reliability[0], threshold) || !ekf_all_finite(jacobian, 9)
        || !ekf_all_finite(pose, 3)) {
        return ANGLESTATE_ERR_SINGULAR;
    }
    ekf_sandwich(jacobian, covariance, pose_covariance, 3, n);
    if (!ekf_all_finite(pose_covariance, 9)) {
        return ANGLESTATE_ERR_SINGULAR;
    }
    return ANGLESTATE_OK;
}

/* Python's _clear_of_circle: the pose is more than `margin` standard deviations (first
 * order, of the position covariance c) from the circle through the landmarks, g^2 >
 * margin^2 grad g^T C grad g with g(p) = alpha ux + beta uy + gamma |u|^2, u = p - landmark 1. */
static int ekf_clear_of_circle(const anglestate_real circle[5], const anglestate_real pose[3],
                               const anglestate_real c[9], anglestate_real margin)
{
    const anglestate_real ux = pose[0] - circle[0], uy = pose[1] - circle[1];
    const anglestate_real g = circle[2] * ux + circle[3] * uy + circle[4] * (ux * ux + uy * uy);
    const anglestate_real gx = circle[2] + ANGLESTATE_R(2.0) * circle[4] * ux;
    const anglestate_real gy = circle[3] + ANGLESTATE_R(2.0) * circle[4] * uy;
    const anglestate_real spread = gx * gx * c[0] + ANGLESTATE_R(2.0) * gx * gy * c[1] + gy * gy * c[4];
    return g * g > margin * margin * spread;
}

/* An angular result that may be kept: triangulable and clear of the circle (enter
 * margin); its pose and J P J^T go to p and c (kept as the filter's pose when committed). */
static int ekf_angular_ok(const anglestate_angular_ekf *ekf, const anglestate_real *bearings,
                          const anglestate_real *covariance, anglestate_real p[3], anglestate_real c[9])
{
    if (ekf_triangulate(bearings, covariance, ekf->landmarks, ekf->count, ekf->singular_threshold, p, c)
        != ANGLESTATE_OK) {
        return 0;
    }
    return ekf_clear_of_circle(ekf->circle, p, c, ekf->margin_enter);
}

/* Python's _commit_pose: store a pose-mode result (bearings = those of the pose,
 * covariance H C H^T) and go back to the angular state when clear of the circle (leave
 * margin). Returns nonzero (nothing stored) when a result is not finite. */
static int ekf_commit_pose(anglestate_angular_ekf *ekf, const anglestate_real pose[3],
                           const anglestate_real covariance[9])
{
    anglestate_real bearings[EKF_MAX], h[EKF_MAX * 3], transformed[EKF_MAX * EKF_MAX];
    anglestate_real p[3], c[9];
    int i, n = ekf->count, mode = ANGLESTATE_EKF_POSE_MODE;
    for (i = 0; i < n; ++i) {
        anglestate_bearing_to_landmark_kernel(pose, &ekf->landmarks[2 * i], &bearings[i], &h[3 * i]);
    }
    ekf_sandwich(h, covariance, transformed, n, 3);
    if (!ekf_all_finite(pose, 3) || !ekf_all_finite(covariance, 9) || !ekf_all_finite(bearings, n)
        || !ekf_all_finite(transformed, n * n)) {
        return 1;
    }
    if (ekf_clear_of_circle(ekf->circle, pose, covariance, ekf->margin_leave)
        && ekf_triangulate(bearings, transformed, ekf->landmarks, n, ekf->singular_threshold, p, c)
               == ANGLESTATE_OK
        && ekf_clear_of_circle(ekf->circle, p, c, ekf->margin_leave)) {
        mode = ANGLESTATE_EKF_BEARING_MODE;
    }
    ekf_copy(ekf->bearings, bearings, n);
    ekf_copy(ekf->covariance, transformed, n * n);
    ekf->mode = mode;
    if (mode == ANGLESTATE_EKF_POSE_MODE) {
        ekf_copy(ekf->pose, pose, 3);
        ekf_copy(ekf->pose_covariance, covariance, 9);
    } else { /* the triangulation of the new bearings, as every angular step keeps it */
        ekf_copy(ekf->pose, p, 3);
        ekf_copy(ekf->pose_covariance, c, 9);
    }
    return 0;
}

/* ---- the filter ------------------------------------------------------------------ */

int anglestate_angular_ekf_init(anglestate_angular_ekf *ekf, int count,
                                const anglestate_real *landmarks,
                                const anglestate_real pose[3],
                                const anglestate_real pose_covariance[9],
                                anglestate_real bearing_sigma, anglestate_real gate_threshold,
                                anglestate_real epsilon)
{
    anglestate_angular_ekf next;
    anglestate_real covariance[9];
    anglestate_real h[EKF_MAX * 3];
    anglestate_real check_pose[3];
    anglestate_real check_covariance[9];
    anglestate_real scale;
    int status, i;
    /* Zeroed first so that padding and unused tail entries are deterministic bytes. */
    memset(&next, 0, sizeof next);
    if (ekf == 0 || landmarks == 0 || pose == 0 || pose_covariance == 0) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (count != 3 || count > EKF_MAX) {
        return ANGLESTATE_ERR_ARGUMENT; /* the three-landmark triangulation needs 3 */
    }
    if (!ekf_all_finite(landmarks, 2 * count) || !ekf_all_finite(pose, 3)
        || !isfinite(bearing_sigma) || !isfinite(gate_threshold)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!(bearing_sigma > ANGLESTATE_R(0.0))) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (!(epsilon > ANGLESTATE_R(0.0)) || !isfinite(epsilon)
        || !(anglestate_fabs(pose[2]) <= ANGLESTATE_MAX_ANGLE)) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    next.bearing_variance = bearing_sigma * bearing_sigma;
    if (!(next.bearing_variance > ANGLESTATE_R(0.0)) || !isfinite(next.bearing_variance)) {
        return ANGLESTATE_ERR_ARGUMENT; /* sigma^2 underflows or overflows */
    }
    status = ekf_check_covariance(pose_covariance, covariance);
    if (status != ANGLESTATE_OK) {
        return status;
    }
    if (!anglestate_distinct_landmarks(landmarks, &scale)) { /* and scale = l^2 */
        return ANGLESTATE_ERR_SINGULAR;
    }

    next.count = count;
    ekf_copy(next.landmarks, landmarks, 2 * count);
    next.gate_threshold = gate_threshold;
    next.epsilon = epsilon;
    next.singular_threshold = epsilon * scale; /* +inf if l^2 overflowed: always singular */
    {   /* Python's _circle_form */
        const anglestate_real bx = landmarks[2] - landmarks[0], by = landmarks[3] - landmarks[1];
        const anglestate_real cx = landmarks[4] - landmarks[0], cy = landmarks[5] - landmarks[1];
        const anglestate_real b2 = bx * bx + by * by, c2 = cx * cx + cy * cy;
        next.circle[0] = landmarks[0];
        next.circle[1] = landmarks[1];
        next.circle[2] = by * c2 - cy * b2;
        next.circle[3] = cx * b2 - bx * c2;
        next.circle[4] = bx * cy - by * cx;
    }
    next.margin_enter = ANGLESTATE_EKF_CIRCLE_MARGIN_ENTER;
    next.margin_leave = ANGLESTATE_EKF_CIRCLE_MARGIN_LEAVE;
    next.mode = ANGLESTATE_EKF_BEARING_MODE;

    /* theta_i and the rows of H = d theta / d pose. */
    for (i = 0; i < count; ++i) {
        anglestate_bearing_to_landmark_kernel(pose, &next.landmarks[2 * i], &next.bearings[i],
                                              &h[3 * i]);
    }
    ekf_sandwich(h, covariance, next.covariance, count, 3);
    if (!ekf_all_finite(next.bearings, count) || !ekf_all_finite(next.covariance, count * count)) {
        return ANGLESTATE_ERR_SINGULAR; /* the pose is on a landmark */
    }

    /* Refuse a singular start, as Python's __init__ does. */
    status = ekf_triangulate(next.bearings, next.covariance, next.landmarks, count,
                             next.singular_threshold, check_pose, check_covariance);
    if (status != ANGLESTATE_OK) {
        return status;
    }
    ekf_copy(next.pose, check_pose, 3); /* the triangulated state, kept */
    ekf_copy(next.pose_covariance, check_covariance, 9);
    if (!ekf_clear_of_circle(next.circle, check_pose, check_covariance, next.margin_enter)) {
        next.mode = ANGLESTATE_EKF_POSE_MODE; /* near the circle: start in pose mode */
        ekf_copy(next.pose, pose, 3);
        ekf_copy(next.pose_covariance, covariance, 9);
        next.pose[2] = anglestate_wrap_angle(pose[2]);
    }
    *ekf = next;
    return ANGLESTATE_OK;
}

int anglestate_angular_ekf_set_circle_margin(anglestate_angular_ekf *ekf, anglestate_real enter,
                                             anglestate_real leave)
{
    if (ekf == 0) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (!isfinite(enter) || !isfinite(leave)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!(ANGLESTATE_R(0.0) <= enter && enter <= leave)) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    ekf->margin_enter = enter;
    ekf->margin_leave = leave;
    return ANGLESTATE_OK;
}

int anglestate_angular_ekf_predict(anglestate_angular_ekf *ekf, const anglestate_real delta[3],
                                   const anglestate_real delta_covariance[9])
{
    anglestate_real sigma[9];
    anglestate_real bearings[EKF_MAX];
    anglestate_real f[EKF_MAX * EKF_MAX];
    anglestate_real g[EKF_MAX * 3];
    anglestate_real covariance[EKF_MAX * EKF_MAX];
    anglestate_real reliability[1];
    anglestate_real next[3], next_covariance[9], f3[9], g3[9];
    int status, n;
    if (ekf == 0 || delta == 0 || delta_covariance == 0) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    n = ekf->count;
    if (!ekf_all_finite(delta, 3)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!(anglestate_fabs(delta[2]) <= ANGLESTATE_MAX_ANGLE)) {
        return ANGLESTATE_ERR_ARGUMENT; /* a heading change that no angle type keeps */
    }
    status = ekf_check_covariance(delta_covariance, sigma);
    if (status != ANGLESTATE_OK) {
        return status;
    }
    if (ekf->mode == ANGLESTATE_EKF_BEARING_MODE) {
        int ok;
        anglestate_angular_state_predict_kernel(ekf->bearings, ekf->landmarks, delta, bearings, f, g,
                                                reliability);
        ok = !ekf_singular(reliability[0], ekf->singular_threshold) && ekf_all_finite(f, n * n)
             && ekf_all_finite(bearings, n) && ekf_all_finite(g, n * 3);
        if (ok) {
            /* F P F^T + G Sigma G^T, each pair once (symmetric by construction). */
            ekf_sandwich(f, ekf->covariance, covariance, n, n);
            ekf_add_sandwich(g, sigma, covariance, n, 3);
            ok = ekf_all_finite(covariance, n * n);
        }
        if (ok && ekf_angular_ok(ekf, bearings, covariance, next, next_covariance)) {
            ekf_copy(ekf->bearings, bearings, n);
            ekf_copy(ekf->covariance, covariance, n * n);
            ekf_copy(ekf->pose, next, 3);
            ekf_copy(ekf->pose_covariance, next_covariance, 9);
            return ANGLESTATE_OK;
        }
    }
    /* Pose mode, or an angular step that would end near the circle: pose <- pose (+) delta
     * from the current pose (in bearing mode the triangulation of the state, kept). */
    anglestate_pose_compose_kernel(ekf->pose, delta, next, f3, g3);
    ekf_sandwich(f3, ekf->pose_covariance, next_covariance, 3, 3);
    ekf_add_sandwich(g3, sigma, next_covariance, 3, 3);
    if (ekf_commit_pose(ekf, next, next_covariance) != 0) {
        return ANGLESTATE_ERR_SINGULAR; /* overflow */
    }
    return ANGLESTATE_OK;
}

/* Python's _pose_update: the pose EKF's bearing update of (pose, c) into (out, out_c).
 * Returns ANGLESTATE_OK with *gated_out set, or ANGLESTATE_ERR_SINGULAR (the pose is on the
 * landmark) or ANGLESTATE_ERR_NONFINITE (an overflow or an angle beyond MAX_ANGLE). */
static int ekf_pose_update(const anglestate_angular_ekf *ekf, const anglestate_real pose[3],
                           const anglestate_real c[9], int landmark, anglestate_real bearing,
                           anglestate_real noise, anglestate_real out[3], anglestate_real out_c[9],
                           int *gated_out)
{
    anglestate_real predicted[1], h[3], ch[3], gain[3], a[9], ac[9];
    anglestate_real innovation, variance, nis;
    int i, j, k;
    *gated_out = 0;
    anglestate_bearing_to_landmark_kernel(pose, &ekf->landmarks[2 * landmark], predicted, h);
    if (!ekf_all_finite(predicted, 1) || !ekf_all_finite(h, 3)) {
        return ANGLESTATE_ERR_SINGULAR;
    }
    innovation = anglestate_wrap_angle(bearing - predicted[0]);
    for (i = 0; i < 3; ++i) {
        ch[i] = c[3 * i] * h[0] + c[3 * i + 1] * h[1] + c[3 * i + 2] * h[2];
    }
    variance = h[0] * ch[0] + h[1] * ch[1] + h[2] * ch[2] + noise;
    if (!isfinite(variance)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    nis = innovation * innovation / variance;
    if (ekf->gate_threshold > ANGLESTATE_R(0.0) && nis > ekf->gate_threshold) {
        *gated_out = 1;
        return ANGLESTATE_OK;
    }
    for (i = 0; i < 3; ++i) {
        gain[i] = ch[i] / variance;
        out[i] = pose[i] + gain[i] * innovation;
    }
    if (!(anglestate_fabs(out[2]) <= ANGLESTATE_MAX_ANGLE)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    out[2] = anglestate_wrap_angle(out[2]);
    /* Joseph form (I - K h^T) C (I - K h^T)^T + R K K^T, symmetrized. */
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            a[3 * i + j] = (i == j ? ANGLESTATE_R(1.0) : ANGLESTATE_R(0.0)) - gain[i] * h[j];
        }
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            anglestate_real sum = ANGLESTATE_R(0.0);
            for (k = 0; k < 3; ++k) {
                sum += a[3 * i + k] * c[3 * k + j];
            }
            ac[3 * i + j] = sum;
        }
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            anglestate_real sum = ANGLESTATE_R(0.0);
            for (k = 0; k < 3; ++k) {
                sum += ac[3 * i + k] * a[3 * j + k];
            }
            out_c[3 * i + j] = sum + noise * (gain[i] * gain[j]);
        }
    }
    ekf_symmetrize(out_c, 3);
    if (!ekf_all_finite(out, 3) || !ekf_all_finite(out_c, 9)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    return ANGLESTATE_OK;
}

static int ekf_update(anglestate_angular_ekf *ekf, int landmark, anglestate_real bearing,
                      anglestate_real noise, int *accepted)
{
    anglestate_real gain[EKF_MAX];
    anglestate_real bearings[EKF_MAX];
    anglestate_real product[EKF_MAX * EKF_MAX];
    anglestate_real covariance[EKF_MAX * EKF_MAX];
    anglestate_real next[3], next_covariance[9];
    anglestate_real innovation, variance, nis;
    int i, j, n, status, gated_out;
    n = ekf->count;
    if (ekf->mode == ANGLESTATE_EKF_BEARING_MODE) {
        innovation = anglestate_wrap_angle(bearing - ekf->bearings[landmark]);
        variance = ekf->covariance[landmark * n + landmark] + noise;
        nis = innovation * innovation / variance;
        if (ekf->gate_threshold > ANGLESTATE_R(0.0) && nis > ekf->gate_threshold) {
            return ANGLESTATE_OK; /* gated out: state unchanged, *accepted == 0 */
        }
        /* K = P[:, i] / S; theta = wrap(theta + K y). */
        for (i = 0; i < n; ++i) {
            anglestate_real moved;
            gain[i] = ekf->covariance[i * n + landmark] / variance;
            moved = ekf->bearings[i] + gain[i] * innovation;
            if (!(anglestate_fabs(moved) <= ANGLESTATE_MAX_ANGLE)) {
                return ANGLESTATE_ERR_NONFINITE; /* the covariance has blown up: refuse the step */
            }
            bearings[i] = anglestate_wrap_angle(moved);
        }
        /* Joseph form as Python's _joseph, A P A^T + R K K^T with A = I - K e_l^T, in its
         * rank-one steps: M = A P = P - K P[l, :], A P A^T = M - M[:, l] K^T, then
         * symmetrized as 0.5 (C + C^T). */
        for (i = 0; i < n; ++i) {
            for (j = 0; j < n; ++j) {
                product[i * n + j] = ekf->covariance[i * n + j] - gain[i] * ekf->covariance[landmark * n + j];
            }
        }
        for (i = 0; i < n; ++i) {
            for (j = 0; j < n; ++j) {
                covariance[i * n + j] = product[i * n + j] - product[i * n + landmark] * gain[j]
                                        + noise * (gain[i] * gain[j]);
            }
        }
        ekf_symmetrize(covariance, n);
        if (!ekf_all_finite(bearings, n) || !ekf_all_finite(covariance, n * n)) {
            return ANGLESTATE_ERR_NONFINITE;
        }
        /* Keep it when clear of the circle; otherwise fuse it in pose mode from the
         * current pose (the triangulation of the state, kept). */
        if (ekf_angular_ok(ekf, bearings, covariance, next, next_covariance)) {
            ekf_copy(ekf->bearings, bearings, n);
            ekf_copy(ekf->covariance, covariance, n * n);
            ekf_copy(ekf->pose, next, 3);
            ekf_copy(ekf->pose_covariance, next_covariance, 9);
            if (accepted != 0) {
                *accepted = 1;
            }
            return ANGLESTATE_OK;
        }
    }
    status = ekf_pose_update(ekf, ekf->pose, ekf->pose_covariance, landmark, bearing, noise, next, next_covariance,
                             &gated_out);
    if (status != ANGLESTATE_OK || gated_out) {
        return status;
    }
    if (ekf_commit_pose(ekf, next, next_covariance) != 0) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (accepted != 0) {
        *accepted = 1;
    }
    return ANGLESTATE_OK;
}

/* Checks shared by the two update entry points. */
static int ekf_check_update(const anglestate_angular_ekf *ekf, int landmark, anglestate_real bearing)
{
    if (ekf == 0) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (landmark < 0 || landmark >= ekf->count) {
        return ANGLESTATE_ERR_INDEX;
    }
    if (!isfinite(bearing)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!(anglestate_fabs(bearing) <= ANGLESTATE_MAX_ANGLE)) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    return ANGLESTATE_OK;
}

int anglestate_angular_ekf_update(anglestate_angular_ekf *ekf, int landmark,
                                  anglestate_real bearing, int *accepted)
{
    int status;
    if (accepted != 0) {
        *accepted = 0;
    }
    status = ekf_check_update(ekf, landmark, bearing);
    if (status != ANGLESTATE_OK) {
        return status;
    }
    return ekf_update(ekf, landmark, bearing, ekf->bearing_variance, accepted);
}

int anglestate_angular_ekf_update_sigma(anglestate_angular_ekf *ekf, int landmark,
                                        anglestate_real bearing, anglestate_real sigma, int *accepted)
{
    anglestate_real variance;
    int status;
    if (accepted != 0) {
        *accepted = 0;
    }
    status = ekf_check_update(ekf, landmark, bearing);
    if (status != ANGLESTATE_OK) {
        return status;
    }
    if (!isfinite(sigma)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    variance = sigma * sigma;
    if (!(sigma > ANGLESTATE_R(0.0)) || !(variance > ANGLESTATE_R(0.0)) || !isfinite(variance)) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    return ekf_update(ekf, landmark, bearing, variance, accepted);
}

int anglestate_angular_ekf_pose(const anglestate_angular_ekf *ekf, anglestate_real pose[3],
                                anglestate_real pose_covariance[9])
{
    if (ekf == 0) {
        ekf_fill_nan(pose, 3);
        ekf_fill_nan(pose_covariance, 9);
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (pose != 0) {
        ekf_copy(pose, ekf->pose, 3);
    }
    if (pose_covariance != 0) {
        ekf_copy(pose_covariance, ekf->pose_covariance, 9);
    }
    return ANGLESTATE_OK;
}
