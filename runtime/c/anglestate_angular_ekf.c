/* Hand-written angular-state EKF on the generated kernels; see anglestate_angular_ekf.h and
 * docs/c-filter.md. Computes what runtime/filters.py's AngularStateEKF computes, step for
 * step and in the same order of operations (F P F^T + G Sigma G^T, the Joseph forms, J P J^T,
 * the circle tests, the basis choice and switch; the mount transforms are the generated
 * sensor_pose, sensor_displacement and robot_pose kernels, as runtime/mount.py's), so that a double
 * build agrees with the Python filter to rounding; the products exploit the structure
 * (symmetric results evaluated once per pair, the rank-one Joseph form of a unit
 * measurement row). */
#include "anglestate_angular_ekf.h"

#include <string.h>

#define EKF_MAX ANGLESTATE_MAX_LANDMARKS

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
    anglestate_real ab[9]; /* rows, inner <= 3 */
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

/* c (3x3) = a b, row-major, each entry summed k = 0, 1, 2 (filters.py's _product). */
static void ekf_product(const anglestate_real a[9], const anglestate_real b[9], anglestate_real c[9])
{
    int i, j, k;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            anglestate_real sum = ANGLESTATE_R(0.0);
            for (k = 0; k < 3; ++k) {
                sum += a[3 * i + k] * b[3 * k + j];
            }
            c[3 * i + j] = sum;
        }
    }
}

/* ---- a basis: three landmarks ------------------------------------------------------ */

/* Python's _Basis: a triplet's coordinates, its singular threshold epsilon l^2 and its
 * circle form. */
typedef struct ekf_basis {
    int indices[3];
    anglestate_real landmarks[6];
    anglestate_real threshold;
    anglestate_real circle[5];
} ekf_basis;

/* Python's _circle_form (and _triplet_circle_forms, the same operations): (x1, y1, alpha,
 * beta, gamma) of g(p) = alpha ux + beta uy + gamma |u|^2, u = p - landmark i, zero on the
 * circle through landmarks i, j, k. */
static void ekf_circle_form(const anglestate_real *landmarks, int i, int j, int k, anglestate_real form[5])
{
    const anglestate_real x1 = landmarks[2 * i], y1 = landmarks[2 * i + 1];
    const anglestate_real bx = landmarks[2 * j] - x1, by = landmarks[2 * j + 1] - y1;
    const anglestate_real cx = landmarks[2 * k] - x1, cy = landmarks[2 * k + 1] - y1;
    const anglestate_real b2 = bx * bx + by * by, c2 = cx * cx + cy * cy;
    form[0] = x1;
    form[1] = y1;
    form[2] = by * c2 - cy * b2;
    form[3] = cx * b2 - bx * c2;
    form[4] = bx * cy - by * cx;
}

static void ekf_make_basis(const anglestate_real *landmarks, const int indices[3], anglestate_real epsilon,
                           ekf_basis *basis)
{
    anglestate_real scale = ANGLESTATE_R(0.0);
    int m;
    for (m = 0; m < 3; ++m) {
        basis->indices[m] = indices[m];
        basis->landmarks[2 * m] = landmarks[2 * indices[m]];
        basis->landmarks[2 * m + 1] = landmarks[2 * indices[m] + 1];
    }
    (void)anglestate_distinct_landmarks(basis->landmarks, &scale); /* scale = l^2 of the triplet */
    basis->threshold = scale * epsilon; /* +inf if l^2 overflowed: always singular */
    ekf_circle_form(landmarks, indices[0], indices[1], indices[2], basis->circle);
}

static void ekf_set_basis(anglestate_angular_ekf *ekf, const ekf_basis *basis)
{
    int m;
    for (m = 0; m < 3; ++m) {
        ekf->basis[m] = basis->indices[m];
    }
    ekf_copy(ekf->basis_landmarks, basis->landmarks, 6);
    ekf->singular_threshold = basis->threshold;
    ekf_copy(ekf->circle, basis->circle, 5);
}

