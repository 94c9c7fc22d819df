/* Triangulation from n >= 3 bearings in C99 (docs/triangulation-n.md): the maximum-
 * likelihood sensor pose under independent Gaussian bearing noise, by the solver of
 * runtime/pose_solver.py with its stopping rule, on top of the generated kernels in
 * generated/c (anglestate_triangulate* for the start and for three bearings,
 * anglestate_bearing_normal_terms for the normal equations). Compile with -I generated/c
 * together with the generated .c files. No heap, no state: the caller owns every array (up
 * to ANGLESTATE_MAX_LANDMARKS bearings). The real type is anglestate_real (float when
 * ANGLESTATE_USE_FLOAT is defined).
 */
#ifndef ANGLESTATE_TRIANGULATE_N_H
#define ANGLESTATE_TRIANGULATE_N_H

#include "anglestate_common.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef ANGLESTATE_MAX_LANDMARKS
#define ANGLESTATE_MAX_LANDMARKS 32
#endif

/* The ML pose of n bearings.
 *   in  n: the number of bearings and landmarks, 3 <= n <= ANGLESTATE_MAX_LANDMARKS
 *   in  bearings[n]: rad, sensor frame; NaN (or beyond +-ANGLESTATE_MAX_ANGLE) = missing
 *   in  landmarks[2n]: x1, y1, x2, y2, ... (m), finite
 *   in  weights[n]: 1/sigma_i^2, >= 0 (0: missing), or NULL for equal weights
 *   in  start[3]: a pose to start Gauss-Newton from, or NULL (the closed-form start; also
 *       used when Gauss-Newton from start fails)
 *   in  epsilon: the relative singular threshold (ANGLESTATE_SINGULAR_EPSILON, say)
 *   out pose[3]: the sensor pose x, y (m), heading (rad) wrapped to (-pi, pi]
 *   out jacobian[3n] (or NULL): row-major d pose / d bearings = (H^T W H)^-1 H^T W, zero
 *       columns for missing bearings (H^-1 of the three with exactly three)
 *   out information[9] (or NULL): H^T W H, row-major
 * Exactly three usable bearings: the generated closed form on them. Returns ANGLESTATE_OK,
 * or ANGLESTATE_ERR_ARGUMENT (n out of range, a NULL bearings, landmarks or pose, epsilon
 * not positive and finite, a negative or NaN weight), ANGLESTATE_ERR_NONFINITE (a
 * landmark, weight or start not finite), ANGLESTATE_ERR_SINGULAR (fewer than three usable
 * bearings, the closed form singular, the solver not converged in 50 evaluations, the relative squared position GDOP x epsilon >= 1,
 * or the pose within 1e-9 l of a landmark it has a bearing to). On any error every output
 * is NaN. */
int anglestate_triangulate_n(int n,
                             const anglestate_real bearings[],
                             const anglestate_real landmarks[],
                             const anglestate_real weights[],
                             const anglestate_real start[3],
                             anglestate_real epsilon,
                             anglestate_real pose[3],
                             anglestate_real jacobian[],
                             anglestate_real information[9]);

#ifdef __cplusplus
}
#endif

#endif /* ANGLESTATE_TRIANGULATE_N_H */
