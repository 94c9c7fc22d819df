/* libFuzzer harness for the generated triangulation entry points and kernels.
 *
 * Input: a 16-bit little-endian mask, then doubles (native byte order). Bit i of the mask
 * set means "the next double replaces field i" of a well-conditioned default case
 * (bearings[3], landmarks[6], sigma[3], epsilon, delta[3]; see harness.h), so that short
 * inputs change a few fields and leave the rest realistic. Fewer than two bytes: the
 * default case. A broken contract (harness_triangulate_case) aborts, as does any
 * sanitizer report.
 *
 *   clang -fsanitize=fuzzer,address,undefined,float-cast-overflow -g -O1 \
 *         -Igenerated/c -Iruntime/c -Itests/fuzz tests/fuzz/fuzz_triangulate.c \
 *         generated/c/\*.c runtime/c/anglestate_angular_ekf.c -lm -o fuzz_triangulate
 * (see tests/fuzz/README.md for campaigns).
 */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"

/* Bearings seen from (0.1, 0.2, 0.3) in the paper's room. */
static const double DEFAULT_CASE[HARNESS_CASE_IN] = {
    1.2828402081211103, -2.8198327339497306, -0.8217541939697498,
    0.0, 4.0, -3.5, -2.0, 3.5, -2.0,
    1e-3, 1e-3, 1e-3, 1e-9,
    0.005, 0.0, 0.004};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    double in[HARNESS_CASE_IN], out[HARNESS_CASE_OUT];
    const char *problem;
    size_t offset = 2;
    unsigned mask;
    int i;
    memcpy(in, DEFAULT_CASE, sizeof in);
    if (size >= 2) {
        mask = (unsigned)data[0] | ((unsigned)data[1] << 8);
        for (i = 0; i < HARNESS_CASE_IN && offset + sizeof(double) <= size; ++i) {
            if (mask & (1u << i)) {
                memcpy(&in[i], data + offset, sizeof(double));
                offset += sizeof(double);
            }
        }
    }
    problem = harness_triangulate_case(in, out);
    if (problem != 0) {
        fprintf(stderr, "VIOLATION: %s\n", problem);
        abort();
    }
    return 0;
}