static int ekf_same_basis(const int a[3], const int b[3])
{
    return a[0] == b[0] && a[1] == b[1] && a[2] == b[2];
}

/* Python's _best_basis and _circle_ratios: the triplet i < j < k whose circle is the most
 * standard deviations (first order, g^2 / grad g^T C grad g, NaN counted as -inf) from the
 * pose, the first in lexicographic order among equals; (0, 1, 2) for three landmarks.
 * The forms are computed on the fly, with the operations of _triplet_circle_forms. */
static void ekf_best_basis(const anglestate_real *landmarks, int count, const anglestate_real pose[3],
                           const anglestate_real c[9], int best[3])
{
    const anglestate_real c00 = c[0], c01 = c[1], c11 = c[4];
    anglestate_real best_ratio = ANGLESTATE_R(0.0);
    int i, j, k, first = 1;
    best[0] = 0;
    best[1] = 1;
    best[2] = 2;
    if (count == 3) {
        return;
    }
    for (i = 0; i < count - 2; ++i) {
        const anglestate_real x1 = landmarks[2 * i], y1 = landmarks[2 * i + 1];
        const anglestate_real ux = pose[0] - x1, uy = pose[1] - y1;
        const anglestate_real u2 = ux * ux + uy * uy;
        for (j = i + 1; j < count - 1; ++j) {
            const anglestate_real bx = landmarks[2 * j] - x1, by = landmarks[2 * j + 1] - y1;
            const anglestate_real b2 = bx * bx + by * by;
            for (k = j + 1; k < count; ++k) {
                const anglestate_real cx = landmarks[2 * k] - x1, cy = landmarks[2 * k + 1] - y1;
                const anglestate_real c2 = cx * cx + cy * cy;
                const anglestate_real alpha = by * c2 - cy * b2, beta = cx * b2 - bx * c2;
                const anglestate_real gamma = bx * cy - by * cx;
                const anglestate_real g = alpha * ux + beta * uy + gamma * u2;
                const anglestate_real gx = alpha + ANGLESTATE_R(2.0) * gamma * ux;
                const anglestate_real gy = beta + ANGLESTATE_R(2.0) * gamma * uy;
                const anglestate_real spread = gx * gx * c00 + ANGLESTATE_R(2.0) * gx * gy * c01 + gy * gy * c11;
                anglestate_real ratio = (g * g) / spread;
                if (ratio != ratio) {
                    ratio = -(anglestate_real)INFINITY;
                }
                if (first || ratio > best_ratio) {
                    first = 0;
                    best_ratio = ratio;
                    best[0] = i;
                    best[1] = j;
                    best[2] = k;
                }
            }
        }
    }
}

/* ---- covariance check, triangulation, circle test ---------------------------------- */

/* Python's _triangulate: the sensor pose, J and J P J^T of basis bearings with covariance
 * P, or ANGLESTATE_ERR_SINGULAR (|D| <= epsilon l^2 or a result not finite). */
static int ekf_triangulate_with(const anglestate_real bearings[3], const anglestate_real covariance[9],
                                const anglestate_real landmarks[6], anglestate_real threshold, anglestate_real pose[3],
                                anglestate_real pose_covariance[9], anglestate_real jacobian[9])
{
    anglestate_real reliability[1];
    anglestate_triangulate_with_jacobian_kernel(bearings, landmarks, pose, jacobian, reliability);
    if (ekf_singular(reliability[0], threshold) || !ekf_all_finite(jacobian, 9)
        || !ekf_all_finite(pose, 3)) {
        return ANGLESTATE_ERR_SINGULAR;
    }
    ekf_sandwich(jacobian, covariance, pose_covariance, 3, 3);
    if (!ekf_all_finite(pose_covariance, 9)) {
        return ANGLESTATE_ERR_SINGULAR;
    }
    return ANGLESTATE_OK;
}

