/* Hand-written pose-state EKF (the baseline of runtime/filters.py's PoseEKF) on the
 * generated kernels in generated/c, over 1 <= n <= ANGLESTATE_MAX_LANDMARKS mapped
 * landmarks and with the laser's mount on the robot. C99, no heap, no globals with state:
 * the caller owns the anglestate_pose_ekf struct. The real type is anglestate_real (float
 * when ANGLESTATE_USE_FLOAT is defined). docs/c-backend.md describes it.
 *
 * The algorithm is PoseEKF's, step for step and in the same order of operations:
 *   state    the robot pose (x, y, psi), psi wrapped to (-pi, pi], and its 3x3 covariance P
 *   predict  pose' = pose (+) delta, P' = F P F^T + G Sigma G^T (the generated
 *            anglestate_pose_compose_kernel; each sandwich pairwise and mirrored)
 *   update   the bearing of landmark i from the sensor at pose (+) mount (the generated
 *            anglestate_mounted_bearing_kernel; anglestate_bearing_to_landmark_kernel for
 *            the zero mount), y = wrap(z - h), S = h P h^T + R, K = P h^T / S, the
 *            Mahalanobis gate, pose = pose + K y (psi wrapped), the Joseph form
 *            (I - K h) P (I - K h)^T + R K K^T entry by entry, symmetrized
 * After every step the new covariance must be positive semidefinite up to rounding
 * (Python's _still_psd: the LDL^T pivots of P / max|P_ij| + tol I positive), else the step
 * is refused with ANGLESTATE_ERR_COVARIANCE.
 *
 * Every function returns ANGLESTATE_OK or an error status and, on any error, leaves the
 * filter exactly as it was. Status codes, as the angular filter's
 * (anglestate_angular_ekf.h):
 *   ANGLESTATE_OK            (0) success (an update rejected by the gate is a success).
 *   ANGLESTATE_ERR_NONFINITE (1) an input is NaN or infinite, or a step would produce a
 *                                non-finite state or move the heading beyond
 *                                ANGLESTATE_MAX_ANGLE before wrapping it.
 *   ANGLESTATE_ERR_SINGULAR  (2) update: the sensor is on the detected landmark (its
 *                                bearing is undefined).
 *   ANGLESTATE_ERR_ARGUMENT  (3) a NULL pointer (other than the mount), count outside
 *                                1 .. ANGLESTATE_MAX_LANDMARKS, a sigma that is not
 *                                positive or whose square is not a positive normal real,
 *                                or an angle (start heading, mount yaw, delta[2], bearing)
 *                                beyond +-ANGLESTATE_MAX_ANGLE.
 *   ANGLESTATE_ERR_INDEX     (4) update: landmark index outside 0 .. count-1.
 *   ANGLESTATE_ERR_COVARIANCE(5) an input covariance is not symmetric positive
 *                                semidefinite (as the angular filter checks it), or a
 *                                step's covariance came out indefinite beyond rounding.
 */
#ifndef ANGLESTATE_POSE_FILTER_H
#define ANGLESTATE_POSE_FILTER_H

#include <stddef.h>

#include "anglestate.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef ANGLESTATE_MAX_LANDMARKS
#ifdef ANGLESTATE_EKF_MAX_LANDMARKS
#define ANGLESTATE_MAX_LANDMARKS ANGLESTATE_EKF_MAX_LANDMARKS
#else
#define ANGLESTATE_MAX_LANDMARKS 32
#endif
#endif
#if ANGLESTATE_MAX_LANDMARKS < 3
#error "ANGLESTATE_MAX_LANDMARKS must be at least 3"
#endif
#ifndef ANGLESTATE_ERR_INDEX
#define ANGLESTATE_ERR_INDEX 4
#endif
#ifndef ANGLESTATE_ERR_COVARIANCE
#define ANGLESTATE_ERR_COVARIANCE 5
#endif

/* Relative tolerance of the covariance checks (inputs and every step's result): Python's
 * 1e-9 in double, 1e-5 in float (as ANGLESTATE_EKF_COVARIANCE_TOLERANCE). */
