/* Independent reference implementation of ToTal three-landmark triangulation
 * (Pierlot & Van Droogenbroeck, IEEE T-RO 30(3), 2014), written by hand from the
 * published formulas for the tests and as the benchmark baseline. Plain C99, double.
 */
#ifndef TOTAL_REFERENCE_H
#define TOTAL_REFERENCE_H

#ifdef __cplusplus
extern "C" {
#endif

/* Pose from three bearings.
 *   bearings[3]:  theta1, theta2, theta3 to landmarks 1..3 in the robot frame (rad)
 *   landmarks[6]: x1 y1 x2 y2 x3 y3 (m)
 *   pose[3]:      x, y (m) and heading psi (rad) wrapped to (-pi, pi]
 * Returns 0, or 1 when Pierlot's determinant D is exactly 0 (pose is then NaN).
 * cot is 1/tan clamped to +-1e8 as in the published code, so bearing differences
 * of 0 or pi (robot in line with two landmarks) are only approximated. */
int total_reference(const double bearings[3], const double landmarks[6], double pose[3]);

/* The same with cot and atan2 from anglestate's inline trigonometry (anglestate_common.h)
 * instead of libm: bench/c/total_reference_trig.c. */
int total_reference_anglestate_trig(const double bearings[3], const double landmarks[6], double pose[3]);

#ifdef __cplusplus
}
#endif

#endif /* TOTAL_REFERENCE_H */