static int ekf_triangulate(const anglestate_real bearings[3], const anglestate_real covariance[9],
                           const ekf_basis *basis, anglestate_real pose[3], anglestate_real pose_covariance[9],
                           anglestate_real jacobian[9])
{
    return ekf_triangulate_with(bearings, covariance, basis->landmarks, basis->threshold, pose, pose_covariance,
                                jacobian);
}

/* Python's _clear_of_circle: the pose is more than `margin` standard deviations (first
 * order, of the position covariance c) from the circle, g^2 > margin^2 grad g^T C grad g
 * with g(p) = alpha ux + beta uy + gamma |u|^2, u = p - landmark 1. */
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

/* Python's _bearings_of: the bearings of a sensor pose to the basis landmarks and H C H^T
 * (exactly symmetric). Returns nonzero when a result is not finite. */
static int ekf_bearings_of(const anglestate_real pose[3], const anglestate_real c[9], const ekf_basis *basis,
                           anglestate_real bearings[3], anglestate_real transformed[9])
{
    anglestate_real h[9];
    int m;
    for (m = 0; m < 3; ++m) {
        anglestate_bearing_to_landmark_kernel(pose, &basis->landmarks[2 * m], &bearings[m], &h[3 * m]);
    }
    ekf_sandwich(h, c, transformed, 3, 3);
    return !(ekf_all_finite(bearings, 3) && ekf_all_finite(h, 9) && ekf_all_finite(transformed, 9));
}

/* The kept triangulation of an angular state. */
typedef struct ekf_triangulation {
    anglestate_real pose[3], covariance[9], jacobian[9];
} ekf_triangulation;

/* Python's _angular_ok: an angular result that may be kept, triangulable with the current
 * basis and clear of its circle (enter margin); its triangulation goes to t. */
static int ekf_angular_ok(const anglestate_angular_ekf *ekf, const anglestate_real bearings[3],
                          const anglestate_real covariance[9], ekf_triangulation *t)
{
    if (ekf_triangulate_with(bearings, covariance, ekf->basis_landmarks, ekf->singular_threshold, t->pose,
                             t->covariance, t->jacobian)
        != ANGLESTATE_OK) {
        return 0;
    }
    return ekf_clear_of_circle(ekf->circle, t->pose, t->covariance, ekf->margin_enter);
}

static void ekf_keep_state(anglestate_angular_ekf *ekf, const anglestate_real bearings[3],
                           const anglestate_real covariance[9], const ekf_triangulation *t)
{
    ekf_copy(ekf->bearings, bearings, 3);
    ekf_copy(ekf->covariance, covariance, 9);
    ekf_copy(ekf->sensor_pose, t->pose, 3);
    ekf_copy(ekf->sensor_covariance, t->covariance, 9);
    ekf_copy(ekf->jacobian, t->jacobian, 9);
}

/* Python's _commit_bearings: commit an angular result (with its triangulation t), then
 * switch the basis if its circle is nearer than margin_leave standard deviations and
 * another triplet is the best: theta = bearings of the pose to the new basis, P = H C H^T,
 * kept only when the new bearings triangulate. */
static void ekf_commit_bearings(anglestate_angular_ekf *ekf, const anglestate_real bearings[3],
                                const anglestate_real covariance[9], const ekf_triangulation *t)
{
    ekf_basis basis;
    ekf_triangulation switched_t;
    anglestate_real switched[3], transformed[9];
    int best[3];
    ekf_keep_state(ekf, bearings, covariance, t);
    if (ekf->count == 3) {
        return;
    }
    if (ekf_clear_of_circle(ekf->circle, t->pose, t->covariance, ekf->margin_leave)) {
        return;
    }
    ekf_best_basis(ekf->landmarks, ekf->count, t->pose, t->covariance, best);
    if (ekf_same_basis(best, ekf->basis)) {
        return;
    }
    ekf_make_basis(ekf->landmarks, best, ekf->epsilon, &basis);
    if (ekf_bearings_of(t->pose, t->covariance, &basis, switched, transformed) != 0) {
        return; /* keep the basis; the next step goes to pose mode if it must */
    }
    if (ekf_triangulate(switched, transformed, &basis, switched_t.pose, switched_t.covariance, switched_t.jacobian)
        != ANGLESTATE_OK) {
        return;
    }
    ekf_set_basis(ekf, &basis);
    ekf_keep_state(ekf, switched, transformed, &switched_t);
    ++ekf->switches;
}

