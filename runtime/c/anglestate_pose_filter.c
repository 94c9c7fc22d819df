/* Hand-written pose-state EKF on the generated kernels; see anglestate_pose_filter.h and
 * docs/c-backend.md. Computes what runtime/filters.py's PoseEKF computes, step for step and
 * in the same order of operations (_propagated, _joseph_flat, _symmetrized_flat,
 * _still_psd), so that a double build agrees with the Python filter to rounding. */
#include "anglestate_pose_filter.h"

#ifdef ANGLESTATE_USE_FLOAT
#define POSE_EKF_MIN_NORMAL FLT_MIN
#else
#define POSE_EKF_MIN_NORMAL DBL_MIN
#endif

size_t anglestate_pose_ekf_size(void)
{
    return sizeof(anglestate_pose_ekf);
}

static void pose_ekf_copy(anglestate_real *to, const anglestate_real *from, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        to[i] = from[i];
    }
}

/* m <- 0.5 (m + m^T) off the diagonal of a 3x3 (Python's _symmetrized_flat). */
static void pose_ekf_symmetrize(anglestate_real m[9])
{
    const anglestate_real a01 = ANGLESTATE_R(0.5) * (m[1] + m[3]);
    const anglestate_real a02 = ANGLESTATE_R(0.5) * (m[2] + m[6]);
    const anglestate_real a12 = ANGLESTATE_R(0.5) * (m[5] + m[7]);
    m[1] = a01;
    m[3] = a01;
    m[2] = a02;
    m[6] = a02;
    m[5] = a12;
    m[7] = a12;
}

/* c = a b of row-major 3x3s, each entry summed k = 0, 1, 2 (Python's _product). */
static void pose_ekf_product(const anglestate_real a[9], const anglestate_real b[9], anglestate_real c[9])
{
    int i, j;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            c[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
        }
    }
}

/* c = a p a^T, p symmetric: (a p) once, then each pair i <= j once and mirrored (Python's
 * _sandwich). */
static void pose_ekf_sandwich(const anglestate_real a[9], const anglestate_real p[9], anglestate_real c[9])
{
    anglestate_real m[9];
    int i, j;
    pose_ekf_product(a, p, m);
    for (i = 0; i < 3; ++i) {
        for (j = i; j < 3; ++j) {
            c[3 * i + j] = m[3 * i] * a[3 * j] + m[3 * i + 1] * a[3 * j + 1] + m[3 * i + 2] * a[3 * j + 2];
            c[3 * j + i] = c[3 * i + j];
        }
    }
}

/* Python's _still_psd: the LDL^T pivots of m / max|m_ij| + tol I are positive (m finite and
 * symmetric; the zero matrix passes). */
static int pose_ekf_still_psd(const anglestate_real m[9])
{
    const anglestate_real tol = ANGLESTATE_POSE_EKF_TOLERANCE;
    anglestate_real scale = ANGLESTATE_R(0.0);
    anglestate_real a00, a01, a02, a11, a12, a22, d0, d1, l10, l20, l21;
    int i;
    for (i = 0; i < 9; ++i) {
        scale = anglestate_fmax(scale, anglestate_fabs(m[i]));
    }
    if (scale == ANGLESTATE_R(0.0)) {
        return 1;
    }
    a00 = m[0] / scale;
    a01 = m[1] / scale;
    a02 = m[2] / scale;
    a11 = m[4] / scale;
    a12 = m[5] / scale;
    a22 = m[8] / scale;
    d0 = a00 + tol;
    if (!(d0 > ANGLESTATE_R(0.0))) {
        return 0;
    }
    l10 = a01 / d0;
    l20 = a02 / d0;
    d1 = a11 + tol - l10 * a01;
    if (!(d1 > ANGLESTATE_R(0.0))) {
        return 0;
    }
    l21 = (a12 - l20 * a01) / d1;
    return a22 + tol - l20 * a02 - l21 * l21 * d1 > ANGLESTATE_R(0.0);
}

