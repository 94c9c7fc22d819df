/* Hand-written angular-state EKF (Font-Llagunes & Batlle 2009, Section 4) on top of the
 * generated kernels in generated/c, over any 3 <= n <= ANGLESTATE_MAX_LANDMARKS mapped
 * landmarks and with the laser's mount on the robot. Compile with -I generated/c together
 * with the generated .c files. C99, no heap, no globals with state: the caller owns the
 * anglestate_angular_ekf struct. The real type is anglestate_real (float when
 * ANGLESTATE_USE_FLOAT is defined). docs/c-filter.md describes the design.
 *
 * The algorithm is runtime/filters.py's AngularStateEKF, step for step:
 *   basis      the state is the bearings of three of the landmarks (the basis, indices
 *              i < j < k): at init the triplet whose circle is the most standard
 *              deviations (first order) from the start pose, the first in
 *              lexicographic (itertools.combinations) order among equals; (0, 1, 2) for
 *              n = 3
 *   frame      everything inside is in the sensor frame: the start s = p (+) m with
 *              covariance Js C Js^T, the odometry delta' = m^-1 (+) delta (+) m with
 *              A Sigma A^T, the output p = s (+) m^-1 with Jr C Jr^T (m the mount; the
 *              generated anglestate_sensor_pose, _sensor_displacement and _robot_pose
 *              kernels; a zero mount skips all of it)
 *   state      theta (the basis bearings, wrapped to (-pi, pi]) and its 3x3 covariance P
 *   predict    theta' = f(theta, delta'), P' = F P F^T + G Sigma' G^T
 *   update     a basis landmark: z = theta_k + noise (H = e_k^T); any other landmark j:
 *              the bearing of j from the triangulated sensor pose, H = h_j J (J the
 *              triangulation Jacobian); Mahalanobis gate, Joseph form, symmetrized
 *   switch     after every committed angular step, when the pose is nearer than
 *              margin_leave standard deviations to the basis circle and another triplet is
 *              the best (as at init), the basis becomes that triplet (theta = bearings of
 *              the pose, P = H (J P J^T) H^T)
 *   pose       triangulate(theta), covariance J P J^T, carried to the robot
 *
 * Every function returns ANGLESTATE_OK or an error status and, on any error, leaves the
 * filter exactly as it was (results are computed in locals and committed at the end).
 *
 * Status codes (ANGLESTATE_OK, _ERR_NONFINITE, _ERR_SINGULAR, _ERR_ARGUMENT come from
 * anglestate_common.h; the last two are added here):
 *   ANGLESTATE_OK            (0) success (an update rejected by the gate is a success).
 *   ANGLESTATE_ERR_NONFINITE (1) an input is NaN or infinite (landmarks, mount, pose,
 *                                covariance, sigma, gate threshold, delta, delta
 *                                covariance, bearing), the start carried through the mount
 *                                overflows, or an update would produce a non-finite state
 *                                or move a bearing beyond ANGLESTATE_MAX_ANGLE before
 *                                wrapping it.
 *   ANGLESTATE_ERR_SINGULAR  (2) the bearings cannot be triangulated: |D| <= epsilon l^2,
 *                                l the largest distance between two basis landmarks (the
 *                                sensor is on or near the circle through them), a kernel
 *                                result is not finite, the sensor is on the detected
 *                                landmark (update), a predict overflows, or two landmarks
 *                                are closer than 1e-9 x max(1 m, largest |coordinate|)
 *                                (init only).
 *   ANGLESTATE_ERR_ARGUMENT  (3) a NULL pointer (other than the mount), count < 3 or
 *                                count > ANGLESTATE_MAX_LANDMARKS, bearing_sigma <= 0 (or
 *                                sigma^2 not a positive finite number), epsilon <= 0, or
 *                                an angle (start heading, mount yaw, delta[2], bearing)
 *                                beyond +-ANGLESTATE_MAX_ANGLE (1e9 rad in double, 1e4 in
 *                                float; anglestate_common.h).
 *   ANGLESTATE_ERR_INDEX     (4) update: landmark index outside 0 .. count-1.
 *   ANGLESTATE_ERR_COVARIANCE(5) a covariance (pose_covariance, delta_covariance) is not
 *                                symmetric positive semidefinite; see below.
 *
 * Covariance check (as Python's _covariance): with scale = max |m_ij| and
 * tol = ANGLESTATE_EKF_COVARIANCE_TOLERANCE, the matrix is refused when
 * max |m_ij - m_ji| > tol * scale, or when the symmetrized matrix has an eigenvalue
 * below -tol * scale. The eigenvalue test is an LDL^T (Cholesky) factorization of
 * (m / scale) + tol * I: every pivot must be > 0, which holds exactly when the lowest
 * eigenvalue of m exceeds -tol * scale (up to rounding). The zero matrix is accepted.
 * The symmetrized matrix is what the filter uses.
 */
