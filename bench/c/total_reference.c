/* Independent ToTal triangulation, see total_reference.h: the tests' reference and the
 * benchmark baseline (bench/), written from the published formulas.
 *
 * Compiled as it is, it takes cot and atan2 from libm (total_reference). Compiled with
 * TOTAL_WITH_ANGLESTATE_TRIG (bench/c/total_reference_trig.c) the same formulas take them
 * from the generated code's inline sin, cos and atan2 (anglestate_common.h), as
 * total_reference_anglestate_trig: the benchmark's like-for-like anchor, whose ratio is the
 * model's and not the trigonometry's. */
#include "total_reference.h"

#include <math.h>

#ifdef TOTAL_WITH_ANGLESTATE_TRIG
#include "anglestate_common.h"
#define TOTAL_NAME total_reference_anglestate_trig
#define TOTAL_ATAN2 anglestate_atan2
/* cot a = cos a / sin a from the one inline sin-cos pair: one division, as 1/tan */
#define TOTAL_RAW_COT(a) (anglestate_cos(a) / anglestate_sin(a))
#else
#define TOTAL_NAME total_reference
#define TOTAL_ATAN2 atan2
#define TOTAL_RAW_COT(a) (1.0 / tan(a))
#endif

#define TOTAL_COT_MAX 1e8
#define TOTAL_PI 3.14159265358979323846
#define TOTAL_TWO_PI 6.28318530717958647692

/* cot(a) = 1/tan(a) (cos/sin with the inline trigonometry), clamped to [-1e8, 1e8]
 * (tan(0) = 0 gives +-inf before clamping).
 * Written with comparisons rather than fmin/fmax so that NaN propagates. */
static double total_clamp(double value)
{
    if (value > TOTAL_COT_MAX) {
        return TOTAL_COT_MAX;
    }
    if (value < -TOTAL_COT_MAX) {
        return -TOTAL_COT_MAX;
    }
    return value;
}

static double total_cot(double a)
{
    return total_clamp(TOTAL_RAW_COT(a));
}

/* Floor-mod wrap onto (-pi, pi]: a - 2 pi ceil((a - pi) / 2 pi). */
static double total_wrap(double a)
{
    return a - TOTAL_TWO_PI * ceil((a - TOTAL_PI) / TOTAL_TWO_PI);
}

int TOTAL_NAME(const double bearings[3], const double landmarks[6], double pose[3])
{
    const double x1 = landmarks[0], y1 = landmarks[1];
    const double x2 = landmarks[2], y2 = landmarks[3];
    const double x3 = landmarks[4], y3 = landmarks[5];

    /* Landmarks 1 and 3 relative to landmark 2. */
    const double x1p = x1 - x2, y1p = y1 - y2;
    const double x3p = x3 - x2, y3p = y3 - y2;

    /* Cotangents of the bearing differences; T31 = cot(theta1 - theta3) from the
     * cotangent addition formula, clamped like the other two. */
    const double t12 = total_cot(bearings[1] - bearings[0]);
    const double t23 = total_cot(bearings[2] - bearings[1]);
    const double t31 = total_clamp((1.0 - t12 * t23) / (t12 + t23));

    /* Twice the centres of the three circles through two landmarks and the robot. */
    const double x12p = x1p + t12 * y1p;
    const double y12p = y1p - t12 * x1p;
    const double x23p = x3p - t23 * y3p;
    const double y23p = y3p + t23 * x3p;
    const double x31p = (x3p + x1p) + t31 * (y3p - y1p);
    const double y31p = (y3p + y1p) - t31 * (x3p - x1p);

    const double k31p = x1p * x3p + y1p * y3p + t31 * (x1p * y3p - x3p * y1p);
    const double d = (x12p - x23p) * (y23p - y31p) - (y12p - y23p) * (x23p - x31p);

    double k, x, y;

    if (d == 0.0) {
        pose[0] = (double)NAN;
        pose[1] = (double)NAN;
        pose[2] = (double)NAN;
        return 1;
    }

    /* One division by D, shared by both coordinates, as in the published code. */
    k = k31p / d;
    x = x2 + k * (y12p - y23p);
    y = y2 + k * (x23p - x12p);
    pose[0] = x;
    pose[1] = y;
    pose[2] = total_wrap(TOTAL_ATAN2(y1 - y, x1 - x) - bearings[0]);
    return 0;
}
