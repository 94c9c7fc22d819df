/* ToTal with anglestate's trigonometry: total_reference.c compiled with the generated code's
 * inline sin, cos and atan2 (anglestate_common.h) in place of libm's tan and atan2, as
 * total_reference_anglestate_trig. The benchmark's like-for-like anchor of the generated
 * triangulation: the same trigonometry, so a ratio to it measures the model alone. */
#define TOTAL_WITH_ANGLESTATE_TRIG
#include "total_reference.c"