/* An input covariance as the angular filter checks it (Python's _covariance): finite
 * (ANGLESTATE_ERR_NONFINITE), symmetric and positive semidefinite to the tolerance relative
 * to max |m_ij| (ANGLESTATE_ERR_COVARIANCE); the symmetrized matrix goes to out. */
static int pose_ekf_check_covariance(const anglestate_real m[9], anglestate_real out[9])
{
    const anglestate_real tol = ANGLESTATE_POSE_EKF_TOLERANCE;
    anglestate_real scale = ANGLESTATE_R(0.0), asymmetry = ANGLESTATE_R(0.0);
    anglestate_real a[9], d0, d1, l10, l20, l21;
    int i, j;
    if (!anglestate_all_finite(m, 9)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            scale = anglestate_fmax(scale, anglestate_fabs(m[3 * i + j]));
            asymmetry = anglestate_fmax(asymmetry, anglestate_fabs(m[3 * i + j] - m[3 * j + i]));
        }
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            out[3 * i + j] = ANGLESTATE_R(0.5) * m[3 * i + j] + ANGLESTATE_R(0.5) * m[3 * j + i];
        }
    }
    if (scale == ANGLESTATE_R(0.0)) {
        return ANGLESTATE_OK;
    }
    if (!(asymmetry <= tol * scale)) {
        return ANGLESTATE_ERR_COVARIANCE;
    }
    for (i = 0; i < 9; ++i) {
        a[i] = out[i] / scale;
    }
    d0 = a[0] + tol;
    if (!(d0 > ANGLESTATE_R(0.0))) {
        return ANGLESTATE_ERR_COVARIANCE;
    }
    l10 = a[3] / d0;
    l20 = a[6] / d0;
    d1 = a[4] + tol - l10 * a[3];
    if (!(d1 > ANGLESTATE_R(0.0))) {
        return ANGLESTATE_ERR_COVARIANCE;
    }
    l21 = (a[7] - l20 * a[3]) / d1;
    if (!(a[8] + tol - l20 * a[6] - l21 * l21 * d1 > ANGLESTATE_R(0.0))) {
        return ANGLESTATE_ERR_COVARIANCE;
    }
    return ANGLESTATE_OK;
}

/* sigma^2 of a sigma > 0 whose square is a positive normal real, else 0. */
static anglestate_real pose_ekf_variance(anglestate_real sigma)
{
    const anglestate_real variance = sigma * sigma;
    if (!(sigma > ANGLESTATE_R(0.0)) || !(variance >= POSE_EKF_MIN_NORMAL) || !(variance <= ANGLESTATE_REAL_MAX)) {
        return ANGLESTATE_R(0.0);
    }
    return variance;
}

int anglestate_pose_ekf_init(anglestate_pose_ekf *ekf, int count, const anglestate_real *landmarks,
                             const anglestate_real pose[3], const anglestate_real pose_covariance[9],
                             anglestate_real bearing_sigma, anglestate_real gate_threshold,
                             const anglestate_real *mount)
{
    anglestate_pose_ekf next;
    int status;
    if (ekf == 0 || landmarks == 0 || pose == 0 || pose_covariance == 0 || count < 1
        || count > ANGLESTATE_MAX_LANDMARKS) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (!anglestate_all_finite(landmarks, 2 * count) || !anglestate_all_finite(pose, 3) || !isfinite(bearing_sigma)
        || !isfinite(gate_threshold) || (mount != 0 && !anglestate_all_finite(mount, 3))) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!(anglestate_fabs(pose[2]) <= ANGLESTATE_MAX_ANGLE)
        || (mount != 0 && !(anglestate_fabs(mount[2]) <= ANGLESTATE_MAX_ANGLE))) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    next.bearing_variance = pose_ekf_variance(bearing_sigma);
    if (next.bearing_variance == ANGLESTATE_R(0.0)) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    status = pose_ekf_check_covariance(pose_covariance, next.covariance);
    if (status != ANGLESTATE_OK) {
        return status;
    }
    next.count = count;
    pose_ekf_copy(next.landmarks, landmarks, 2 * count);
    anglestate_fill_nan(&next.landmarks[2 * count], 2 * (ANGLESTATE_MAX_LANDMARKS - count));
    pose_ekf_copy(next.pose, pose, 3);
    next.pose[2] = anglestate_wrap_angle(pose[2]);
    next.gate_threshold = gate_threshold;
    next.mounted = 0;
    next.mount[0] = next.mount[1] = next.mount[2] = ANGLESTATE_R(0.0);
    if (mount != 0) {
        pose_ekf_copy(next.mount, mount, 3);
        next.mounted = mount[0] != ANGLESTATE_R(0.0) || mount[1] != ANGLESTATE_R(0.0) || mount[2] != ANGLESTATE_R(0.0);
    }
    next.last_nis = (anglestate_real)NAN;
    *ekf = next;
    return ANGLESTATE_OK;
}