#ifndef ANGLESTATE_POSE_EKF_TOLERANCE
#ifdef ANGLESTATE_USE_FLOAT
#define ANGLESTATE_POSE_EKF_TOLERANCE ANGLESTATE_R(1e-5)
#else
#define ANGLESTATE_POSE_EKF_TOLERANCE ANGLESTATE_R(1e-9)
#endif
#endif

/* The filter. Caller-owned; fill it with anglestate_pose_ekf_init. The fields may be read;
 * change them only through the functions below. */
typedef struct anglestate_pose_ekf {
    int count;                                               /* number of landmarks, 1..MAX */
    anglestate_real landmarks[2 * ANGLESTATE_MAX_LANDMARKS]; /* x1 y1 x2 y2 ... (m) */
    anglestate_real pose[3];                                 /* robot x, y (m), psi (rad), wrapped */
    anglestate_real covariance[9];                           /* P, 3x3 row-major */
    anglestate_real bearing_variance;                        /* R = bearing_sigma^2 (rad^2) */
    anglestate_real gate_threshold;                          /* Mahalanobis^2 gate; <= 0: off */
    anglestate_real mount[3];                                /* the sensor's pose in the robot frame */
    int mounted;                                             /* 0 for the zero mount */
    anglestate_real last_nis; /* y^2 / S of the last update that was not refused (NaN before) */
} anglestate_pose_ekf;

/* sizeof(anglestate_pose_ekf), for bindings that allocate it as an opaque buffer. */
size_t anglestate_pose_ekf_size(void);

/* Start from a robot pose estimate (psi wrapped) and its covariance (symmetrized).
 *   count, landmarks  1 .. ANGLESTATE_MAX_LANDMARKS landmarks x1 y1 x2 y2 ... (m), finite
 *   pose              robot x, y (m), psi (rad), finite, |psi| <= ANGLESTATE_MAX_ANGLE
 *   pose_covariance   3x3 row-major, symmetric positive semidefinite
 *   bearing_sigma     standard deviation of a bearing (rad), > 0, its square a normal real
 *   gate_threshold    Mahalanobis^2 threshold on y^2/S; <= 0 disables the gate; finite
 *   mount             the laser's pose in the robot frame (mx, my, mpsi), finite; NULL:
 *                     the zero mount
 * On error *ekf is untouched. */
int anglestate_pose_ekf_init(anglestate_pose_ekf *ekf, int count, const anglestate_real *landmarks,
                             const anglestate_real pose[3], const anglestate_real pose_covariance[9],
                             anglestate_real bearing_sigma, anglestate_real gate_threshold,
                             const anglestate_real *mount);

/* pose <- pose (+) delta, P <- F P F^T + G Sigma G^T (delta the robot's body-frame
 * displacement, Sigma its 3x3 covariance, symmetric positive semidefinite). */
int anglestate_pose_ekf_predict(anglestate_pose_ekf *ekf, const anglestate_real delta[3],
                                const anglestate_real delta_covariance[9]);

/* Bearing z (sensor frame, may be unwrapped) of landmark `landmark` (0-based). Gated out:
 * *accepted = 0, state unchanged, last_nis set, ANGLESTATE_OK. `accepted` may be NULL; on
 * error it is set to 0. */
int anglestate_pose_ekf_update(anglestate_pose_ekf *ekf, int landmark, anglestate_real bearing, int *accepted);

/* The same with this detection's own standard deviation sigma (rad). */
int anglestate_pose_ekf_update_sigma(anglestate_pose_ekf *ekf, int landmark, anglestate_real bearing,
                                     anglestate_real sigma, int *accepted);

/* The same with this detection's own variance sigma^2 (rad^2, a positive normal real). */
int anglestate_pose_ekf_update_variance(anglestate_pose_ekf *ekf, int landmark, anglestate_real bearing,
                                        anglestate_real variance, int *accepted);

/* Current robot pose and its covariance (copies); either output may be NULL. */
int anglestate_pose_ekf_pose(const anglestate_pose_ekf *ekf, anglestate_real pose[3],
                             anglestate_real pose_covariance[9]);

#ifdef __cplusplus
}
#endif

#endif /* ANGLESTATE_POSE_FILTER_H */