/* Python's _commit_pose: store a pose-mode result (sensor pose and covariance) in the best
 * basis (bearings = those of the pose, covariance H C H^T) and go back to the angular
 * state when clear of that basis' circle (leave margin). Returns nonzero (nothing stored)
 * when a result is not finite. */
static int ekf_commit_pose(anglestate_angular_ekf *ekf, const anglestate_real pose[3],
                           const anglestate_real covariance[9])
{
    ekf_basis basis;
    ekf_triangulation back;
    anglestate_real bearings[3], transformed[9];
    int best[3], mode = ANGLESTATE_EKF_POSE_MODE;
    ekf_best_basis(ekf->landmarks, ekf->count, pose, covariance, best);
    ekf_make_basis(ekf->landmarks, best, ekf->epsilon, &basis);
    if (ekf_bearings_of(pose, covariance, &basis, bearings, transformed) != 0 || !ekf_all_finite(pose, 3)
        || !ekf_all_finite(covariance, 9)) {
        return 1;
    }
    if (ekf_clear_of_circle(basis.circle, pose, covariance, ekf->margin_leave)
        && ekf_triangulate(bearings, transformed, &basis, back.pose, back.covariance, back.jacobian) == ANGLESTATE_OK
        && ekf_clear_of_circle(basis.circle, back.pose, back.covariance, ekf->margin_leave)) {
        mode = ANGLESTATE_EKF_BEARING_MODE;
    }
    if (!ekf_same_basis(best, ekf->basis)) {
        ++ekf->switches;
    }
    ekf_set_basis(ekf, &basis);
    ekf->mode = mode;
    if (mode == ANGLESTATE_EKF_BEARING_MODE) { /* the triangulation of the new bearings, kept */
        ekf_keep_state(ekf, bearings, transformed, &back);
    } else {
        ekf_copy(ekf->bearings, bearings, 3);
        ekf_copy(ekf->covariance, transformed, 9);
        ekf_copy(ekf->sensor_pose, pose, 3);
        ekf_copy(ekf->sensor_covariance, covariance, 9);
        ekf_fill_nan(ekf->jacobian, 9); /* no triangulation in pose mode */
    }
    return 0;
}

/* ---- the filter ------------------------------------------------------------------ */

/* No two of the count landmarks closer than 1e-9 x max(1 m, largest |coordinate|)
 * (Python's distinct_landmarks over all of them). */
static int ekf_distinct(const anglestate_real *landmarks, int count)
{
    anglestate_real size = ANGLESTATE_R(1.0), gap;
    int distinct = 1, i, j;
    for (i = 0; i < 2 * count; ++i) {
        const anglestate_real magnitude = anglestate_fabs(landmarks[i]);
        size = magnitude > size ? magnitude : size;
    }
    gap = ANGLESTATE_R(1e-9) * size;
    gap *= gap;
    for (i = 0; i < count; ++i) {
        for (j = i + 1; j < count; ++j) {
            const anglestate_real dx = landmarks[2 * i] - landmarks[2 * j];
            const anglestate_real dy = landmarks[2 * i + 1] - landmarks[2 * j + 1];
            distinct &= dx * dx + dy * dy > gap;
        }
    }
    return distinct;
}

