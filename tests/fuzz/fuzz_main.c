/* A standalone random/mutational driver for the fuzz harnesses, for machines without
 * clang's libFuzzer: link it with fuzz_triangulate.c or fuzz_filter.c (gcc or clang, with
 * -fsanitize=address,undefined,float-cast-overflow) and run
 *
 *   ./fuzz_x [-seed=N] [-runs=N] [-max_total_time=S] [CORPUS_DIR_OR_FILE ...]
 *
 * Every corpus file is run once as it is, then inputs are either mutated corpus entries
 * (bit flips, random bytes, an 8-byte field replaced by an interesting double, insertion,
 * deletion, splicing) or fresh random inputs built from interesting doubles and random
 * bytes. Deterministic for a seed. Prints "executed N inputs in S s" at the end. A
 * harness violation or sanitizer report aborts with a non-zero exit, as under libFuzzer,
 * and the input that did it is written to ./crash-standalone (replay it by passing the
 * file as the only argument with -runs=0).
 */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

#define MAX_INPUT 2048
#define MAX_CORPUS 4096

static uint8_t *corpus[MAX_CORPUS];
static size_t corpus_size[MAX_CORPUS];
static size_t corpus_count;
static uint64_t state = 0x9E3779B97F4A7C15ull;
static const uint8_t *current;
static size_t current_size;

static void save_current(int signal_number)
{
    /* async-signal-safe: open, write, close, then die with the same signal */
    const int fd = open("crash-standalone", O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
        if (current_size > 0 && write(fd, current, current_size) < 0) {
            current_size = 0;
        }
        close(fd);
    }
    signal(signal_number, SIG_DFL);
    raise(signal_number);
}

static void run_one(const uint8_t *data, size_t size)
{
    current = data;
    current_size = size;
    LLVMFuzzerTestOneInput(data, size);
}

static uint64_t next_random(void)
{
    /* xorshift64* */
    state ^= state >> 12;
    state ^= state << 25;
    state ^= state >> 27;
    return state * 0x2545F4914F6CDD1Dull;
}

static size_t below(size_t n)
{
    return n == 0 ? 0 : (size_t)(next_random() % (uint64_t)n);
}

static double interesting(void)
{
    static const double values[] = {
        0.0, -0.0, 1.0, -1.0, 3.141592653589793, -3.141592653589793, 6.283185307179586,
        1e-9, 1e-12, 1e-300, 5e-324, 2.2250738585072014e-308, 1e6, -1e6, 1e9, 1e15, 1e16, 1e17,
        1e300, -1e300, 1.7976931348623157e308, 3.4028234663852886e38, 1e39, 1.4e-45,
        4.0, -3.5, -2.0, 3.5, 1e-3, 1e-4, 4e-4, 10.827566170662733, 2147483647.0, -2147483648.0,
        4503599627370496.0, 8388608.0};
    const size_t n = sizeof values / sizeof values[0];
    const uint64_t pick = next_random() % 8;
    if (pick < 5) {
        return values[below(n)];
    }
    if (pick == 5) {
        return NAN;
    }
    if (pick == 6) {
        return (next_random() & 1) ? INFINITY : -INFINITY;
    }
    return ((double)(next_random() >> 11) / 9007199254740992.0 - 0.5) * 20.0;
}

static void add_file(const char *path)
{
    FILE *file;
    uint8_t buffer[MAX_INPUT];
    size_t n;
    if (corpus_count >= MAX_CORPUS || (file = fopen(path, "rb")) == 0) {
        return;
    }
    n = fread(buffer, 1, sizeof buffer, file);
    fclose(file);
    corpus[corpus_count] = malloc(n > 0 ? n : 1);
    if (corpus[corpus_count] == 0) {
        return;
    }
    memcpy(corpus[corpus_count], buffer, n);
    corpus_size[corpus_count++] = n;
}

static void add_path(const char *path)
{
    struct stat info;
    DIR *dir;
    struct dirent *entry;
    char child[4096];
    if (stat(path, &info) != 0) {
        return;
    }
    if (!S_ISDIR(info.st_mode)) {
        add_file(path);
        return;
    }
    if ((dir = opendir(path)) == 0) {
        return;
    }
    while ((entry = readdir(dir)) != 0) {
        if (entry->d_name[0] == '.') {
            continue;
        }
        snprintf(child, sizeof child, "%s/%s", path, entry->d_name);
        add_file(child);
    }
    closedir(dir);
}