#ifndef ANGLESTATE_ANGULAR_EKF_H
#define ANGLESTATE_ANGULAR_EKF_H

#include <stddef.h>

#include "anglestate.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Capacity: the largest landmark count init takes (the struct holds 2 x this many
 * coordinates). ANGLESTATE_EKF_MAX_LANDMARKS, its old name, still works: defined alone it
 * sets the capacity, and it is always defined as an alias. */
#ifndef ANGLESTATE_MAX_LANDMARKS
#ifdef ANGLESTATE_EKF_MAX_LANDMARKS
#define ANGLESTATE_MAX_LANDMARKS ANGLESTATE_EKF_MAX_LANDMARKS
#else
#define ANGLESTATE_MAX_LANDMARKS 32
#endif
#endif
#ifndef ANGLESTATE_EKF_MAX_LANDMARKS
#define ANGLESTATE_EKF_MAX_LANDMARKS ANGLESTATE_MAX_LANDMARKS
#endif
#if ANGLESTATE_MAX_LANDMARKS < 3
#error "ANGLESTATE_MAX_LANDMARKS must be at least 3"
#endif

#ifndef ANGLESTATE_ERR_INDEX
#define ANGLESTATE_ERR_INDEX 4      /* landmark index out of range */
#endif
#ifndef ANGLESTATE_ERR_COVARIANCE
#define ANGLESTATE_ERR_COVARIANCE 5 /* covariance not symmetric positive semidefinite */
#endif

/* Relative tolerance of the covariance checks: Python's 1e-9 in double; in float a few
 * hundred ulp (float rounding alone puts a rank-deficient covariance's lowest eigenvalue
 * near -1e-7 x scale). Define before including this header to change it. */
#ifndef ANGLESTATE_EKF_COVARIANCE_TOLERANCE
#ifdef ANGLESTATE_USE_FLOAT
#define ANGLESTATE_EKF_COVARIANCE_TOLERANCE ANGLESTATE_R(1e-5)
#else
#define ANGLESTATE_EKF_COVARIANCE_TOLERANCE ANGLESTATE_R(1e-9)
#endif
#endif

/* The two modes (Python's AngularStateEKF.mode): the angular state, or, where no triplet
 * is clear of its circle and the bearings stop determining the pose, the sensor pose
 * itself (pose mode: pose (+) delta' and the nonlinear bearing update, as the pose EKF).
 * The filter enters pose mode when a step would leave the pose less than margin_enter
 * standard deviations (first order) from the basis circle, or bearings that cannot be
 * triangulated: that step is taken in pose mode from the triangulated start instead. It
 * goes back, to the best triplet (theta = bearings of the pose, P = H C H^T), once the pose
 * is more than margin_leave standard deviations from that triplet's circle. In pose mode
 * `bearings` and `covariance` hold the bearings of the pose and H C H^T. Every step keeps
 * the sensor pose, its covariance and (in bearing mode) the triangulation Jacobian in
 * `sensor_pose`, `sensor_covariance` and `jacobian` (in bearing mode the triangulation of
 * the new state, which the step computes anyway to test the margin), so that
 * anglestate_angular_ekf_pose only carries them through the mount. Change the fields only
 * through the functions. */
