/* libFuzzer harness for the C angular-state EKF (runtime/c/anglestate_angular_ekf.c).
 *
 * The filter starts from a good init in the paper's room; the input is a sequence of
 * operations, each a code byte (mod 5: 0 init, 1 predict, 2 update, 3 pose, 4 NULL
 * probes), a count byte (mod 24) and that many doubles (native byte order) replacing the
 * first arguments of a realistic template (harness.h's layout): an update defaults to the
 * filter's own bearing of landmark 0 plus 1 mrad, a predict to a 5 mm step. At most 256
 * operations. After every operation harness_filter_op checks the contract: an error
 * leaves the filter's bytes unchanged, an OK state is finite, wrapped and symmetric, the
 * pose outputs agree with their status. A broken contract aborts.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"

static const double INIT[HARNESS_OP_IN] = {
    0, 0.0, 4.0, -3.5, -2.0, 3.5, -2.0, 0.3, 0.2, 0.1,
    4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 1e-4,
    1e-3, 10.827566170662733, 1e-9, 3, 0};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void fail(const char *problem, int operation)
{
    fprintf(stderr, "VIOLATION operation %d: %s\n", operation, problem);
    abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    anglestate_angular_ekf ekf;
    double op[HARNESS_OP_IN], out[HARNESS_OP_OUT];
    const char *problem;
    size_t offset = 0;
    int operation = 0;
    memset(&ekf, 0, sizeof ekf);
    problem = harness_filter_op(&ekf, INIT, out);
    if (problem != 0 || out[0] != 0.0) {
        fail(problem != 0 ? problem : "the default init failed", -1);
    }
    while (offset + 2 <= size && operation < 256) {
        const int code = data[offset] % 5;
        const int count = data[offset + 1] % 24;
        int i;
        offset += 2;
        memset(op, 0, sizeof op);
        switch (code) {
        case 0:
            memcpy(op, INIT, sizeof op);
            break;
        case 1:
            op[1] = 0.005;
            op[3] = 0.004;
            op[4] = op[8] = op[12] = 4e-8;
            break;
        case 2:
            op[1] = 0.0;
            op[2] = (double)ekf.bearings[0] + 1e-3;
            break;
        default:
            break;
        }
        op[0] = code;
        for (i = 0; i < count && offset + sizeof(double) <= size; ++i) {
            memcpy(&op[1 + i], data + offset, sizeof(double));
            offset += sizeof(double);
        }
        problem = harness_filter_op(&ekf, op, out);
        if (problem != 0) {
            fail(problem, operation);
        }
        ++operation;
    }
    return 0;
}