int anglestate_angular_ekf_init(anglestate_angular_ekf *ekf, int count,
                                const anglestate_real *landmarks,
                                const anglestate_real pose[3],
                                const anglestate_real pose_covariance[9],
                                anglestate_real bearing_sigma, anglestate_real gate_threshold,
                                anglestate_real epsilon, const anglestate_real *mount)
{
    static const anglestate_real zero_mount[3] = {ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0)};
    anglestate_angular_ekf next;
    ekf_basis basis;
    ekf_triangulation t;
    anglestate_real covariance[9];
    anglestate_real start[3], sensor[3], sensor_covariance[9];
    int status, best[3];
    /* Zeroed first so that padding and unused tail entries are deterministic bytes. */
    memset(&next, 0, sizeof next);
    if (ekf == 0 || landmarks == 0 || pose == 0 || pose_covariance == 0) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (count < 3 || count > EKF_MAX) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (mount == 0) {
        mount = zero_mount;
    }
    if (!ekf_all_finite(landmarks, 2 * count) || !ekf_all_finite(pose, 3) || !ekf_all_finite(mount, 3)
        || !isfinite(bearing_sigma) || !isfinite(gate_threshold)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    if (!(bearing_sigma > ANGLESTATE_R(0.0))) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
    if (!(epsilon > ANGLESTATE_R(0.0)) || !isfinite(epsilon)
        || !(anglestate_fabs(pose[2]) <= ANGLESTATE_MAX_ANGLE)
        || !(anglestate_fabs(mount[2]) <= ANGLESTATE_MAX_ANGLE)) {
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
    if (!ekf_distinct(landmarks, count)) {
        return ANGLESTATE_ERR_SINGULAR;
    }

    next.count = count;
    ekf_copy(next.landmarks, landmarks, 2 * count);
    next.gate_threshold = gate_threshold;
    next.epsilon = epsilon;
    next.margin_enter = ANGLESTATE_EKF_CIRCLE_MARGIN_ENTER;
    next.margin_leave = ANGLESTATE_EKF_CIRCLE_MARGIN_LEAVE;
    next.mode = ANGLESTATE_EKF_BEARING_MODE;
    ekf_copy(next.mount, mount, 3);
    next.mounted = !(mount[0] == ANGLESTATE_R(0.0) && mount[1] == ANGLESTATE_R(0.0) && mount[2] == ANGLESTATE_R(0.0));

    /* The start, wrapped (Python's _start_pose), in the sensor frame (_to_sensor). */
    start[0] = pose[0];
    start[1] = pose[1];
    start[2] = anglestate_wrap_angle(pose[2]);
    if (next.mounted) {
        anglestate_real js[9];
        anglestate_sensor_pose_kernel(start, mount, sensor, js); /* mount.py's sensor_pose_floats */
        ekf_sandwich(js, covariance, sensor_covariance, 3, 3);
        if (!ekf_all_finite(sensor, 3) || !ekf_all_finite(sensor_covariance, 9)) {
            return ANGLESTATE_ERR_NONFINITE; /* the start through the mount overflows */
        }
    } else {
        ekf_copy(sensor, start, 3);
        ekf_copy(sensor_covariance, covariance, 9);
    }

    ekf_best_basis(next.landmarks, count, sensor, sensor_covariance, best);
    ekf_make_basis(next.landmarks, best, epsilon, &basis);
    ekf_set_basis(&next, &basis);
    /* theta_i and H = d theta / d pose; P = H C H^T. */
    if (ekf_bearings_of(sensor, sensor_covariance, &basis, next.bearings, next.covariance) != 0) {
        return ANGLESTATE_ERR_SINGULAR; /* the pose is on a landmark, or H C H^T overflows */
    }
    /* Refuse a singular start, as Python's __init__ does. */
    status = ekf_triangulate(next.bearings, next.covariance, &basis, t.pose, t.covariance, t.jacobian);
    if (status != ANGLESTATE_OK) {
        return status;
    }
    ekf_keep_state(&next, next.bearings, next.covariance, &t);
    if (!ekf_clear_of_circle(next.circle, t.pose, t.covariance, next.margin_enter)) {
        next.mode = ANGLESTATE_EKF_POSE_MODE; /* near the circle: start in pose mode */
        ekf_copy(next.sensor_pose, sensor, 3);
        ekf_copy(next.sensor_covariance, sensor_covariance, 9);
        ekf_fill_nan(next.jacobian, 9);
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
    anglestate_real moved[3], moved_sigma[9];
    const anglestate_real *d = delta, *s = sigma;
    anglestate_real bearings[3], f[9], g[9], covariance[9], reliability[1];
    anglestate_real next[3], next_covariance[9];
    ekf_triangulation t;
    int status;
    if (ekf == 0 || delta == 0 || delta_covariance == 0) {
        return ANGLESTATE_ERR_ARGUMENT;
    }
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
    if (ekf->mounted) {
        /* mount.py's sensor_displacement_floats: delta' = m^-1 (+) delta (+) m and A = d delta' / d delta */
        anglestate_real a[9];
        anglestate_sensor_displacement_kernel(delta, ekf->mount, moved, a);
        ekf_sandwich(a, sigma, moved_sigma, 3, 3);
        d = moved;
        s = moved_sigma;
    }
    if (ekf->mode == ANGLESTATE_EKF_BEARING_MODE) {
        int ok;
        anglestate_angular_state_predict_kernel(ekf->bearings, ekf->basis_landmarks, d, bearings, f, g,
                                                reliability);
        ok = !ekf_singular(reliability[0], ekf->singular_threshold) && ekf_all_finite(f, 9)
             && ekf_all_finite(bearings, 3) && ekf_all_finite(g, 9);
        if (ok) {
            /* F P F^T + G Sigma' G^T, each pair once (symmetric by construction). */
            ekf_sandwich(f, ekf->covariance, covariance, 3, 3);
            ekf_add_sandwich(g, s, covariance, 3, 3);
            ok = ekf_all_finite(covariance, 9);
        }
        if (ok && ekf_angular_ok(ekf, bearings, covariance, &t)) {
            ekf_commit_bearings(ekf, bearings, covariance, &t);
            return ANGLESTATE_OK;
        }
    }
    /* Pose mode, or an angular step that would end near the circle: s <- s (+) delta' from
     * the current sensor pose (in bearing mode the triangulation of the state, kept). */
    anglestate_pose_compose_kernel(ekf->sensor_pose, d, next, f, g);
    ekf_sandwich(f, ekf->sensor_covariance, next_covariance, 3, 3);
    ekf_add_sandwich(g, s, next_covariance, 3, 3);
    if (ekf_commit_pose(ekf, next, next_covariance) != 0) {
        return ANGLESTATE_ERR_SINGULAR; /* overflow */
    }
    return ANGLESTATE_OK;
}

/* Python's _joseph_flat: (I - K h^T) C (I - K h^T)^T + R K K^T, symmetrized, every entry of
 * both products (K, h 3-vectors). */
static void ekf_joseph(const anglestate_real c[9], const anglestate_real gain[3], const anglestate_real h[3],
                       anglestate_real noise, anglestate_real out[9])
{
    anglestate_real a[9], ac[9];
    int i, j, k;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            a[3 * i + j] = (i == j ? ANGLESTATE_R(1.0) : ANGLESTATE_R(0.0)) - gain[i] * h[j];
        }
    }
    ekf_product(a, c, ac);
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            anglestate_real sum = ANGLESTATE_R(0.0);
            for (k = 0; k < 3; ++k) {
                sum += ac[3 * i + k] * a[3 * j + k];
            }
            out[3 * i + j] = sum + noise * (gain[i] * gain[j]);
        }
    }
    ekf_symmetrize(out, 3);
}