#define ANGLESTATE_EKF_BEARING_MODE 0
#define ANGLESTATE_EKF_POSE_MODE 1
#ifndef ANGLESTATE_EKF_CIRCLE_MARGIN_ENTER
#define ANGLESTATE_EKF_CIRCLE_MARGIN_ENTER ANGLESTATE_R(4.0)
#endif
#ifndef ANGLESTATE_EKF_CIRCLE_MARGIN_LEAVE
#define ANGLESTATE_EKF_CIRCLE_MARGIN_LEAVE ANGLESTATE_R(8.0)
#endif

/* The filter. Caller-owned; fill it with anglestate_angular_ekf_init. The fields may be
 * read; change them only through the functions below. */
typedef struct anglestate_angular_ekf {
    int count;                                               /* number of landmarks, 3..MAX */
    anglestate_real landmarks[2 * ANGLESTATE_MAX_LANDMARKS]; /* x1 y1 x2 y2 ... (m) */
    int basis[3];                           /* indices i < j < k of the basis landmarks */
    anglestate_real basis_landmarks[6];     /* their coordinates, as the kernels take them */
    anglestate_real bearings[3];            /* state theta (rad, sensor frame), wrapped */
    anglestate_real covariance[9];          /* P, 3x3 row-major */
    anglestate_real bearing_variance;       /* R = bearing_sigma^2 (rad^2) */
    anglestate_real gate_threshold;         /* Mahalanobis^2 gate; <= 0: off */
    anglestate_real epsilon;                /* singular threshold, relative */
    anglestate_real singular_threshold;     /* epsilon l^2 of the basis (m^2) */
    int mode;                      /* ANGLESTATE_EKF_BEARING_MODE or ANGLESTATE_EKF_POSE_MODE */
    anglestate_real sensor_pose[3];       /* the sensor pose x, y (m), psi (rad): the state in */
    anglestate_real sensor_covariance[9]; /* pose mode, else the triangulation of theta (J P J^T) */
    anglestate_real jacobian[9];          /* J = d pose / d theta of that triangulation */
    anglestate_real circle[5];            /* x1, y1, alpha, beta, gamma of the basis circle */
    anglestate_real margin_enter;         /* pose mode below this many sigmas from the circle */
    anglestate_real margin_leave;         /* switch / back to the bearings beyond this many */
    anglestate_real mount[3];             /* the sensor's pose in the robot frame */
    int mounted;                          /* 0 for the zero mount: no transforms at all */
    long switches;                        /* how many times the basis changed */
} anglestate_angular_ekf;

/* sizeof(anglestate_angular_ekf), for bindings that allocate it as an opaque buffer. */
size_t anglestate_angular_ekf_size(void);

/* Start the filter from a robot pose estimate: s = pose (+) mount with covariance
 * Js C Js^T, the basis the triplet farthest (in standard deviations) from its circle,
 * theta_i = bearing from s to basis landmark i (anglestate_bearing_to_landmark_kernel),
 * P = H C H^T symmetrized, H the 3x3 stack of bearing Jacobian rows.
 *   count            number of landmarks, 3 .. ANGLESTATE_MAX_LANDMARKS
 *   landmarks        2*count values x1 y1 x2 y2 ... (m), finite and distinct
 *   pose             robot x, y (m), psi (rad), finite (psi is wrapped first)
 *   pose_covariance  3x3 row-major, symmetric positive semidefinite (see above)
 *   bearing_sigma    standard deviation of a bearing detection (rad), > 0
 *   gate_threshold   Mahalanobis^2 threshold on y^2/S (the chi^2 1-dof quantile, e.g.
 *                    10.8276 for 0.999); <= 0 disables the gate; must be finite
 *   epsilon          singular threshold relative to the layout, > 0: the bearings are
 *                    singular when |D| <= epsilon l^2, l the largest distance between
 *                    two basis landmarks; e.g. ANGLESTATE_SINGULAR_EPSILON (1e-9 in double,
 *                    as Python's default; 1e-4 in float)
 *   mount            the laser's pose in the robot frame, mx, my (m), mpsi (rad), finite,
 *                    |mpsi| <= ANGLESTATE_MAX_ANGLE; NULL means the zero mount (the sensor
 *                    at the robot's centre, facing forward), as does (0, 0, 0)
 * Refuses a start whose bearings are singular to triangulate (ANGLESTATE_ERR_SINGULAR);
 * a start less than ANGLESTATE_EKF_CIRCLE_MARGIN_ENTER sigmas from the basis circle
 * starts in pose mode.
 * On error *ekf is untouched. */
