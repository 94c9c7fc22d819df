/* Hostile-case driver for the sanitizer builds (tests/test_hostile_c.py).
 *
 *   hostile_driver cases  IN OUT   IN: records of HARNESS_CASE_IN doubles (triangulation)
 *   hostile_driver filter IN OUT   IN: records of HARNESS_OP_IN doubles (filter operations)
 *
 * Doubles are native binary (the test writes them with NumPy on the same machine). Each
 * record's outputs go to OUT (HARNESS_CASE_OUT or HARNESS_OP_OUT doubles). A broken
 * contract prints "VIOLATION record N: ..." on stderr and exits 3; a sanitizer report
 * aborts (-fno-sanitize-recover). Exit 0 otherwise, with "records N" on stdout.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"

static int run(const char *mode, FILE *in, FILE *out)
{
    double record[HARNESS_CASE_IN > HARNESS_OP_IN ? HARNESS_CASE_IN : HARNESS_OP_IN];
    double result[HARNESS_CASE_OUT > HARNESS_OP_OUT ? HARNESS_CASE_OUT : HARNESS_OP_OUT];
    const int filter = strcmp(mode, "filter") == 0;
    const size_t n_in = filter ? HARNESS_OP_IN : HARNESS_CASE_IN;
    const size_t n_out = filter ? HARNESS_OP_OUT : HARNESS_CASE_OUT;
    anglestate_angular_ekf ekf;
    long count = 0;
    memset(&ekf, 0, sizeof ekf);
    while (fread(record, sizeof(double), n_in, in) == n_in) {
        const char *problem = filter ? harness_filter_op(&ekf, record, result)
                                     : harness_triangulate_case(record, result);
        if (problem != 0) {
            fprintf(stderr, "VIOLATION record %ld: %s\n", count, problem);
            return 3;
        }
        if (fwrite(result, sizeof(double), n_out, out) != n_out) {
            fprintf(stderr, "cannot write the output\n");
            return 2;
        }
        ++count;
    }
    printf("records %ld\n", count);
    return 0;
}

int main(int argc, char **argv)
{
    FILE *in, *out;
    int status;
    if (argc != 4 || (strcmp(argv[1], "cases") != 0 && strcmp(argv[1], "filter") != 0)) {
        fprintf(stderr, "usage: %s cases|filter IN OUT\n", argv[0]);
        return 2;
    }
    in = fopen(argv[2], "rb");
    out = fopen(argv[3], "wb");
    if (in == 0 || out == 0) {
        fprintf(stderr, "cannot open %s or %s\n", argv[2], argv[3]);
        return 2;
    }
    status = run(argv[1], in, out);
    fclose(in);
    if (fclose(out) != 0) {
        return 2;
    }
    return status;
}