static size_t mutate(uint8_t *data, size_t size)
{
    const int steps = 1 + (int)below(4);
    int s;
    for (s = 0; s < steps; ++s) {
        switch (below(7)) {
        case 0:
            if (size > 0) {
                data[below(size)] ^= (uint8_t)(1u << below(8));
            }
            break;
        case 1:
            if (size > 0) {
                data[below(size)] = (uint8_t)next_random();
            }
            break;
        case 2:
        case 3:
            if (size >= 8) {
                const double value = interesting();
                memcpy(data + below(size - 7), &value, sizeof value);
            }
            break;
        case 4:
            if (size + 8 <= MAX_INPUT) {
                const size_t at = below(size + 1);
                const double value = interesting();
                memmove(data + at + 8, data + at, size - at);
                memcpy(data + at, &value, sizeof value);
                size += 8;
            }
            break;
        case 5:
            if (size > 8) {
                const size_t at = below(size - 8);
                memmove(data + at, data + at + 8, size - at - 8);
                size -= 8;
            }
            break;
        default:
            if (corpus_count > 0) {
                const size_t other = below(corpus_count);
                const size_t at = below(size + 1);
                size_t n = corpus_size[other];
                if (at + n > MAX_INPUT) {
                    n = MAX_INPUT - at;
                }
                memcpy(data + at, corpus[other], n);
                if (at + n > size) {
                    size = at + n;
                }
            }
            break;
        }
    }
    return size;
}

static size_t fresh(uint8_t *data)
{
    const size_t doubles = below(40);
    size_t size = 0, i;
    if (next_random() & 1) { /* a leading mask / code bytes */
        data[size++] = (uint8_t)next_random();
        data[size++] = (uint8_t)next_random();
    }
    for (i = 0; i < doubles && size + 8 <= MAX_INPUT; ++i) {
        if (below(5) == 0) {
            data[size++] = (uint8_t)next_random();
            data[size++] = (uint8_t)next_random();
        } else {
            const double value = interesting();
            memcpy(data + size, &value, sizeof value);
            size += 8;
        }
    }
    return size;
}

int main(int argc, char **argv)
{
    uint8_t input[MAX_INPUT];
    long runs = -1, executed = 0;
    double max_time = 10.0;
    time_t start = time(0);
    int i;
    size_t k;
    for (i = 1; i < argc; ++i) {
        if (strncmp(argv[i], "-seed=", 6) == 0) {
            state = 0x9E3779B97F4A7C15ull ^ (uint64_t)strtoull(argv[i] + 6, 0, 10);
            if (state == 0) {
                state = 1;
            }
        } else if (strncmp(argv[i], "-runs=", 6) == 0) {
            runs = strtol(argv[i] + 6, 0, 10);
        } else if (strncmp(argv[i], "-max_total_time=", 16) == 0) {
            max_time = strtod(argv[i] + 16, 0);
        } else if (argv[i][0] != '-') {
            add_path(argv[i]);
        }
    }
    signal(SIGABRT, save_current);
    signal(SIGSEGV, save_current);
    for (k = 0; k < corpus_count; ++k) {
        run_one(corpus[k], corpus_size[k]);
        ++executed;
    }
    while (runs < 0 || executed < runs) {
        size_t size;
        if ((executed & 1023) == 0 && difftime(time(0), start) >= max_time) {
            break;
        }
        if (corpus_count > 0 && below(4) != 0) {
            const size_t pick = below(corpus_count);
            memcpy(input, corpus[pick], corpus_size[pick]);
            size = mutate(input, corpus_size[pick]);
        } else {
            size = fresh(input);
        }
        run_one(input, size);
        ++executed;
    }
    printf("executed %ld inputs in %.0f s\n", executed, difftime(time(0), start));
    for (k = 0; k < corpus_count; ++k) {
        free(corpus[k]);
    }
    return 0;
}
