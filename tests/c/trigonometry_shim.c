/* The generated sin, cos, wrap and atan2 of anglestate_common.h over arrays of doubles, for
 * tests/test_trigonometry.py (ctypes), in each build of its BUILDS. */
#include "anglestate_common.h"
void shim_sin_cos(const double *x, double *out, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        const anglestate_real v = (anglestate_real)x[i];
        out[2 * i] = (double)anglestate_sin(v);
        out[2 * i + 1] = (double)anglestate_cos(v);
    }
}
void shim_wrap(const double *x, double *out, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        out[i] = (double)anglestate_wrap_angle((anglestate_real)x[i]);
    }
}
void shim_atan2(const double *yx, double *out, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        out[i] = (double)anglestate_atan2((anglestate_real)yx[2 * i], (anglestate_real)yx[2 * i + 1]);
    }
}