/* Python's _pose_update: the pose EKF's bearing update of (pose, c) into (out, out_c).
 * Returns ANGLESTATE_OK with *gated_out set, or ANGLESTATE_ERR_SINGULAR (the pose is on the
 * landmark) or ANGLESTATE_ERR_NONFINITE (an overflow or an angle beyond MAX_ANGLE). */
static int ekf_pose_update(const anglestate_angular_ekf *ekf, const anglestate_real pose[3],
                           const anglestate_real c[9], int landmark, anglestate_real bearing,
                           anglestate_real noise, anglestate_real out[3], anglestate_real out_c[9],
                           int *gated_out)
{
    anglestate_real predicted[1], h[3], ch[3], gain[3];
    anglestate_real innovation, variance, nis;
    int i;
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
    ekf_joseph(c, gain, h, noise, out_c);
    if (!ekf_all_finite(out, 3) || !ekf_all_finite(out_c, 9)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    return ANGLESTATE_OK;
}

/* Python's _basis_update: the linear update of basis bearing k (H = e_k^T). */
static int ekf_basis_update(const anglestate_angular_ekf *ekf, int k, anglestate_real bearing, anglestate_real noise,
                            anglestate_real bearings[3], anglestate_real covariance[9], int *gated_out)
{
    const anglestate_real *p = ekf->covariance;
    anglestate_real gain[3], product[9];
    anglestate_real innovation, variance, nis;
    int i, j;
    *gated_out = 0;
    innovation = anglestate_wrap_angle(bearing - ekf->bearings[k]);
    variance = p[4 * k] + noise;
    nis = innovation * innovation / variance;
    if (ekf->gate_threshold > ANGLESTATE_R(0.0) && nis > ekf->gate_threshold) {
        *gated_out = 1;
        return ANGLESTATE_OK;
    }
    /* K = P[:, k] / S; theta = wrap(theta + K y). */
    for (i = 0; i < 3; ++i) {
        anglestate_real moved;
        gain[i] = p[3 * i + k] / variance;
        moved = ekf->bearings[i] + gain[i] * innovation;
        if (!(anglestate_fabs(moved) <= ANGLESTATE_MAX_ANGLE)) {
            return ANGLESTATE_ERR_NONFINITE; /* the covariance has blown up: refuse the step */
        }
        bearings[i] = anglestate_wrap_angle(moved);
    }
    /* Python's _joseph_unit, A P A^T + R K K^T with A = I - K e_k^T, in its rank-one steps:
     * M = A P = P - K P[k, :], A P A^T = M - M[:, k] K^T, then symmetrized as 0.5 (C + C^T). */
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            product[3 * i + j] = p[3 * i + j] - gain[i] * p[3 * k + j];
        }
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            covariance[3 * i + j] = product[3 * i + j] - product[3 * i + k] * gain[j] + noise * (gain[i] * gain[j]);
        }
    }
    ekf_symmetrize(covariance, 3);
    return ANGLESTATE_OK;
}