int anglestate_pose_ekf_predict(anglestate_pose_ekf *ekf, const anglestate_real delta[3],
                                const anglestate_real delta_covariance[9])
{
    anglestate_real sigma[9], next[3], f[9], g[9], fpf[9], gsg[9], covariance[9];
    int status, i;
    if (ekf == 0 || delta == 0 || delta_covariance == 0) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (!anglestate_all_finite(delta, 3)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!(anglestate_fabs(delta[2]) <= ANGLESTATE_MAX_ANGLE)) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    status = pose_ekf_check_covariance(delta_covariance, sigma);
    if (status != ANGLESTATE_OK) {
        return status;
    }
    anglestate_pose_compose_kernel(ekf->pose, delta, next, f, g);
    /* Python's _propagated: the two sandwiches, then their sum */
    pose_ekf_sandwich(f, ekf->covariance, fpf);
    pose_ekf_sandwich(g, sigma, gsg);
    for (i = 0; i < 9; ++i) {
        covariance[i] = fpf[i] + gsg[i];
    }
    if (!anglestate_all_finite(next, 3) || !anglestate_all_finite(covariance, 9)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!pose_ekf_still_psd(covariance)) {
        return ANGLESTATE_ERR_COVARIANCE;
    }
    pose_ekf_copy(ekf->pose, next, 3);
    pose_ekf_copy(ekf->covariance, covariance, 9);
    return ANGLESTATE_OK;
}