int anglestate_angular_ekf_init(anglestate_angular_ekf *ekf, int count,
                                const anglestate_real *landmarks,
                                const anglestate_real pose[3],
                                const anglestate_real pose_covariance[9],
                                anglestate_real bearing_sigma, anglestate_real gate_threshold,
                                anglestate_real epsilon, const anglestate_real *mount);

/* The pose-mode and switch margins (standard deviations; 0 <= enter <= leave, finite);
 * init sets ANGLESTATE_EKF_CIRCLE_MARGIN_ENTER and _LEAVE (4 and 8, as Python's default). */
int anglestate_angular_ekf_set_circle_margin(anglestate_angular_ekf *ekf, anglestate_real enter,
                                             anglestate_real leave);

/* Odometry step: delta' = mount^-1 (+) delta (+) mount, Sigma' = A Sigma A^T (skipped for
 * the zero mount); theta' = f(theta, delta'), P' = F P F^T + G Sigma' G^T
 * (anglestate_angular_state_predict_kernel); in pose mode (or when the angular step would
 * end near the circle) s' = s (+) delta' (anglestate_pose_compose_kernel).
 *   delta             robot body-frame displacement dx, dy (m), dpsi (rad), finite
 *   delta_covariance  3x3 row-major Sigma, symmetric positive semidefinite
 * ANGLESTATE_ERR_SINGULAR when a result is not finite (an overflow); the state is then
 * unchanged. */
int anglestate_angular_ekf_predict(anglestate_angular_ekf *ekf, const anglestate_real delta[3],
                                   const anglestate_real delta_covariance[9]);

/* Bearing detection z (sensor frame) of landmark `landmark` (0-based, any of the count).
 * A basis landmark k: innovation y = wrap(z - theta_k), S = P_kk + R, K = P[:, k] / S. Any
 * other landmark j: y = wrap(z - h_j(s)), h_j the bearing of j from the kept sensor pose s,
 * H = h_j' J, S = H P H^T + R, K = P H^T / S (ANGLESTATE_ERR_SINGULAR when s is on j). With
 * the gate on and y^2/S > gate_threshold the detection is rejected: *accepted = 0, the
 * state is unchanged and the status is ANGLESTATE_OK. Otherwise theta = wrap(theta + K y),
 * P = (I - K H) P (I - K H)^T + R K K^T, symmetrized, and *accepted = 1. `accepted` may be
 * NULL; on error it is set to 0. z may be unwrapped (any finite value). In pose mode, or
 * when the linear update would leave the bearings near the circle or inconsistent, the
 * detection is fused as the pose EKF does (h the bearing's Jacobian row, S = h C h^T + R). */
int anglestate_angular_ekf_update(anglestate_angular_ekf *ekf, int landmark,
                                  anglestate_real bearing, int *accepted);

/* The same with this detection's own standard deviation sigma (rad, > 0) instead of the
 * filter's bearing_sigma (ANGLESTATE_ERR_ARGUMENT for sigma <= 0 or sigma^2 not positive
 * and finite, ANGLESTATE_ERR_NONFINITE for NaN or inf). */
int anglestate_angular_ekf_update_sigma(anglestate_angular_ekf *ekf, int landmark,
                                        anglestate_real bearing, anglestate_real sigma, int *accepted);

/* Current robot pose x, y (m), psi (rad, wrapped) and its covariance (3x3 row-major): the
 * kept sensor pose (the triangulation of theta and J P J^T in bearing mode, the state in
 * pose mode) carried through the mount, p = s (+) mount^-1, Jr C Jr^T symmetrized (a copy
 * for the zero mount). Either output may be NULL. Always ANGLESTATE_OK for a filter that
 * init accepted (ANGLESTATE_ERR_ARGUMENT, outputs NaN, for a NULL filter). */
int anglestate_angular_ekf_pose(const anglestate_angular_ekf *ekf, anglestate_real pose[3],
                                anglestate_real pose_covariance[9]);

#ifdef __cplusplus
}
#endif

#endif /* ANGLESTATE_ANGULAR_EKF_H */