/* Python's _derived_update: the bearing of landmark `landmark` outside the basis, h(theta)
 * = its bearing from the triangulated sensor pose (kept), H = h_row J (J kept with it). */
static int ekf_derived_update(const anglestate_angular_ekf *ekf, int landmark, anglestate_real bearing,
                              anglestate_real noise, anglestate_real bearings[3], anglestate_real covariance[9],
                              int *gated_out)
{
    const anglestate_real *p = ekf->covariance, *j = ekf->jacobian;
    anglestate_real predicted[1], h_row[3], h[3], ph[3], gain[3];
    anglestate_real innovation, variance, nis;
    int c, r;
    *gated_out = 0;
    anglestate_bearing_to_landmark_kernel(ekf->sensor_pose, &ekf->landmarks[2 * landmark], predicted, h_row);
    if (!ekf_all_finite(predicted, 1) || !ekf_all_finite(h_row, 3)) {
        return ANGLESTATE_ERR_SINGULAR; /* the sensor is at the landmark */
    }
    for (c = 0; c < 3; ++c) {
        h[c] = h_row[0] * j[c] + h_row[1] * j[3 + c] + h_row[2] * j[6 + c];
    }
    innovation = anglestate_wrap_angle(bearing - predicted[0]);
    for (r = 0; r < 3; ++r) {
        ph[r] = p[3 * r] * h[0] + p[3 * r + 1] * h[1] + p[3 * r + 2] * h[2];
    }
    variance = h[0] * ph[0] + h[1] * ph[1] + h[2] * ph[2] + noise;
    if (!isfinite(variance)) {
        return ANGLESTATE_ERR_NONFINITE;
    }
    nis = innovation * innovation / variance;
    if (ekf->gate_threshold > ANGLESTATE_R(0.0) && nis > ekf->gate_threshold) {
        *gated_out = 1;
        return ANGLESTATE_OK;
    }
    for (r = 0; r < 3; ++r) {
        anglestate_real moved;
        gain[r] = ph[r] / variance;
        moved = ekf->bearings[r] + gain[r] * innovation;
        if (!(anglestate_fabs(moved) <= ANGLESTATE_MAX_ANGLE)) {
            return ANGLESTATE_ERR_NONFINITE;
        }
        bearings[r] = anglestate_wrap_angle(moved);
    }
    ekf_joseph(p, gain, h, noise, covariance);
    return ANGLESTATE_OK;
}