/* Python's _pose_update with the filter's mount. */
static int pose_ekf_update(anglestate_pose_ekf *ekf, int landmark, anglestate_real bearing, anglestate_real noise,
                           int *accepted)
{
    const anglestate_real *p = ekf->covariance;
    anglestate_real predicted[1], h[3], ph[3], gain[3], moved[3], a[9], m[9], updated[9];
    anglestate_real innovation, variance, nis;
    int i, j;
    if (landmark < 0 || landmark >= ekf->count) {
        return ANGLESTATE_ERR_INDEX;
    }
    if (!isfinite(bearing)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!(anglestate_fabs(bearing) <= ANGLESTATE_MAX_ANGLE)) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (ekf->mounted) {
        anglestate_mounted_bearing_kernel(ekf->pose, &ekf->landmarks[2 * landmark], ekf->mount, predicted, h);
    } else {
        anglestate_bearing_to_landmark_kernel(ekf->pose, &ekf->landmarks[2 * landmark], predicted, h);
    }
    if (!anglestate_all_finite(predicted, 1) || !anglestate_all_finite(h, 3)) {
        return ANGLESTATE_ERR_SINGULAR; /* the sensor is at the landmark */
    }
    innovation = anglestate_wrap_angle(bearing - predicted[0]);
    for (i = 0; i < 3; ++i) {
        ph[i] = p[3 * i] * h[0] + p[3 * i + 1] * h[1] + p[3 * i + 2] * h[2];
    }
    variance = h[0] * ph[0] + h[1] * ph[1] + h[2] * ph[2] + noise;
    if (!isfinite(variance)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    nis = innovation * innovation / variance;
    if (ekf->gate_threshold > ANGLESTATE_R(0.0) && nis > ekf->gate_threshold) {
        ekf->last_nis = nis;
        return ANGLESTATE_OK; /* gated out: *accepted stays 0 */
    }
    for (i = 0; i < 3; ++i) {
        gain[i] = ph[i] / variance;
        moved[i] = ekf->pose[i] + gain[i] * innovation;
    }
    if (!(anglestate_fabs(moved[2]) <= ANGLESTATE_MAX_ANGLE)) {
        return ANGLESTATE_ERR_NONFINITE; /* the covariance has lost all meaning for an angle */
    }
    moved[2] = anglestate_wrap_angle(moved[2]);
    /* Python's _joseph_flat: A = I - K h^T, (A P) A^T + R K K^T entry by entry, symmetrized */
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            a[3 * i + j] = (i == j ? ANGLESTATE_R(1.0) : ANGLESTATE_R(0.0)) - gain[i] * h[j];
        }
    }
    pose_ekf_product(a, p, m);
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            updated[3 * i + j] = m[3 * i] * a[3 * j] + m[3 * i + 1] * a[3 * j + 1] + m[3 * i + 2] * a[3 * j + 2]
                                 + noise * (gain[i] * gain[j]);
        }
    }
    pose_ekf_symmetrize(updated);
    if (!anglestate_all_finite(moved, 3) || !anglestate_all_finite(updated, 9)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!pose_ekf_still_psd(updated)) {
        return ANGLESTATE_ERR_COVARIANCE;
    }
    pose_ekf_copy(ekf->pose, moved, 3);
    pose_ekf_copy(ekf->covariance, updated, 9);
    ekf->last_nis = nis;
    if (accepted != 0) {
        *accepted = 1;
    }
    return ANGLESTATE_OK;
}

int anglestate_pose_ekf_update_variance(anglestate_pose_ekf *ekf, int landmark, anglestate_real bearing,
                                        anglestate_real variance, int *accepted)
{
    if (accepted != 0) {
        *accepted = 0;
    }
    if (ekf == 0) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (!isfinite(variance)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!(variance >= POSE_EKF_MIN_NORMAL)) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    return pose_ekf_update(ekf, landmark, bearing, variance, accepted);
}

int anglestate_pose_ekf_update(anglestate_pose_ekf *ekf, int landmark, anglestate_real bearing, int *accepted)
{
    if (accepted != 0) {
        *accepted = 0;
    }
    if (ekf == 0) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    return pose_ekf_update(ekf, landmark, bearing, ekf->bearing_variance, accepted);
}

int anglestate_pose_ekf_update_sigma(anglestate_pose_ekf *ekf, int landmark, anglestate_real bearing,
                                     anglestate_real sigma, int *accepted)
{
    anglestate_real variance;
    if (accepted != 0) {
        *accepted = 0;
    }
    if (ekf == 0) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (!isfinite(sigma)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    variance = pose_ekf_variance(sigma);
    if (variance == ANGLESTATE_R(0.0)) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    return pose_ekf_update(ekf, landmark, bearing, variance, accepted);
}

int anglestate_pose_ekf_pose(const anglestate_pose_ekf *ekf, anglestate_real pose[3],
                             anglestate_real pose_covariance[9])
{
    if (ekf == 0) {
        if (pose != 0) {
            anglestate_fill_nan(pose, 3);
        }
        if (pose_covariance != 0) {
            anglestate_fill_nan(pose_covariance, 9);
        }
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (pose != 0) {
        pose_ekf_copy(pose, ekf->pose, 3);
    }
    if (pose_covariance != 0) {
        pose_ekf_copy(pose_covariance, ekf->covariance, 9);
    }
    return ANGLESTATE_OK;
}