static int ekf_update(anglestate_angular_ekf *ekf, int landmark, anglestate_real bearing,
                      anglestate_real noise, int *accepted)
{
    anglestate_real bearings[3], covariance[9], next[3], next_covariance[9];
    ekf_triangulation t;
    int status, gated_out, k;
    if (ekf->mode == ANGLESTATE_EKF_BEARING_MODE) {
        for (k = 0; k < 3 && ekf->basis[k] != landmark; ++k) {
        }
        if (k < 3) {
            status = ekf_basis_update(ekf, k, bearing, noise, bearings, covariance, &gated_out);
        } else {
            status = ekf_derived_update(ekf, landmark, bearing, noise, bearings, covariance, &gated_out);
        }
        if (status != ANGLESTATE_OK || gated_out) {
            return status; /* gated out: state unchanged, *accepted == 0 */
        }
        if (!ekf_all_finite(bearings, 3) || !ekf_all_finite(covariance, 9)) {
            return ANGLESTATE_ERR_NONFINITE;
        }
        /* Keep it when clear of the circle; otherwise fuse it in pose mode from the
         * current sensor pose (the triangulation of the state, kept). */
        if (ekf_angular_ok(ekf, bearings, covariance, &t)) {
            ekf_commit_bearings(ekf, bearings, covariance, &t);
            if (accepted != 0) {
                *accepted = 1;
            }
            return ANGLESTATE_OK;
        }
    }
    status = ekf_pose_update(ekf, ekf->sensor_pose, ekf->sensor_covariance, landmark, bearing, noise, next,
                             next_covariance, &gated_out);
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
    if (!ekf->mounted) {
        if (pose != 0) {
            ekf_copy(pose, ekf->sensor_pose, 3);
        }
        if (pose_covariance != 0) {
            ekf_copy(pose_covariance, ekf->sensor_covariance, 9);
        }
        return ANGLESTATE_OK;
    }
    {   /* Python's _to_robot: p = s (+) m^-1, Jr C Jr^T symmetrized */
        anglestate_real robot[3], jr[9], c[9];
        anglestate_robot_pose_kernel(ekf->sensor_pose, ekf->mount, robot, jr); /* mount.py's robot_pose_floats */
        if (pose != 0) {
            ekf_copy(pose, robot, 3);
        }
        if (pose_covariance != 0) {
            ekf_sandwich(jr, ekf->sensor_covariance, c, 3, 3);
            ekf_symmetrize(c, 3);
            ekf_copy(pose_covariance, c, 9);
        }
    }
    return ANGLESTATE_OK;
}
